"""The only loop: bus -> codec -> protocol core -> vehicle and bus, for one drone.

Theory of operation
-------------------
One thread does everything. Each turn it reads the wall clock and derives mission
time, now = (monotonic() - t0) · time_scale, then in this order:

  1. membership: a change in `bus.alive()` becomes a `Membership` event;
  2. the vehicle: `poll(now)` gives `Arrived`/`Fix` events (stamped when they happened);
  3. the bus: the drain goes through the intake policy (`swarmd.intake`: set aside
     by key, Decides of the current step deferred to a second batch, decoded and
     authenticated by our MAC tag, Evidence unwrapped, early messages held). RF
     samples go to the vehicle; each batch goes to the core in one `Node.handle_all`,
     which checks its phase conditions once, not per message. After every core call
     the intake hands over what it held for the step, attempt or point just reached;
  4. timers: delayed posts and wake-ups of the outgoing hook that fell due;
  5. a `Tick` once the core's next deadline has passed.

Every action the core returns is carried out at once: `Publish` is signed, framed with
MAC tags (`swarmd.codec`, "Frames") and put on `keys.message(...)` (through the hook, if
there is one; an Evidence only if every envelope it quotes verifies), `FlyTo` goes to
the vehicle, the rest is logged. Then the loop sleeps in `bus.wait` until a sample arrives or the
next thing falls due, never longer than MAX_WAIT_S, so a signal is seen promptly.

Before the mission starts the daemon waits (wall seconds) until every roster
member's liveliness token is present or `start_wait_s` passes; samples that arrive
meanwhile are held by the intake and fed after `Node.start`. After DONE or ABORTED it lingers
`linger_s` (wall) so its last messages get out, then returns. A drone that finished on a
decision of its own lingers longer, still answering for the final step (asks and
abstentions, `swarmd.core.recovery`): until every other live member has published its
decision of that step, or `answer_window_s` (mission) has passed. The bus is closed on
every way out, exceptions included.
"""

from __future__ import annotations

import heapq
import itertools
import os
import signal
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from math import inf

import msgpack
import numpy as np

from swarmd import codec, eventlog
from swarmd.core import events as ev
from swarmd.core.geometry import IntArray
from swarmd.core.messages import DroneId, Evidence, Message, MessageKind, Reveal, kind_of
from swarmd.core.node import Node, Phase
from swarmd.core.randomness import Randomness
from swarmd.core.reasons import Reason
from swarmd.crypto import PairwiseMacs, Signer
from swarmd.disclosure import PositionDisclosure
from swarmd.errors import PeerMisbehaved
from swarmd.eventlog import EventLog
from swarmd.hooks import HookOutput, OutgoingHook, Post, WakeAfter
from swarmd.intake import DeliberateLoss, Intake
from swarmd.mission import Clue, Manifest, protocol_params
from swarmd.replays import Copies
from swarmd.rfenv import RFEnvironment
from swarmd.transport import keys
from swarmd.transport.base import Bus
from swarmd.vehicle.autopilot import AutopilotVehicle
from swarmd.vehicle.base import Vehicle

EXIT_FINISHED = 0
EXIT_ABORTED = 1
EXIT_CRASHED = 70  # EX_SOFTWARE: our own bug; the traceback is on stderr
MAX_WAIT_S = 0.05  # wall: the longest the loop sleeps, so signals are seen promptly
# The phases whose core wants the vehicle's events (arrival, fixes) as they happen. In
# the others the loop need not wake for them: it polls on its next turn anyway.
_VEHICLE_PHASES = frozenset({Phase.FLY, Phase.MEASURE})


class SystemRandomness:
    """The core's `Randomness` in a drone: every draw from the kernel (`os.urandom`).

    Nonces hide positions until they are revealed, so they come from a cryptographic
    generator, never a seeded one; RANSAC's subsets may as well come from the same."""

    def bytes(self, length: int) -> bytes:
        return os.urandom(length)

    def integers(self, low: int, high: int, size: tuple[int, int]) -> IntArray:
        raw = np.frombuffer(os.urandom(8 * size[0] * size[1]), dtype=np.uint64)
        # The modulo's bias is at most span / 2^64: nil for a few hundred drones.
        return (raw % np.uint64(high - low)).astype(np.intp).reshape(size) + low


