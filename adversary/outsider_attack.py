"""The attack loop of `swarm-adversary outsider` (see `adversary.outsider` for the modes).

`Outsider` runs one mode on one open Zenoh session: it listens (zenoh's callbacks
only append to a bounded deque; the loop drains it), follows the mission's step from
the frames it can verify, waits `start_after_s`, then paces its sends against the
clock: at every tick it sends what the rate says is due by the tick after next, at
most MAX_BURST, so the rate it reaches (`Stats.as_json()["achieved_hz"]`) is measured,
not assumed, and, as long as the host keeps up, not below the rate it was set: a
schedule due only by now ends a tick behind (and a sleep's overshoot more), which
at 2 x 10^4/s over 8 s read 19,995/s.
"""

from __future__ import annotations

import contextlib
import json
import math
import random
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import IO, Any

import zenoh

from adversary import outsider_payloads as pay
from adversary.eavesdrop import Eavesdropper
from adversary.outsider_schedule import Attack
from swarmd import codec
from swarmd.core.messages import DroneId
from swarmd.errors import PeerMisbehaved
from swarmd.mission import Manifest
from swarmd.transport import keys

TICK_S = 0.002  # pacing granularity: at 2 x 10^4/s, 40 messages per tick
LEAD_S = 2 * TICK_S  # how far ahead of the clock the schedule is kept
IDLE_TICK_S = 0.05  # sniff and impersonate: how often the listener is drained
MAX_BURST = 2000  # messages per tick at most, so a stall is not followed by a spike
LISTEN_QUEUE = 65_536
PUBLISHER_CACHE = 512
FLOOD_POOL = 512  # pre-built (key, payload) pairs per step, cycled
TOKEN_EVERY = 50  # in a flood on liveliness, one token churn per this many messages
TOKENS_HELD = 16
MAX_RECORDS = 1_000_000  # sniff: JSON lines written at most
REPLAY_KEPT = 4096
REPLAY_REFRESH = 64
EMITTER_REFRESH_S = 0.25
Heard = tuple[str, bytes, float, bool | None]


@dataclass
class Stats:
    """What one outsider did: written as its stats JSON when it stops."""

    attack: Attack
    connected: bool = False
    refused: str = ""
    sent: int = 0
    put_errors: int = 0
    by_family: dict[str, int] = field(default_factory=dict)
    active_s: float = 0.0
    heard: int = 0
    steps_seen: int = -1
    extra: dict[str, Any] = field(default_factory=dict)

    def count(self, family: str, n: int = 1) -> None:
        self.sent += n
        self.by_family[family] = self.by_family.get(family, 0) + n

    def as_json(self) -> dict[str, Any]:
        a = self.attack
        achieved = self.sent / self.active_s if self.active_s > 0 else 0.0
        return {
            "name": a.label,
            "mode": a.mode,
            "connected": self.connected,
            "refused": self.refused or None,
            "target_hz": a.rate,
            "achieved_hz": round(achieved, 1),
            "sent": self.sent,
            "by_family": dict(sorted(self.by_family.items())),
            "put_errors": self.put_errors,
            "active_s": round(self.active_s, 3),
            "heard": self.heard,
            "last_step_seen": self.steps_seen,
            **self.extra,
        }


