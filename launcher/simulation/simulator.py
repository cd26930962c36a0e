"""The in-process swarm simulator: n real protocol cores on a virtual clock.

Every drone is a `swarmd.core.node.Node` (the daemon's core, unchanged) whose
messages are signed and strictly decoded by `swarmd.codec` and carried by the seeded
lossy `MemoryBus`. Zombies run the same core behind an `adversary.behaviours`
transform. Vehicles are a stand-in: straight flight at the manifest's cruise speed, and GNSS fixes
with a per-measurement bias of σ per axis plus small white noise.

The loop pops the earliest of: a message delivery, a vehicle arrival or fix, a liar's
wake-up, a node deadline. Nothing sleeps, so a 10-step mission runs in about a second.
"""

from __future__ import annotations

import heapq
import itertools
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from adversary.behaviours import BEHAVIOURS, Behaviour, Coalition, LieView, Send, Wake
from swarmd import codec
from swarmd.core import events as ev
from swarmd.core.messages import DroneId, Evidence, Message
from swarmd.core.node import Node, Phase
from swarmd.crypto import Signer
from swarmd.errors import PeerMisbehaved
from swarmd.mission import Clue, Manifest, Truth, protocol_params
from swarmd.transport.memory import LinkModel, MemoryBus

FIX_PERIOD_S = 0.2
WHITE_NOISE_FRACTION = 0.25  # white fix noise, as a fraction of σ
TIME_LIMIT_S = 50_000.0


@dataclass(frozen=True)
class SimConfig:
    zombies: int = 0
    strategy: str = "collude"
    from_step: int = 0
    loss: float = 0.0
    seed: int = 0
    latency_s: tuple[float, float] = (0.005, 0.05)
    jammed: frozenset[DroneId] = frozenset()  # drones with no GNSS fix at all
    # Scheduled faults, as (step, drone): from that step on the drone lies (zombies)
    # or has left the swarm for good (captured or destroyed; its process is gone).
    zombies_at: tuple[tuple[int, DroneId], ...] = ()
    departures: tuple[tuple[int, DroneId], ...] = ()


@dataclass
class DroneLog:
    """What one drone did: the shell's record of its core's actions."""

    decisions: dict[int, ev.Decided] = field(default_factory=dict)
    abstentions: list[ev.Abstained] = field(default_factory=list)
    withdrawals: list[ev.Withdrew] = field(default_factory=list)
    exclusions: list[tuple[int, ev.Excluded]] = field(default_factory=list)
    aborted: ev.Aborted | None = None
    finished: bool = False


@dataclass
class SimOutcome:
    manifest: Manifest
    truth: Truth
    liars: frozenset[DroneId]
    logs: dict[DroneId, DroneLog]
    rejections: Counter[str]
    end_time_s: float
    messages_sent: int
    messages_lost: int
    aimed_lies: int
    departed: frozenset[DroneId] = frozenset()


