"""The in-process swarm simulator: n real drone shells on one virtual clock.

Every drone is a `swarmd.daemon.Daemon`, the shell a `swarmd` process runs, with its
intake policy, ordering, MAC-framed authentication and protocol core unchanged. Only
what is outside the process is simulated:

- the network: `swarmd.transport.memory.MemoryNetwork`, seeded, lossy and
  reordering, one `Bus` endpoint per drone;
- the clock: one `VirtualClock` that every daemon reads as its wall clock, at a time
  scale of 1, so wall and mission seconds coincide;
- the vehicle: `launcher.simulation.vehicle.StraightLineVehicle`.

Zombies are daemons with an outgoing hook (`launcher.simulation.liars`) around the
same `adversary.behaviours` a zombie process uses.

The loop lands the earliest network delivery or turns the daemon whose next thing
falls due (`Daemon.next_due_s`), whichever comes first. A turn is `Daemon.turn`, the
same non-blocking pass the process loop makes; a delivery turns its recipient at
once unless its key was quieted, as a Zenoh sample would end the daemon's wait.
Nothing sleeps, so a 10-step mission of 21 drones runs in about a second.
"""

from __future__ import annotations

import functools
import heapq
import itertools
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from adversary.behaviours import BEHAVIOURS, Behaviour, Coalition, LieView
from launcher.simulation.liars import SimulatedLiar
from launcher.simulation.vehicle import StraightLineVehicle
from swarmd.core import events as ev
from swarmd.core.messages import DroneId
from swarmd.daemon import Daemon, DaemonConfig
from swarmd.eventlog import EventLog
from swarmd.mission import Clue, Manifest, Truth, protocol_params
from swarmd.transport.memory import BurstLoss, LinkModel, MemoryNetwork, Partition

TIME_LIMIT_S = 50_000.0
# The shells' own timing: the mission starts at once (every endpoint is alive from the
# first turn), a finished drone exits on its next turn, and nobody sends telemetry.
SHELL_CONFIG = DaemonConfig(time_scale=1.0, start_wait_s=0.0, linger_s=0.0, telemetry_period_s=None)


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
    # How links lose: `loss` in bursts of this many copies on average (None: each copy
    # independently), some directed links at a rate of their own, and partitions.
    burst_copies: float | None = None
    link_loss: tuple[tuple[DroneId, DroneId, float], ...] = ()
    partitions: tuple[Partition, ...] = ()

    def link(self) -> LinkModel:
        """The network's link model for this configuration."""
        low, high = self.latency_s
        if self.burst_copies is None:
            return LinkModel(
                low, high, self.loss, per_link=self.link_loss, partitions=self.partitions
            )
        burst = BurstLoss.with_mean(self.loss, self.burst_copies)
        return LinkModel(low, high, burst=burst, partitions=self.partitions)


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
    outsiders: Counter[str] = field(default_factory=Counter)  # unauthenticated, replays
    recovery: Counter[str] = field(default_factory=Counter)  # asks, answers, vouched


@dataclass
class VirtualClock:
    """The simulation's one clock, read by every daemon as its wall clock."""

    now: float = 0.0

    def __call__(self) -> float:
        return self.now


