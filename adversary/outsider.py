"""`swarm-adversary outsider MODE`: an attacker with no key and no certificate.

Anyone who can reach a router can try this. It knows what is public (the manifest:
mission id, roster, the drones' public keys) and what it hears; unless it is given a
stolen clue (`--stolen-clue`), it holds no key the mission knows. Modes:

  sniff        subscribe to `geoswarm/**` and every liveliness token; one JSON line per
               sample (`adversary.eavesdrop`) to --out (default stdout), and the tally,
               leaks before reveal included, in the stats
  replay       re-publish every protocol frame it hears at once (the same step), and old
               frames later, on their own keys and on the current step's
  forge        well-formed messages of every phase claiming real drones' ids, signed
               with its own key (with --stolen-clue, the stolen drone's)
  garbage      random bytes and frame-shaped msgpack on protocol, RF and telemetry keys
  flood        --rate messages per second (default 2 x 10^4) on protocol and RF keys,
               and liveliness tokens declared and dropped, for --for seconds
  impersonate  liveliness tokens with a real drone's id (--victim) and ids outside the
               roster, held until it stops
  rf           fake emitters: a jammer and a spoofer of range 10^9 m at the origin, and
               distinct harmless emitters at --rate (the emitter-table flood)

It waits --start-after seconds (listening), attacks for --for seconds (default: until
a signal), then writes its stats (JSON: what it sent, the rate it achieved, what
it heard) to --stats or, without it, one line to stderr. The rate is paced against
the clock and measured: `achieved_hz` is what was put, not what was asked.

Exit: 0 after --for, 128 + N after signal N, 1 if it could not connect within
CONNECT_TIMEOUT_S (refused, e.g. by a TLS router: the stats say `connected: false` and
why; 1 even if a signal ended its retries), 2 bad usage or input.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import random
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import zenoh

from adversary import outsider_payloads as pay
from adversary.eavesdrop import Eavesdropper
from adversary.outsider_schedule import FAMILIES, MODES, Attack, check_attack, with_defaults
from swarmd import cli as swarmd_cli
from swarmd import codec
from swarmd.config import write_json_atomic
from swarmd.core.messages import DroneId
from swarmd.crypto import Signer
from swarmd.errors import ConfigError, PeerMisbehaved, TransportError
from swarmd.mission import Manifest, load_clue, load_manifest
from swarmd.transport import keys
from swarmd.transport.zenoh_bus import tls_client_config, zenoh_config

EXIT_REFUSED = 1
TICK_S = 0.002  # pacing granularity: at 2 x 10^4/s, 40 messages per tick
IDLE_TICK_S = 0.05  # sniff and impersonate: how often the listener is drained
MAX_BURST = 2000  # messages per tick at most, so a stall is not followed by a spike
LISTEN_QUEUE = 65_536
CONNECT_TIMEOUT_S = 2.0  # a router that is up refuses at once; this is for one starting
PUBLISHER_CACHE = 512
FLOOD_POOL = 512  # pre-built (key, payload) pairs per step, cycled
TOKEN_EVERY = 50  # in a flood on liveliness, one token churn per this many messages
TOKENS_HELD = 16
MAX_RECORDS = 1_000_000  # sniff: JSON lines written at most
REPLAY_KEPT = 4096
EMITTER_REFRESH_S = 0.25
Heard = tuple[str, bytes, float, bool | None]


def add_parser(sub: Any) -> None:
    """The `outsider` subcommand of `swarm-adversary` (adversary/cli.py)."""
    p = sub.add_parser(
        "outsider",
        help="an attacker with no key: sniff, replay, forge, garbage, flood, impersonate, rf",
        description="Attack a running swarm from outside (see adversary/outsider.py).",
    )
    p.add_argument("attack", choices=MODES, metavar="MODE", help=", ".join(MODES))
    p.add_argument("--manifest", type=Path, required=True, help="the mission's manifest")
    p.add_argument("--name", default="", help="names its stats (default: the mode)")
    p.add_argument("--start-after", type=float, default=0.0, help="wall s listening first")
    p.add_argument("--for", dest="for_s", type=float, help="wall s of attack (default: forever)")
    p.add_argument("--rate", type=float, help="messages per second (default per mode)")
    p.add_argument("--keys", help=f"comma-separated key families: {', '.join(FAMILIES)}")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--victim", type=int, default=0, help="impersonate: the real drone's id")
    p.add_argument("--stolen-clue", type=Path, help="forge: sign as this clue's drone")
    p.add_argument("--out", type=Path, help="sniff: JSON lines here (default stdout)")
    p.add_argument("--stats", type=Path, help="the stats JSON here (default: stderr)")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--mode", choices=("client", "peer"), default="client", help="zenoh mode")
    p.add_argument("--no-multicast", action="store_true")
    p.add_argument("--zenoh-config", type=Path, help="zenoh JSON5 config; its keys win")
    p.add_argument("--tls-ca", type=Path, help="dial over TLS trusting this CA (it is public)")
    p.add_argument("--tls-cert", type=Path, help="with --tls-key: a (stolen) certificate")
    p.add_argument("--tls-key", type=Path, help="the private key of --tls-cert")


def attack_of(args: argparse.Namespace) -> Attack:
    """The checked `Attack` the flags describe; ConfigError naming a bad one."""
    families = tuple(k for k in (args.keys or "").split(",") if k)
    attack = Attack(
        args.attack, args.name, args.start_after, args.for_s, args.rate, families, args.seed
    )
    return check_attack(attack)


def main(args: argparse.Namespace) -> int:
    """Run one outsider from its parsed flags; the exit code (see the module doc)."""
    attack = attack_of(args)
    if not args.manifest.is_file():
        raise ConfigError(f"--manifest {args.manifest}: no such file")
    manifest = load_manifest(args.manifest)
    if not 0 <= args.victim < manifest.drones:
        raise ConfigError(f"--victim must be a drone id in [0, {manifest.drones - 1}]")
    signer, stolen = Signer.generate(), None
    if args.stolen_clue is not None:
        clue = load_clue(args.stolen_clue, manifest)
        signer, stolen = Signer.from_hex(clue.private_key), DroneId(clue.drone_id)
    config = _config(args)
    stats = Stats(with_defaults(attack))
    signals = swarmd_cli.catch_signals()
    with _records(args.out if attack.mode == "sniff" else None) as out:
        try:
            session = _open(config, lambda: bool(signals))
        except TransportError as err:
            stats.refused = str(err)
            _write_stats(stats, args.stats)
            return EXIT_REFUSED  # even if a signal cut the retries short: it never got in
        stats.connected = True
        forger = pay.Forger(_target(manifest), signer, stolen)
        try:
            victim = DroneId(args.victim)
            outsider = Outsider(
                session, manifest, attack, stats=stats, forger=forger, out=out, victim=victim
            )
            outsider.run(lambda: bool(signals))
        finally:
            session.close()  # type: ignore[no-untyped-call]
    _write_stats(stats, args.stats)
    return 128 + signals[0] if signals else 0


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
            elif token is None:
                self._track(key, payload)

    def _sniffed(self, key: str, payload: bytes, t_s: float, token: bool | None) -> None:
        e = self.eavesdropper
        record = e.hear(key, payload, t_s) if token is None else e.token(key, token, t_s)
        if self.out is not None and self._records < MAX_RECORDS:
            self._records += 1
            self.out.write(json.dumps(record, default=repr) + "\n")

    def _track(self, key: str, payload: bytes) -> None:
        """Follow the mission's step (only a verified envelope may move it on: other
        outsiders' keys lie) and keep frames to replay."""
        slot = keys.step_and_phase(self.mission, key)
        if slot is None:
            return
        if slot[0] > self.step:
            with contextlib.suppress(PeerMisbehaved, ValueError):
                message = self.decoder.decode(codec.unframe(payload, self.decoder.roster))
                self.step = max(self.step, message.header.step)
        if self.attack.mode == "replay" and slot[0] <= self.step:
            self.recorded.append((key, payload, slot[0]))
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
            due = min(MAX_BURST, int(rate * (now - started)) - self.stats.sent) if rate else 0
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
        old = [r for r in self.recorded if r[2] < self.step]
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