class Simulation:
    """One mission, n cores, one virtual clock."""

    def __init__(
        self, manifest: Manifest, clues: list[Clue], truth: Truth, config: SimConfig
    ) -> None:
        self.manifest, self.truth, self.config = manifest, truth, config
        self.params = protocol_params(manifest)
        self.rng = np.random.default_rng(config.seed)
        ids = [DroneId(c.drone_id) for c in clues]
        chosen = self.rng.choice(len(ids), size=min(config.zombies, len(ids)), replace=False)
        scheduled = {drone for _, drone in config.zombies_at}
        self.liars = frozenset(ids[int(i)] for i in chosen) | scheduled
        self.departed: set[DroneId] = set()
        self._departures_done: set[int] = set()
        self.nodes = {DroneId(c.drone_id): self._node(c) for c in clues}
        self.signers = {DroneId(c.drone_id): Signer.from_hex(c.private_key) for c in clues}
        self.decoder = codec.Decoder.from_manifest(manifest)
        link = LinkModel(config.latency_s[0], config.latency_s[1], config.loss)
        self.bus = MemoryBus(ids, link, np.random.default_rng(self.rng.integers(2**63)))
        self.behaviours = self._behaviours()
        self.logs = {d: DroneLog() for d in ids}
        self.position = {d: manifest.launch_enu_m for d in ids}
        self.rejections: Counter[str] = Counter()
        self._decoded: dict[bytes, Message | str] = {}
        self._events: list[tuple[float, int, str, DroneId, object]] = []
        self._seq = itertools.count()
        self._flight: dict[DroneId, int] = {}  # flight counter: only the latest arrival counts
        self._target: dict[DroneId, tuple[float, ...]] = {}
        self._tick_at: dict[DroneId, float] = {}  # the pending deadline tick per drone
        self.now = 0.0

    # ---- set-up --------------------------------------------------------------------------

    def _node(self, clue: Clue) -> Node:
        offsets = tuple(s.offset_enu_m for s in clue.steps)
        rng = np.random.default_rng(self.rng.integers(2**63))
        return Node(self.params, DroneId(clue.drone_id), offsets, rng)

    def _behaviours(self) -> dict[DroneId, Behaviour]:
        if not self.liars:
            return {}
        if self.config.strategy not in BEHAVIOURS:
            raise ValueError(f"unknown strategy {self.config.strategy!r}")
        coalition = Coalition(
            self.liars,
            self.params,
            self.config.strategy,
            self.config.from_step,
            np.random.default_rng(self.rng.integers(2**63)),
            joins={drone: step for step, drone in self.config.zombies_at},
        )
        cls = BEHAVIOURS[self.config.strategy]
        return {liar: cls(liar, coalition) for liar in self.liars}

    # ---- the loop --------------------------------------------------------------------------

    def run(self) -> SimOutcome:
        for drone, node in self.nodes.items():
            self._apply(drone, node.start(0.0))
        while not self._finished() and self.now < TIME_LIMIT_S:
            if not self._step_once():
                break
        return self._outcome()

    def _step_once(self) -> bool:
        bus_at = self.bus.next_time()
        ev_at = self._events[0][0] if self._events else None
        if bus_at is None and ev_at is None:
            return False
        if ev_at is None or (bus_at is not None and bus_at <= ev_at):
            delivery = self.bus.pop()
            self.now = delivery.at
            self._deliver(delivery.recipient, delivery.payload)
        else:
            at, _, kind, drone, payload = heapq.heappop(self._events)
            self.now = at
            self._fire(kind, drone, payload)
        return True

    def _finished(self) -> bool:
        honest = (n for d, n in self.nodes.items() if d not in self.liars | self.departed)
        return all(n.phase in (Phase.DONE, Phase.ABORTED) for n in honest)

    def _schedule(self, at: float, kind: str, drone: DroneId, payload: object = None) -> None:
        heapq.heappush(self._events, (at, next(self._seq), kind, drone, payload))

    def _fire(self, kind: str, drone: DroneId, payload: object) -> None:
        if kind == "arrive" and payload == self._flight.get(drone):
            self.position[drone] = self._target[drone]
            self._feed(drone, ev.Arrived(self.now))
        elif kind == "fix":
            self._feed(drone, ev.Fix(self.now, payload))  # type: ignore[arg-type]
        elif kind == "tick":
            self._feed(drone, ev.Tick(self.now))
        elif kind == "wake":
            self._send_all(drone, self.behaviours[drone].wake(self._view(drone)))
        elif kind == "send":
            self._publish_raw(drone, payload)  # type: ignore[arg-type]

    def _feed(self, drone: DroneId, event: ev.Event) -> None:
        if drone not in self.departed:
            self._apply(drone, self.nodes[drone].handle(event))

    # ---- deliveries -------------------------------------------------------------------------

    def _deliver(self, recipient: DroneId, payload: bytes) -> None:
        if recipient in self.departed:
            return
        decoded = self._decode(payload)
        if isinstance(decoded, str):
            self._feed(recipient, ev.Rejected(self.now, decoded))
            return
        if recipient in self.behaviours:
            self.behaviours[recipient].observe(payload, decoded.header.step)
        self._feed(recipient, ev.Received(self.now, decoded, payload))
        if isinstance(decoded, Evidence):
            for inner in decoded.envelopes:
                opened = self._decode(inner)
                if isinstance(opened, str):
                    self._feed(recipient, ev.Rejected(self.now, opened))
                else:
                    self._feed(recipient, ev.Received(self.now, opened, inner, relayed=True))

    def _decode(self, payload: bytes) -> Message | str:
        """Decode once per distinct envelope: decoding is a pure function of the bytes."""
        cached = self._decoded.get(payload)
        if cached is None:
            try:
                cached = self.decoder.decode(payload)
            except PeerMisbehaved as err:
                cached = err.reason
            self._decoded[payload] = cached
        return cached

    # ---- actions ------------------------------------------------------------------------------

    def _apply(self, drone: DroneId, actions: list[ev.Action]) -> None:
        log = self.logs[drone]
        for action in actions:
            if isinstance(action, ev.Publish):
                self._publish(drone, action.message)
            elif isinstance(action, ev.FlyTo):
                self._fly(drone, action.target_enu_m)
                self._depart_at(action.step)
            elif isinstance(action, ev.Decided):
                log.decisions[action.step] = action
            elif isinstance(action, ev.Abstained):
                log.abstentions.append(action)
            elif isinstance(action, ev.Withdrew):
                log.withdrawals.append(action)
            elif isinstance(action, ev.Excluded):
                log.exclusions.append((self.nodes[drone].step, action))
            elif isinstance(action, ev.Aborted):
                log.aborted = action
            elif isinstance(action, ev.Finished):
                log.finished = True
        self._after(drone)

    def _after(self, drone: DroneId) -> None:
        node = self.nodes[drone]
        if node.phase is Phase.MEASURE and node.phase_since == self.now and not node.fixes:
            self._schedule_fixes(drone)
        deadline = node.next_deadline()
        if deadline is not None and self._tick_at.get(drone) != deadline:
            self._tick_at[drone] = deadline
            self._schedule(max(deadline, self.now), "tick", drone)

    def _publish(self, drone: DroneId, message: Message) -> None:
        behaviour = self.behaviours.get(drone)
        if behaviour is None:
            self._publish_raw(drone, (codec.encode(message, self.signers[drone]), None))
            return
        self._send_all(drone, behaviour.transform(message, self._view(drone)))

    def _send_all(self, drone: DroneId, outputs: list[Send | Wake]) -> None:
        for out in outputs:
            if isinstance(out, Wake):
                self._schedule(self.now + out.after_s, "wake", drone)
                continue
            raw = out.envelope if out.envelope is not None else None
            if raw is None and out.message is not None:
                raw = codec.encode(out.message, self.signers[drone])
            if raw is None:
                continue
            if out.delay_s > 0:
                self._schedule(self.now + out.delay_s, "send", drone, (raw, out.to))
            else:
                self._publish_raw(drone, (raw, out.to))

    def _publish_raw(self, drone: DroneId, item: tuple[bytes, DroneId | None]) -> None:
        raw, to = item
        if drone not in self.departed:
            self.bus.publish(drone, raw, self.now, to=to)

    def _depart_at(self, step: int) -> None:
        """The first drone to start `step` marks the swarm's arrival there: the drones
        scheduled to leave at this waypoint are gone, and everyone's membership says so."""
        if step in self._departures_done:
            return
        self._departures_done.add(step)
        leaving = {drone for s, drone in self.config.departures if s == step}
        if not leaving:
            return
        self.departed |= leaving
        alive = frozenset(self.nodes) - self.departed
        for drone in alive:
            self._feed(drone, ev.Membership(self.now, alive))

    def _fly(self, drone: DroneId, target: tuple[float, ...]) -> None:
        self._target[drone] = target
        flight = self._flight.get(drone, 0) + 1
        self._flight[drone] = flight
        distance = float(np.linalg.norm(np.subtract(target, self.position[drone])))
        speed = self.manifest.timing.cruise_speed_m_s
        self._schedule(self.now + distance / speed, "arrive", drone, flight)

    def _schedule_fixes(self, drone: DroneId) -> None:
        if drone in self.config.jammed:
            return
        sigma = self.manifest.sigma_m
        pos = np.array(self.position[drone])
        bias = self.rng.normal(scale=sigma, size=pos.shape)
        count = int(self.params.measure_window_s / FIX_PERIOD_S)
        for k in range(1, count + 1):
            noise = self.rng.normal(scale=WHITE_NOISE_FRACTION * sigma, size=pos.shape)
            fix = tuple(float(x) for x in pos + bias + noise)
            self._schedule(self.now + k * FIX_PERIOD_S - 1e-9, "fix", drone, fix)

    # ---- the liars' view -----------------------------------------------------------------------

    def _view(self, drone: DroneId) -> LieView:
        node = self.nodes[drone]
        own = {
            liar: self.nodes[liar].round.own_pos or self._target.get(liar, self.params.launch_enu_m)
            for liar in self.liars
            if self.nodes[liar].step == node.step
        }
        honest = {
            sender: pos
            for liar in self.liars
            for sender, (pos, _) in self.nodes[liar].round.reveals.items()
            if sender not in self.liars and self.nodes[liar].round.attempt == node.attempt
        }
        expected = len(node.members - self.liars - node.round.withdrawn)
        return LieView(self.now, node.step, node.attempt, own, honest, expected)

    def _outcome(self) -> SimOutcome:
        total: Counter[str] = Counter()
        for node in self.nodes.values():
            total.update(node.rejections)
        return SimOutcome(
            manifest=self.manifest,
            truth=self.truth,
            liars=self.liars,
            logs=self.logs,
            rejections=total,
            end_time_s=self.now,
            messages_sent=self.bus.sent,
            messages_lost=self.bus.lost,
            aimed_lies=next(iter(self.behaviours.values())).coalition.aimed
            if self.behaviours
            else 0,
            departed=frozenset(self.departed),
        )


def simulate(manifest: Manifest, clues: list[Clue], truth: Truth, config: SimConfig) -> SimOutcome:
    """Run one mission to the end (every honest drone finished or aborted)."""
    return Simulation(manifest, clues, truth, config).run()


__all__ = ["SimConfig", "SimOutcome", "Simulation", "simulate"]