class Simulation:
    """One mission: n daemons, one network, one virtual clock."""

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
        self.clock = VirtualClock()
        self.network = MemoryNetwork(ids, config.link(), self._child_rng(), self.clock)
        self.logs = {d: DroneLog() for d in ids}
        behaviours = self._behaviours()
        self.vehicles: dict[DroneId, StraightLineVehicle] = {}
        self.daemons = {DroneId(c.drone_id): self._daemon(c, behaviours) for c in clues}
        self._departures_done: set[int] = set()
        self._turns: list[tuple[float, int, DroneId]] = []
        # Each drone's latest scheduled turn. A due time that a turn leaves unchanged is
        # not scheduled again: that turn has seen it, and nothing else would change.
        self._scheduled: dict[DroneId, float] = {}
        self._seq = itertools.count()
        self._flying = set(self.daemons) - self.liars  # honest drones not finished or aborted

    # ---- set-up --------------------------------------------------------------------------

    def _child_rng(self) -> np.random.Generator:
        return np.random.default_rng(self.rng.integers(2**63))

    def _daemon(self, clue: Clue, behaviours: dict[DroneId, Behaviour]) -> Daemon:
        drone = DroneId(clue.drone_id)
        m = self.manifest
        vehicle = StraightLineVehicle(
            m.launch_enu_m,
            m.timing.cruise_speed_m_s,
            m.sigma_m,
            self._child_rng(),
            jammed=drone in self.config.jammed,
        )
        self.vehicles[drone] = vehicle
        behaviour = behaviours.get(drone)
        hook = None if behaviour is None else SimulatedLiar(drone, behaviour, self._view)
        return Daemon(
            m,
            clue,
            self.network.endpoint(drone),
            vehicle,
            EventLog(None, int(drone), wall_clock=self.clock),
            config=SHELL_CONFIG,
            outgoing=hook,
            clock=self.clock,
            rng=self._child_rng(),
            on_action=functools.partial(self._record, drone),
        )

    def _behaviours(self) -> dict[DroneId, Behaviour]:
        if not self.liars:
            return {}
        if self.config.strategy not in BEHAVIOURS:
            raise ValueError(f"unknown strategy {self.config.strategy!r}")
        self.coalition = Coalition(
            self.liars,
            self.params,
            self.config.strategy,
            self.config.from_step,
            self._child_rng(),
            joins={drone: step for step, drone in self.config.zombies_at},
        )
        cls = BEHAVIOURS[self.config.strategy]
        return {liar: cls(liar, self.coalition) for liar in self.liars}

    # ---- the loop --------------------------------------------------------------------------

    def run(self) -> SimOutcome:
        for drone in self.daemons:
            self._turn(drone)
        while not self._finished() and self.clock.now < TIME_LIMIT_S:
            if not self._step_once():
                break
        return self._outcome()

    def _step_once(self) -> bool:
        delivery_at = self.network.next_time()
        turn_at = self._turns[0][0] if self._turns else None
        if delivery_at is None and turn_at is None:
            return False
        if turn_at is None or (delivery_at is not None and delivery_at <= turn_at):
            delivery = self.network.pop()
            self.clock.now = delivery.at
            endpoint = self.network.endpoint(delivery.recipient)
            if endpoint.wakes_for(delivery.key):
                self._turn(delivery.recipient)
            return True
        at, _, drone = heapq.heappop(self._turns)
        if self._scheduled.get(drone) == at:  # not overtaken by a later schedule
            self.clock.now = at
            self._turn(drone)
        return True

    def _turn(self, drone: DroneId) -> None:
        if drone in self.network.departed:
            return
        daemon = self.daemons[drone]
        daemon.turn()
        now = daemon.mission_time(self.clock.now)
        due = daemon.next_due_s(now)
        if due < float("inf") and self._scheduled.get(drone) != due:
            self._scheduled[drone] = max(due, now)
            heapq.heappush(self._turns, (self._scheduled[drone], next(self._seq), drone))

    def _finished(self) -> bool:
        return not self._flying - self.network.departed

    # ---- what the shells report ------------------------------------------------------------

    def _record(self, drone: DroneId, action: ev.Action, now: float) -> None:
        log = self.logs[drone]
        if isinstance(action, ev.FlyTo):
            self._depart_at(action.step)
        elif isinstance(action, ev.Decided):
            log.decisions[action.step] = action
        elif isinstance(action, ev.Abstained):
            log.abstentions.append(action)
        elif isinstance(action, ev.Withdrew):
            log.withdrawals.append(action)
        elif isinstance(action, ev.Excluded):
            log.exclusions.append((self.daemons[drone].node.step, action))
        elif isinstance(action, ev.Aborted):
            log.aborted = action
            self._flying.discard(drone)
        elif isinstance(action, ev.Finished):
            log.finished = True
            self._flying.discard(drone)

    def _depart_at(self, step: int) -> None:
        """The first drone to start `step` marks the swarm's arrival there: the drones
        scheduled to leave at this waypoint are gone, and every other drone's next turn
        (due now) sees their liveliness tokens vanish."""
        if step in self._departures_done:
            return
        self._departures_done.add(step)
        leaving = {drone for s, drone in self.config.departures if s == step}
        if not leaving:
            return
        self.network.depart(leaving)
        for drone in self.network.alive():
            self._scheduled[drone] = self.clock.now
            heapq.heappush(self._turns, (self.clock.now, next(self._seq), drone))

    # ---- the liars' view -----------------------------------------------------------------------

    def _view(self, drone: DroneId, now: float) -> LieView:
        node = self.daemons[drone].node
        nodes = {liar: self.daemons[liar].node for liar in self.liars}
        own = {
            liar: n.round.own_pos or self.vehicles[liar].target_enu_m
            for liar, n in nodes.items()
            if n.step == node.step
        }
        honest = {
            sender: pos
            for n in nodes.values()
            for sender, (pos, _) in n.round.reveals.items()
            if sender not in self.liars and n.round.attempt == node.attempt
        }
        expected = len(node.members - self.liars - node.round.withdrawn)
        return LieView(now, node.step, node.attempt, own, honest, expected)

    def _outcome(self) -> SimOutcome:
        total: Counter[str] = Counter()
        outsiders: Counter[str] = Counter()
        recovery: Counter[str] = Counter()
        for drone, daemon in self.daemons.items():
            total.update(daemon.rejections)
            outsiders.update(daemon.outsiders)
            if drone not in self.liars:
                recovery.update(daemon.node.recovery)
        return SimOutcome(
            manifest=self.manifest,
            truth=self.truth,
            liars=self.liars,
            logs=self.logs,
            rejections=total,
            end_time_s=self.clock.now,
            messages_sent=self.network.sent,
            messages_lost=self.network.lost,
            aimed_lies=self.coalition.aimed if self.liars else 0,
            departed=frozenset(self.network.departed),
            outsiders=outsiders,
            recovery=recovery,
        )


def simulate(manifest: Manifest, clues: list[Clue], truth: Truth, config: SimConfig) -> SimOutcome:
    """Run one mission to the end (every honest drone finished or aborted)."""
    return Simulation(manifest, clues, truth, config).run()


__all__ = ["DroneLog", "SimConfig", "SimOutcome", "Simulation", "VirtualClock", "simulate"]