@dataclass(frozen=True)
class DaemonConfig:
    """Run options. Mission seconds run `time_scale` times faster than wall seconds."""

    time_scale: float = 1.0
    start_wait_s: float = 30.0  # wall
    linger_s: float = 1.0  # wall
    # Mission seconds a finished drone keeps answering for the final step (None: one
    # more full attempt's deadlines, `answer_window_s`).
    answer_window_s: float | None = None
    telemetry_period_s: float | None = 0.25  # wall; None: no telemetry (the simulator)
    test_drop: DeliberateLoss | None = None  # a test aid: the intake loses frames on purpose


@dataclass(frozen=True)
class ExitStatus:
    """How the daemon ended: the process exit code and why."""

    code: int
    reason: str


@dataclass(order=True)
class _Timer:
    due_s: float
    seq: int
    item: HookOutput = field(compare=False)


class Daemon:
    """One drone: the protocol core joined to a bus and a vehicle (see the module doc)."""

    def __init__(
        self,
        manifest: Manifest,
        clue: Clue,
        bus: Bus,
        vehicle: Vehicle,
        log: EventLog,
        *,
        config: DaemonConfig | None = None,
        outgoing: OutgoingHook | None = None,
        clock: Callable[[], float] = time.monotonic,
        rng: Randomness | None = None,
        on_action: Callable[[ev.Action, float], None] | None = None,
        on_telemetry: Callable[[float], None] | None = None,
        disclosure: PositionDisclosure | None = None,
        rf_env: RFEnvironment | None = None,
    ) -> None:
        self.manifest, self.bus, self.vehicle, self.log = manifest, bus, vehicle, log
        self.config = config or DaemonConfig()
        self.outgoing, self.clock, self.on_action = outgoing, clock, on_action
        self.on_telemetry = on_telemetry  # called with the mission time on telemetry ticks
        self.me = DroneId(clue.drone_id)
        self.mission = manifest.mission_id
        offsets = tuple(step.offset_enu_m for step in clue.steps)
        self.node = Node(protocol_params(manifest), self.me, offsets, rng or SystemRandomness())
        self.signer = Signer.from_hex(clue.private_key)
        self.decoder = codec.Decoder.from_manifest(manifest)
        self.macs = PairwiseMacs(self.signer, manifest.drone_keys, self.me, self.mission)
        self.roster = self.node.params.roster
        # What telemetry (and the GCS, which shares it) may show: nothing ahead of a Reveal.
        self.disclosure = disclosure or PositionDisclosure(vehicle, manifest.waypoints)
        # Only emitters the launcher authorised act on the vehicle (swarmd.rfenv).
        self.rf = rf_env or RFEnvironment.pinned(self.mission, clue.authority_key)
        # Checked once: a runtime Protocol check costs a look-up per member, every turn.
        self._autopilot = vehicle if isinstance(vehicle, AutopilotVehicle) else None
        self._ap_reading: tuple[float, float] | None = None  # (wall, autopilot s)
        self._ap_now_s = 0.0  # the latest mission time given, with an autopilot
        self.intake = Intake(
            self.mission,
            self.decoder,
            self.macs,
            hooked=outgoing is not None,
            test_drop=self.config.test_drop,
            copies=Copies(),
        )
        self._created_wall = clock()
        self.t0: float | None = None
        self.status: ExitStatus | None = None
        self._linger_until = 0.0
        self._answer_until = 0.0  # mission time: answering for the final step until then
        self._timers: list[_Timer] = []
        self._seq = itertools.count()
        self._alive: frozenset[DroneId] = frozenset()
        self._shown: tuple[int, int, str] | None = None
        self._next_telemetry = 0.0
        self._shut = False

    # ---- the loop -------------------------------------------------------------------------

    def run(self, should_stop: Callable[[], int | None] = lambda: None) -> ExitStatus:
        """Run until the mission ends (and the linger passes) or `should_stop()` returns
        a signal number; always closes the bus and logs `exit`."""
        status = ExitStatus(EXIT_CRASHED, "crashed")
        try:
            while True:
                signo = should_stop()
                if signo is not None:
                    status = ExitStatus(128 + signo, f"signal {signal.Signals(signo).name}")
                    break
                done = self.turn()
                if done is not None:
                    status = done
                    break
                self.bus.wait(self.wait_s())
        except BaseException as err:
            status = ExitStatus(EXIT_CRASHED, f"crashed: {type(err).__name__}: {err}")
            raise
        finally:
            self.shutdown(status)
        return status

    def shutdown(self, status: ExitStatus) -> None:
        """Log `exit` with `status` and close the bus (what `run` does on its way out)."""
        if not self._shut:
            self._shut = True
            self._log_exit(status)
        self.bus.close()

    def turn(self) -> ExitStatus | None:
        """One non-blocking pass of the loop; the exit status once it is time to exit."""
        wall = self.clock()
        if self.t0 is None:
            self.intake.hold_until_start(self.bus.drain())
            waited = wall - self._created_wall
            if self.roster <= self.bus.alive() or waited >= self.config.start_wait_s:
                self._start(wall, waited)
            return None
        if self.status is not None:
            if self._answering(wall):
                wanted = [s for s in self.bus.drain() if self.intake.answerable(s[0])]
                self._receive_all(wanted, self.mission_time(wall))
                return None
            self.bus.drain()  # lingering: our last messages are going out; theirs are moot
            return self.status if wall >= self._linger_until else None
        now = self.mission_time(wall)
        self._check_membership(now)
        for event in self.vehicle.poll(now):
            # The core reads fixes only while measuring: outside that, one would cost a
            # pass over its phase conditions and change nothing.
            if not isinstance(event, ev.Fix) or self.node.phase is Phase.MEASURE:
                self._feed(event)
        self._receive_all(self.bus.drain(), now)
        self._core(self.intake.release(self.node, now), now)  # arrived: the left Decides
        self._fire_timers(now)
        deadline = self.node.next_deadline()
        if deadline is not None and now >= deadline:
            self._feed(ev.Tick(now))
        self._telemetry(wall, now)
        self._check_end(wall)
        return None

    def wait_s(self) -> float:
        """How long (wall) the loop may sleep before something falls due."""
        wall = self.clock()
        if self.t0 is None or self.status is not None:
            return MAX_WAIT_S
        now = self.mission_time(wall)
        wait = (self.next_due_s(now) - now) / self.config.time_scale
        return max(0.0, min(wait, self._next_telemetry - wall, MAX_WAIT_S))

    def next_due_s(self, now: float) -> float:
        """The mission time of the next thing a turn would act on, short of a sample
        arriving (inf: nothing): the core's deadline, a hook's timer, or the vehicle's
        next event while the core wants it (flying or measuring)."""
        due = now + self.vehicle.poll_interval_s if self.node.phase in _VEHICLE_PHASES else inf
        deadline = self.node.next_deadline()
        if deadline is not None:
            due = min(due, deadline)
        if self._timers:
            due = min(due, self._timers[0].due_s)
        return due

    @property
    def rejections(self) -> Counter[Reason]:
        """Refused input by reason: the core's count plus what the intake dropped, and
        what authenticated senders' own queues had no room for (not `outsiders`)."""
        counts = self.node.rejections.copy()
        by_intake = (
            (Reason.STALE_STEP, self.intake.stale_dropped),
            (Reason.TEST_DROPPED, self.intake.test_dropped),
            (Reason.QUEUE_FULL, self._queue_full(insiders=True)),
        )
        for reason, count in by_intake:
            if count:
                counts[reason] += count
        return counts

    @property
    def outsiders(self) -> Counter[Reason]:
        """What was refused before its sender was authenticated, by reason: the bus's
        screen (`swarmd.screen`), the intake (frames no tag vouched for, replays), and
        the queues of RF and other keys that overflowed (docs/security.md §4). RF
        samples that do not decode or are not authorised stay `bad_rf` in `rejections`."""
        counts = Counter(getattr(self.bus, "outsiders", {}))
        counts.update(self.intake.outsiders)
        full = self._queue_full(insiders=False)
        if full:
            counts[Reason.QUEUE_FULL] += full
        return counts

    def _queue_full(self, *, insiders: bool) -> int:
        """Samples the bus's queues dropped: those of roster members' own (screened,
        so authenticated) queues, or of the rest (RF, other keys)."""
        dropped: Counter[str] = Counter(getattr(self.bus, "dropped", {}))
        return sum(n for source, n in dropped.items() if source.isdecimal() is insiders)

    def mission_time(self, wall: float) -> float:
        """Mission seconds at wall-clock reading `wall` (0 until the mission starts).

        With an autopilot that keeps time (a SITL behind its --speedup on a loaded
        machine), mission time follows the autopilot's clock: its last reading, plus
        the wall time since then at the time scale, never going back. The deadlines
        are then the vehicle's own: a flight that takes the autopilot 10 s is not cut
        short because the host's clock ran 8 % faster."""
        if self.t0 is None:
            return 0.0
        now = (wall - self.t0) * self.config.time_scale
        if self._autopilot is None:
            return now
        ap_s = self._autopilot.autopilot_time_s
        if ap_s is not None:
            if self._ap_reading is None or ap_s != self._ap_reading[1]:
                self._ap_reading = (wall, ap_s)
            read_wall, read_s = self._ap_reading
            now = read_s + (wall - read_wall) * self.config.time_scale
        self._ap_now_s = max(self._ap_now_s, now)
        return self._ap_now_s

    # ---- start and end ----------------------------------------------------------------------

    def _start(self, wall: float, waited_s: float) -> None:
        self.t0 = wall
        alive = self.bus.alive()
        start = eventlog.Start(
            mission_id=self.mission,
            pid=os.getpid(),
            time_scale=self.config.time_scale,
            roster=tuple(sorted(self.roster)),
            alive=tuple(sorted(alive)),
            waited_s=round(waited_s, 3),
        )
        self.log.write(start, 0.0)
        self._apply(self.node.start(0.0), 0.0)
        self._check_membership(0.0)
        self._receive_all(self.intake.take_started(), 0.0)

    def _check_end(self, wall: float) -> None:
        fault = None if self._autopilot is None else self._autopilot.fault
        if self.node.phase is Phase.DONE:
            self.status = ExitStatus(EXIT_FINISHED, "finished")
        elif self.node.phase is Phase.ABORTED:
            self.status = ExitStatus(EXIT_ABORTED, "aborted")
        elif fault is not None and fault.final:
            # A pilot, a failsafe or a dead link has the vehicle for good: we leave the
            # swarm (our liveliness token goes with the process), never to fight them.
            self.status = ExitStatus(EXIT_ABORTED, f"vehicle {fault.kind}: {fault.reason}")
        if self.status is not None:
            self._linger_until = wall + self.config.linger_s
            self._answer_until = self.mission_time(wall) + self.answer_window_s

    @property
    def answer_window_s(self) -> float:
        """How long a finished drone answers for the final step: the configured window,
        or long enough for a peer's one more attempt (commit, reveal and decide
        deadlines and the hold between attempts)."""
        if self.config.answer_window_s is not None:
            return self.config.answer_window_s
        p = self.node.params
        return p.commit_timeout_s + p.reveal_timeout_s + p.decide_timeout_s + p.retry_hold_s

    def _answering(self, wall: float) -> bool:
        """Whether we still answer for the final step: we finished on our own decision,
        the window is open, and some live member has not published its decision."""
        node = self.node
        if node.phase is not Phase.DONE or node.left_decision is None:
            return False
        if self.mission_time(wall) >= self._answer_until:
            return False
        self._check_membership(self.mission_time(wall))
        others = self._alive - {self.me} - node.excluded
        return not others <= node.decisions.keys()

    def _log_exit(self, status: ExitStatus) -> None:
        record = eventlog.Exit(
            code=status.code,
            reason=status.reason,
            rejections=dict(sorted(self.rejections.items())),
            queue_overflow=int(getattr(self.bus, "overflow", 0)),
            outsiders=dict(sorted(self.outsiders.items())),
            recovery=dict(sorted(self.node.recovery.items())),
        )
        self.log.write(record, self.mission_time(self.clock()))

    # ---- input --------------------------------------------------------------------------------

    def _check_membership(self, now: float) -> None:
        alive = self.bus.alive()
        if alive != self._alive:
            self._alive = alive
            self.log.write(eventlog.Membership(alive=tuple(sorted(alive))), now)
            self._feed(ev.Membership(now, alive))

    def _receive_all(self, samples: list[tuple[str, bytes]], now: float) -> None:
        """Run one drain through the intake (`swarmd.intake`) and feed the core: RF to
        the vehicle, the frames in one `Node.handle_all`, then the deferred Decides."""
        drain = self.intake.sort(samples, self.node.step)
        events: list[ev.Event] = []
        for off in self.rf.expire():
            self.vehicle.sense_rf(off, now)
        for payload in drain.rf:
            emitter = self.rf.admit(payload)
            if emitter is None:
                events.append(ev.Rejected(now, Reason.BAD_RF))
            else:
                self.vehicle.sense_rf(emitter, now)
        observe = None if self.outgoing is None else self.outgoing.observe
        if observe is not None:
            for key, payload in drain.other:
                observe(key, payload, None, now)
        events += self.intake.admit(drain.frames, self.node, now, observe)
        self._core(events, now)
        # Admitted only now: against the step the first batch may have moved the core to.
        self._core(self.intake.admit(drain.decides, self.node, now, observe), now)

    def _core(self, events: list[ev.Event], now: float) -> None:
        """Feed `events` to the core and carry out its actions; then feed whatever the
        intake held for the step, attempt or point the core has now reached."""
        while events:
            self._apply(self.node.handle_all(events), now)
            events = self.intake.release(self.node, now)

    def _quiet_left_decides(self, step: int) -> None:
        """Flying to `step`'s point: the Decides of the step before, which arrive now by
        the hundred, need not wake the loop (the intake holds them until we are at the
        point anyway). On two cores shared by a hundred drones, a loop turn for each
        one took CPU from the peers still solving that step."""
        if self.outgoing is None and step >= 1:
            self.bus.quiet((keys.phase_prefix(self.mission, step - 1, MessageKind.DECIDE),))

    def _feed(self, event: ev.Event) -> None:
        self._core([event], event.now)

    # ---- output -------------------------------------------------------------------------------

    def _apply(self, actions: list[ev.Action], now: float) -> None:
        for action in actions:
            if self.on_action is not None:
                self.on_action(action, now)
            if isinstance(action, ev.Publish):
                self._publish(action.message, now)
            elif isinstance(action, ev.FlyTo):
                self._quiet_left_decides(action.step)
                self.disclosure.flying(action.step)
                self.vehicle.goto(action.target_enu_m)
                self.log.write(eventlog.Fly(action.step, action.target_enu_m), now)
            else:
                self._log_action(action, now)
        self._log_phase(now)

    def _log_action(self, action: ev.Action, now: float) -> None:
        record = _record_of(action, self.node.step)
        if record is not None:
            self.log.write(record, now)

    def _log_phase(self, now: float) -> None:
        shown = (self.node.step, self.node.attempt, self.node.phase.value)
        if shown != self._shown:
            self._shown = shown
            self.log.write(eventlog.PhaseChanged(*shown), now)

    def _publish(self, message: Message, now: float) -> None:
        if isinstance(message, Evidence) and not self._quotes_hold(message, now):
            return
        if self.outgoing is None:
            self._post(Post(message))
        else:
            self._schedule(self.outgoing.outgoing(message, self.node, now), now)

    def _schedule(self, outputs: list[HookOutput], now: float) -> None:
        for item in outputs:
            delay_s = item.after_s if isinstance(item, WakeAfter) else item.delay_s
            if delay_s > 0 or isinstance(item, WakeAfter):
                heapq.heappush(self._timers, _Timer(now + delay_s, next(self._seq), item))
            else:
                self._post(item)

    def _fire_timers(self, now: float) -> None:
        while self._timers and self._timers[0].due_s <= now:
            item = heapq.heappop(self._timers).item
            if isinstance(item, Post):
                self._post(item)
            elif self.outgoing is not None:
                self._schedule(self.outgoing.wake(self.node, now), now)

    def _quotes_hold(self, evidence: Evidence, now: float) -> bool:
        """Whether every envelope we quote verifies. We accepted them on a MAC, which
        convinces only us: a liar that sent a good tag with a bad signature would make
        our evidence fail at every peer, and peers blame whoever quotes such a thing."""
        for quoted in evidence.envelopes:
            try:
                self.decoder.decode(quoted)
            except PeerMisbehaved as err:
                self.log.write(eventlog.EvidenceWithheld(evidence.accused, err.reason), now)
                return False
        return True

    def _post(self, post: Post) -> None:
        if isinstance(post.payload, bytes):  # a frame, verbatim (a replay, say)
            self.bus.publish(post.key or self._key_of(post.payload), post.payload, post.to)
            return
        h = post.payload.header
        key = post.key or keys.message(self.mission, h.step, kind_of(post.payload), h.sender)
        frame = codec.frame(codec.encode(post.payload, self.signer), self.macs)
        self.bus.publish(key, frame, post.to)
        if isinstance(post.payload, Reveal):
            self.disclosure.revealed(h.step)
            now = self.mission_time(self.clock())
            self.log.write(eventlog.Revealed(h.step, h.attempt), now)

    def _key_of(self, frame: bytes) -> str:
        try:
            m = self.decoder.decode(codec.unframe(frame, self.decoder.roster))
        except (PeerMisbehaved, ValueError):
            return keys.raw_message(self.mission, self.node.step, self.me)
        return keys.message(self.mission, m.header.step, kind_of(m), m.header.sender)

    def _telemetry(self, wall: float, now: float) -> None:
        period = self.config.telemetry_period_s
        if period is None or wall < self._next_telemetry:
            return
        self._next_telemetry = wall + period
        report = {
            "drone": int(self.me),
            "step": self.node.step,
            "attempt": self.node.attempt,
            "phase": self.node.phase.value,
            "pos_enu_m": list(self.disclosure.position_enu_m()),
            "withheld": self.disclosure.withholding,
            "t_mission": now,
        }
        self.bus.publish(keys.telemetry(self.mission, self.me), msgpack.packb(report))
        if self.on_telemetry is not None:
            self.on_telemetry(now)