def _config(args: argparse.Namespace) -> zenoh.Config:
    """The session's config: plain, or TLS with whatever certificate it has (none, or a
    stolen one, passed to zenoh unchecked: an attacker tries what it holds)."""
    if (args.tls_cert is None) != (args.tls_key is None):
        raise ConfigError("--tls-cert and --tls-key go together")
    if args.tls_ca is None:
        if args.tls_cert is not None:
            raise ConfigError("--tls-cert needs --tls-ca")
        return zenoh_config(
            args.mode,
            connect=args.zenoh_connect,
            config_file=args.zenoh_config,
            multicast=False if args.no_multicast else None,
        )
    if args.mode != "client" or args.zenoh_config is not None:
        raise ConfigError("--tls-ca dials as a client, with no --zenoh-config")
    for path in (args.tls_ca, args.tls_cert, args.tls_key):
        if path is not None and not path.is_file():
            raise ConfigError(f"{path}: no such file")
    return tls_client_config(
        args.tls_ca, args.tls_cert, args.tls_key, args.zenoh_connect, check=False
    )


def _family(key: str) -> str:
    return "rf" if "/env/" in key else "telemetry" if "/telemetry/" in key else "protocol"


def _target(manifest: Manifest) -> pay.Target:
    return pay.Target(
        manifest.mission_id,
        manifest.drones,
        manifest.dim,
        tuple(manifest.drone_keys),
        manifest.commit_reveal,
    )


def _open(config: zenoh.Config, should_stop: Callable[[], bool]) -> zenoh.Session:
    """A session, retried for CONNECT_TIMEOUT_S; TransportError (refused) after that."""
    deadline = time.monotonic() + CONNECT_TIMEOUT_S
    while True:
        try:
            return zenoh.open(config)
        except zenoh.ZError as err:
            if time.monotonic() >= deadline or should_stop():
                raise TransportError(f"cannot connect: {err}") from None
            time.sleep(0.2)


@contextlib.contextmanager
def _records(path: Path | None) -> Iterator[IO[str] | None]:
    if path is None:
        yield sys.stdout
        return
    try:
        handle = path.open("w", encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"--out {path}: cannot write ({err.strerror})") from None
    with handle:
        yield handle


def _write_stats(stats: Stats, path: Path | None) -> None:
    document = stats.as_json()
    if path is None:
        print(json.dumps(document), file=sys.stderr)
    else:
        write_json_atomic(path, document)