class Outsider:
    """One attack on one open session (see the module docstring for the modes)."""

    def __init__(
        self,
        session: zenoh.Session,
        manifest: Manifest,
        attack: Attack,
        *,
        stats: Stats,
        forger: pay.Forger,
        out: IO[str] | None,
        victim: DroneId,
    ) -> None:
        self.session, self.manifest, self.attack, self.stats = session, manifest, attack, stats
        self.forger, self.target, self.out, self.victim = forger, forger.target, out, victim
        self.mission = manifest.mission_id
        self.rng = random.Random(attack.seed)
        self.decoder = codec.Decoder.from_manifest(manifest)
        self.step = 0
        # (key, payload, wall time, token): token is None for a sample, else whether a
        # liveliness token appeared (True) or went (False).
        self.heard: deque[Heard] = deque(maxlen=LISTEN_QUEUE)
        self._lock = threading.Lock()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._declared: list[Any] = []
        self._tokens: deque[Any] = deque()
        self.eavesdropper = Eavesdropper(self.decoder, manifest.tolerance_m)
        self.recorded: deque[tuple[str, bytes, int]] = deque(maxlen=REPLAY_KEPT)
        self._recorded_total = 0
        # The frames of earlier steps, worked out again when the step or REPLAY_REFRESH
        # more recordings have come (not on every send: REPLAY_KEPT frames each time).
        self._old: tuple[tuple[int, int], list[tuple[str, bytes, int]]] = ((-1, -1), [])
        self.fresh: deque[tuple[str, bytes]] = deque(maxlen=REPLAY_KEPT)
        self._pool: tuple[int, list[tuple[zenoh.Publisher, bytes, str]]] = (-1, [])
        self._serial = 0
        self._records = 0

    # ---- listening: callbacks only enqueue ------------------------------------------------

    def listen(self) -> None:
        if self.attack.mode == "impersonate":
            return  # it holds tokens and needs to hear nothing
        everything = f"{keys.ROOT}/**" if self.attack.mode == "sniff" else None
        pattern = everything or keys.all_messages(self.mission)
        remote = zenoh.Locality.REMOTE
        self._declared.append(
            self.session.declare_subscriber(pattern, self._on_sample, allowed_origin=remote)
        )
        if self.attack.mode == "sniff":
            self._declared.append(
                self.session.liveliness().declare_subscriber(
                    f"{keys.ROOT}/**", self._on_token, history=True
                )
            )

    def _on_sample(self, sample: zenoh.Sample) -> None:
        item = (str(sample.key_expr), sample.payload.to_bytes(), time.time(), None)
        with self._lock:
            self.heard.append(item)

    def _on_token(self, sample: zenoh.Sample) -> None:
        present = sample.kind == zenoh.SampleKind.PUT
        with self._lock:
            self.heard.append((str(sample.key_expr), b"", time.time(), present))

    def drain(self) -> None:
        with self._lock:
            items = list(self.heard)
            self.heard.clear()
        self.stats.heard += len(items)
        for key, payload, t_s, token in items:
            if self.attack.mode == "sniff":
                self._sniffed(key, payload, t_s, token)
            if token is None:
                self._track(key, payload)

    def _sniffed(self, key: str, payload: bytes, t_s: float, token: bool | None) -> None:
        e = self.eavesdropper
        record = e.hear(key, payload, t_s) if token is None else e.token(key, token, t_s)
        if self.out is not None and self._records < MAX_RECORDS:
            self._records += 1
            self.out.write(json.dumps(record, default=repr) + "\n")

    def _track(self, key: str, payload: bytes) -> None:
        """Follow the mission's step (only a verified envelope may move it on: other
        outsiders' keys lie) and keep frames to replay: genuine ones only, signed by a
        drone (the public keys are in the manifest). Another outsider's flood on the
        same keys would otherwise fill the queue, and the drones' own frames would be
        replayed too late to matter, if ever."""
        slot = keys.step_and_phase(self.mission, key)
        replaying = self.attack.mode == "replay"
        if slot is None or not (replaying or slot[0] > self.step):
            return
        try:
            message = self.decoder.decode(codec.unframe(payload, self.decoder.roster))
        except (PeerMisbehaved, ValueError):
            return
        self.step = max(self.step, message.header.step)
        if replaying and slot[0] <= self.step:
            self.recorded.append((key, payload, slot[0]))
            self._recorded_total += 1
            self.fresh.append((key, payload))
        self.stats.steps_seen = self.step

    # ---- sending ----------------------------------------------------------------------------

    def put(self, key: str, payload: bytes, family: str) -> None:
        publisher = self._publishers.get(key)
        try:
            if publisher is None and len(self._publishers) < PUBLISHER_CACHE:
                publisher = self.session.declare_publisher(key)
                self._publishers[key] = publisher
            if publisher is not None:
                publisher.put(payload)
            else:
                self.session.put(key, payload)
        except zenoh.ZError:
            self.stats.put_errors += 1  # e.g. a key expression the router refuses
            return
        self.stats.count(family)

    def run(self, should_stop: Callable[[], bool]) -> None:
        """Listen, wait `start_after_s`, attack until `for_s` or `should_stop()`."""
        self.listen()
        begins = time.monotonic() + self.attack.start_after_s
        while not should_stop() and time.monotonic() < begins:
            self.drain()
            time.sleep(0.05)
        started = time.monotonic()
        ends = None if self.attack.for_s is None else started + self.attack.for_s
        try:
            self._begin()
            self._pace(started, ends, should_stop)
        finally:
            self.stats.active_s = time.monotonic() - started
            self._finish()

    def _pace(self, started: float, ends: float | None, should_stop: Callable[[], bool]) -> None:
        rate = self.attack.rate
        while not should_stop():
            now = time.monotonic()
            if ends is not None and now >= ends:
                return
            self.drain()
            # At rate 0 (sniff, impersonate) nothing is ever due: due <= 0.
            due = min(MAX_BURST, math.ceil(rate * (now + LEAD_S - started)) - self.stats.sent)
            if self.attack.mode == "flood" and due > 0:
                self._flood(due)
            for _ in range(max(0, due) if self.attack.mode != "flood" else 0):
                self._send_one()
            if self.attack.mode == "rf":
                self._refresh_emitters(now)
            time.sleep(TICK_S if rate else IDLE_TICK_S)

    def _send_one(self) -> None:
        mode = self.attack.mode
        if mode == "forge":
            step = self.step + (1 if self.rng.random() < 0.1 else 0)
            self.put(*self.forger.forged(self.rng, step), "protocol")
        elif mode == "garbage":
            self._garbage()
        elif mode == "replay":
            self._replay()
        elif mode == "rf":
            self._serial += 1
            if self._serial % 4:
                sample = pay.emitter(self.rng, self.target, "harmless", self._serial, time.time())
                self.put(*sample, "rf")
            else:
                self.put(*pay.rf_lookalike(self.rng, self.target, time.time()), "rf")

    def _garbage(self) -> None:
        family = self.rng.choice(self.attack.families)
        rng, t = self.rng, self.target
        if family == "rf":
            key, payload = pay.rf_lookalike(rng, t, time.time())
            self.put(key, payload if rng.random() < 0.5 else pay.noise(rng), family)
        elif family == "telemetry":
            self.put(keys.telemetry(self.mission, t.drone(rng)), pay.noise(rng), family)
        elif family == "liveliness":
            self._churn_token()
            self.stats.count(family)
        else:
            step = max(0, self.step + rng.randrange(-1, 2))
            body = pay.lookalike(rng, t, step) if rng.random() < 0.5 else pay.noise(rng)
            self.put(t.protocol_key(rng, step), body, family)

    def _flood(self, count: int) -> None:
        """`count` messages as fast as zenoh takes them: a pool of pre-built samples
        on declared publishers, cycled, with a token churned every TOKEN_EVERY-th."""
        families = self.attack.families
        if self._pool[0] != self.step:
            built = self._build_pool(families)
            self._pool = (self.step, [(self._publisher(k), p, _family(k)) for k, p in built])
        pool, size = self._pool[1], len(self._pool[1])
        churn = "liveliness" in families
        sent = Counter[str]()
        first = self.stats.sent
        try:
            for i in range(first, first + count):
                if churn and i % TOKEN_EVERY == 0:
                    self._churn_token()
                    sent["liveliness"] += 1
                    continue
                publisher, payload, family = pool[i % size]
                publisher.put(payload)
                sent[family] += 1
        except zenoh.ZError:
            self.stats.put_errors += 1
        for family, n in sent.items():
            self.stats.count(family, n)

    def _publisher(self, key: str) -> zenoh.Publisher:
        publisher = self._publishers.get(key)
        if publisher is None:
            publisher = self.session.declare_publisher(key)
            self._publishers[key] = publisher
        return publisher

    def _build_pool(self, families: tuple[str, ...]) -> list[pay.Sample]:
        """Cheap-to-send samples for the current step: frame-shaped ones make every
        drone run its decoder up to the MAC check; rf ones its RF decoder."""
        rng, t, pool = self.rng, self.target, []
        for i in range(FLOOD_POOL):
            if "rf" in families and (i % 5 == 0 or families == ("rf",)):
                pool.append(pay.rf_lookalike(rng, t, time.time()))
            elif "protocol" in families:
                noise = (t.protocol_key(rng, self.step), pay.noise(rng)[:200])
                pool.append(self.forger.forged(rng, self.step) if i % 2 else noise)
            elif "telemetry" in families:
                pool.append((keys.telemetry(self.mission, t.drone(rng)), pay.noise(rng)[:200]))
        return pool or [(t.protocol_key(rng, self.step), b"\x00")]

    def _churn_token(self) -> None:
        ident = self.target.roster + self._serial % 1000
        self._serial += 1
        token = self.session.liveliness().declare_token(keys.alive(self.mission, DroneId(ident)))
        self._tokens.append(token)
        if len(self._tokens) > TOKENS_HELD:
            with contextlib.suppress(zenoh.ZError):
                self._tokens.popleft().undeclare()

    def _replay(self) -> None:
        """Fresh frames first, at once (the same step); else an old one, on its own key
        or on the current step's (a later step)."""
        if self.fresh:
            self.put(*self.fresh.popleft(), "protocol")
            self._tally("replayed_same_step")
            return
        version = (self.step, self._recorded_total // REPLAY_REFRESH)
        if self._old[0] != version:
            self._old = (version, [r for r in self.recorded if r[2] < self.step])
        old = self._old[1]
        if not old:
            return
        key, payload, step = self.rng.choice(old)
        if self.rng.random() < 0.5:
            key = key.replace(f"/s/{step}/", f"/s/{self.step}/", 1)
        self.put(key, payload, "protocol")
        self._tally("replayed_later")

    def _tally(self, what: str) -> None:
        self.stats.extra[what] = self.stats.extra.get(what, 0) + 1

    def _begin(self) -> None:
        if self.attack.mode == "impersonate":
            ids = [int(self.victim), self.target.roster, 10**6]
            for ident in ids:
                key = keys.alive(self.mission, DroneId(ident))
                self._tokens.append(self.session.liveliness().declare_token(key))
            self.stats.extra["tokens"] = [keys.alive(self.mission, DroneId(i)) for i in ids]
            self.stats.count("liveliness", len(ids))
        self._next_refresh = 0.0

    def _refresh_emitters(self, now: float) -> None:
        if now < self._next_refresh:
            return
        self._next_refresh = now + EMITTER_REFRESH_S
        kinds: tuple[pay.EmitterKind, ...] = ("wide_jam", "spoof")
        for kind in kinds:
            self.put(*pay.emitter(self.rng, self.target, kind, 0, time.time()), "rf")

    def _finish(self) -> None:
        self.drain()
        if self.attack.mode == "sniff":
            self.stats.extra["eavesdropper"] = self.eavesdropper.report()
        for thing in [*self._tokens, *self._publishers.values(), *self._declared]:
            with contextlib.suppress(zenoh.ZError):
                thing.undeclare()


def _family(key: str) -> str:
    return "rf" if "/env/" in key else "telemetry" if "/telemetry/" in key else "protocol"


def target_of(manifest: Manifest) -> pay.Target:
    """What the outsider knows of the mission: the manifest's public part."""
    return pay.Target(
        manifest.mission_id,
        manifest.drones,
        manifest.dim,
        tuple(manifest.drone_keys),
        manifest.commit_reveal,
    )