def _record_of(action: ev.Action, step: int) -> eventlog.Record | None:
    """The log record of a core action that is only logged (None: not one); `step`
    is the core's, for an exclusion, which does not name one."""
    a = action
    if isinstance(a, ev.Decided):
        return eventlog.Decided(
            a.step,
            a.attempt,
            a.waypoint_enu_m,
            a.inliers,
            a.outliers,
            a.adopted,
            a.reports,
            a.threshold,
        )
    if isinstance(a, ev.Abstained):
        return eventlog.Abstained(a.step, a.attempt, a.reason, a.reports, a.threshold)
    if isinstance(a, ev.Withdrew):
        return eventlog.Withdrew(a.step, a.attempt, a.reason)
    if isinstance(a, ev.Excluded):
        # The envelope's "drone" stays the logger, as on every line; the peer is "excluded".
        return eventlog.Excluded(step, a.drone, a.reason)
    if isinstance(a, ev.Aborted):
        return eventlog.Aborted(a.step, a.reason)
    if isinstance(a, ev.Finished):
        return eventlog.Finished(a.waypoint_enu_m)
    return None


__all__ = [
    "EXIT_ABORTED",
    "EXIT_CRASHED",
    "EXIT_FINISHED",
    "Daemon",
    "DaemonConfig",
    "ExitStatus",
    "SystemRandomness",
]
