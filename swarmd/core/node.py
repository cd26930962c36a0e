"""One drone's protocol core: a sans-I/O state machine (feed events, collect actions).

`Node.handle` takes an event (`swarmd.core.events`) and returns the actions it causes.
The phases, the one table of their transitions and the theory of operation are in
`swarmd.core.phases`. The node takes peers' messages in, detects triggers (events,
outcomes, and the deadlines of `swarmd.core.triggers`) and `_fire` applies the table's
entry, running its effects (`swarmd.core.effects`). The concerns around it have
modules of their own: where a message belongs by step and attempt (`placement`),
equivocation and relayed copies (`evidence`), adopting peers' decisions
(`adoption`), our own held decision (`decision`) and the bookkeeping of one attempt
(`round`). Bad peer input is counted by reason (`swarmd.core.reasons`) and dropped:
it never raises. Our own bugs raise.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from swarmd.core import effects, evidence, recovery, triggers
from swarmd.core import events as ev
from swarmd.core.adoption import adoptable, decisions_needed
from swarmd.core.decision import OwnDecision, StepEnd, own_decision
from swarmd.core.geometry import Solution, solve
from swarmd.core.messages import (
    Abstain,
    Ask,
    Commit,
    Decide,
    DroneId,
    Evidence,
    Message,
    Reveal,
    Withdraw,
    commitment_digest,
)
from swarmd.core.params import ProtocolParams
from swarmd.core.phases import (
    TERMINAL,
    TRANSITIONS,
    Effect,
    IllegalTransitionError,
    Phase,
    PollNotSettledError,
    Trigger,
    UnplacedMessageError,
)
from swarmd.core.placement import Placement, placement
from swarmd.core.randomness import Randomness
from swarmd.core.reasons import Reason
from swarmd.core.round import Round

__all__ = [
    "IllegalTransitionError",
    "Node",
    "Phase",
    "PollNotSettledError",
    "UnplacedMessageError",
]

# Each pass of `_poll` fires a transition or stops, and deadlines count from `now`, so a
# drain settles in a handful of passes; more means a loop that never settles.
MAX_POLL_PASSES = 16


@dataclass
class Node:
    """The protocol core of drone `me`. Construct, call `start`, then `handle` events."""

    params: ProtocolParams
    me: DroneId
    offsets: tuple[tuple[float, ...], ...]  # δ_{me,s} for every step (the secret clue)
    rng: Randomness  # nonces and RANSAC draws (swarmd.core.randomness)
    phase: Phase = Phase.FLY  # set by `_fire` alone, from phases.TRANSITIONS
    step: int = 0
    attempt: int = 0
    base: tuple[float, ...] = ()
    phase_since: float = 0.0  # when the phase was last entered
    fixes: list[tuple[float, ...]] = field(default_factory=list)
    round: Round = field(default_factory=lambda: Round(0, 0, 0.0))
    left_round: Round | None = None  # the round of the step we last moved on from
    decisions: dict[DroneId, Decide] = field(default_factory=dict)
    left_decision: OwnDecision | None = None  # ours, for the step we last decided and left
    alive: frozenset[DroneId] = frozenset()
    excluded: set[DroneId] = field(default_factory=set)
    strikes: Counter[DroneId] = field(default_factory=Counter)
    rejections: Counter[Reason] = field(default_factory=Counter)
    records: dict[evidence.Slot, evidence.Record] = field(default_factory=dict)
    arrived: bool = False  # at this step's target
    solved_with: tuple[ev.Reports, int] = ((), 0)  # last solve's reports and threshold
    # Members heard from in this step (any attempt), and those not heard from in the
    # whole of the step before: the commit wait does not wait for the latter.
    heard: set[DroneId] = field(default_factory=set)
    quiet: frozenset[DroneId] = frozenset()
    # Recovery (swarmd.core.recovery): asks answered per (asker, step, attempt), when
    # each message (ours, or a peer's we relayed) was last sent again, and counts.
    answered: Counter[tuple[DroneId, int, int]] = field(default_factory=Counter)
    resent_at: dict[recovery.ResentSlot, float] = field(default_factory=dict)
    recovery: Counter[str] = field(default_factory=Counter)
    _out: list[ev.Action] = field(default_factory=list)
    _adoption_due: bool = False  # decisions arrived since the last adoption check
    _members_key: tuple[frozenset[DroneId], int] | None = None
    _members: frozenset[DroneId] = frozenset()

    # ---- public API -------------------------------------------------------------------

    def start(self, now: float) -> list[ev.Action]:
        """Begin the mission at the launch point: fly to the first clue."""
        self.alive = self.alive or self.params.roster
        self.base = self.params.launch_enu_m
        self._out = []
        self._fire(Trigger.START, now)
        return self._flush()

    def handle(self, event: ev.Event) -> list[ev.Action]:
        """Feed one event; returns the actions it causes, in order."""
        return self.handle_all((event,))

    def handle_all(self, events: Sequence[ev.Event]) -> list[ev.Action]:
        """Feed events that arrived together (one drain of the bus, all at one `now`).

        Each is dispatched in order, then the phase conditions are checked once at the
        last one's time (they share one `now`, so no deadline falls between them). What
        changes phase inside a message (the first reveal freezing the commit set) still
        happens in dispatch; the rest waits for the one check, solving before adopting,
        as feeding them one by one would. At n = 100 a phase brings 99 messages, and
        re-checking every condition after each would cost more than the messages."""
        self._out = []
        if events and self.phase is Phase.DONE:
            for event in events:
                self._answer_finished(event)
        elif events and self.phase not in TERMINAL:
            for event in events:
                self._dispatch(event)
            self._poll(events[-1].now)
        return self._flush()

    def next_deadline(self) -> float | None:
        """The earliest time at which a Tick could change anything (None: no deadline)."""
        return triggers.next_deadline(self)

    @property
    def members(self) -> frozenset[DroneId]:
        """Live, non-excluded roster members."""
        # Asked several times per event; `excluded` only grows, so its size is its version.
        key = (self.alive, len(self.excluded))
        if self._members_key != key:
            self._members_key, self._members = key, self.alive - frozenset(self.excluded)
        return self._members

    # ---- events and messages ----------------------------------------------------------

    def _dispatch(self, event: ev.Event) -> None:
        if isinstance(event, ev.Received):
            self._on_received(event)
        elif isinstance(event, ev.Rejected):
            self.rejections[event.reason] += 1
        elif isinstance(event, ev.Arrived):
            self.arrived = True
            if self.phase is Phase.FLY:
                self._fire(Trigger.ARRIVED, event.now)
        elif isinstance(event, ev.Fix) and self.phase is Phase.MEASURE:
            self.fixes.append(event.pos_enu_m)
        elif isinstance(event, ev.Membership):
            self.alive = event.alive & self.params.roster

    def _on_received(self, event: ev.Received) -> None:
        msg = event.message
        sender = msg.header.sender
        if sender == self.me:
            return  # our own publication looped back
        if sender in self.excluded:
            self.rejections[Reason.EXCLUDED_SENDER] += 1
            return
        where = placement(msg, self.step, self.attempt, self.left_decision is not None)
        # A relayed copy is evidence, and input too if it answers an ask (recovery).
        usable = not event.relayed or recovery.usable_copy(msg, where)
        stopped = evidence.take(self, msg, event.envelope, as_input=usable)
        if stopped is not None:
            self._out += stopped  # a duplicate, or an equivocation proved
            return
        if not usable:
            return  # only ever evidence
        if msg.header.step == self.step:
            self.heard.add(sender)
        if where is Placement.NOW:
            self._route(msg, event)
        elif where is Placement.LEFT and isinstance(msg, Decide):
            self._out += evidence.relay(self, msg)
        elif where is Placement.LEFT and isinstance(msg, Ask):
            self._out += recovery.answer(self, msg, event.now)
        elif where is Placement.LEFT:
            self._out += effects.answer(self, msg.header.attempt)  # a peer asks for ours
        elif where is Placement.LATER:
            raise UnplacedMessageError(f"{msg.header} at step {self.step}, attempt {self.attempt}")
        else:
            self.rejections[where] += 1

    def _route(self, msg: Message, event: ev.Received) -> None:
        if not isinstance(msg, Ask | Evidence):
            self.round.news_at = event.now  # asks wait while the attempt still has news
        if isinstance(msg, Commit):
            self._count(self.round.add_commit(msg.header.sender, msg.digest))
            early = self.round.early.pop(msg.header.sender, None)
            if early is not None:
                self._on_reveal(early[0], ev.Received(event.now, early[0], early[1]))
        elif isinstance(msg, Reveal):
            self._on_reveal(msg, event)
        elif isinstance(msg, Withdraw):
            self.round.withdrawn.add(msg.header.sender)
        elif isinstance(msg, Decide):
            self.decisions[msg.header.sender] = msg
            self._out += evidence.relay(self, msg)
            self._adoption_due = True  # `_poll` looks for a waypoint to adopt
        elif isinstance(msg, Abstain):
            self.round.abstained.add(msg.header.sender)  # our Decide, once made, goes out
        elif isinstance(msg, Ask):
            self._out += recovery.answer(self, msg, event.now)

    def _answer_finished(self, event: ev.Event) -> None:
        """DONE: we still answer for the final step (asks, abstentions), and note who
        decided it, so the shell knows when nobody can need us any more."""
        if not isinstance(event, ev.Received) or event.relayed:
            return
        msg, sender = event.message, event.message.header.sender
        if msg.header.step != self.step or sender == self.me or sender in self.excluded:
            return
        if evidence.take(self, msg, event.envelope, as_input=True) is not None:
            return  # a duplicate (counted); an equivocation no longer changes anything
        if isinstance(msg, Ask):
            self._out += recovery.answer(self, msg, event.now)
        elif isinstance(msg, Abstain):
            self._out += effects.answer(self, msg.header.attempt)
        elif isinstance(msg, Decide):
            self.decisions[sender] = msg

    def _on_reveal(self, msg: Reveal, event: ev.Received) -> None:
        sender, r, commit_reveal = msg.header.sender, self.round, self.params.commit_reveal
        if commit_reveal and not r.frozen and sender not in r.commits:
            r.early[sender] = (msg, event.envelope)  # its commitment is still in flight
            return
        if commit_reveal and not r.frozen:
            # The commit set is frozen at the first reveal seen, whatever our phase.
            if self.phase is Phase.COMMIT:
                self._fire(Trigger.FIRST_REVEAL, event.now)
            else:
                r.freeze(event.now)
        if commit_reveal:
            recovery.note_voucher(self, msg)
        self._accept_reveal(msg, event.envelope)
        for late, envelope in recovery.vouch(self):
            self.recovery["commits_vouched"] += 1
            self._accept_reveal(late, envelope)

    def _accept_reveal(self, msg: Reveal, envelope: bytes) -> None:
        r, sender = self.round, msg.header.sender
        reason = r.add_reveal(msg, envelope, self.params.commit_reveal)
        if reason is Reason.UNCOMMITTED_REVEAL and sender not in r.unvouched:
            # Held until revealers vouch for the commitment it claims to open.
            claimed = commitment_digest(msg.header, msg.pos_enu_m, msg.nonce)
            r.unvouched[sender] = (msg, envelope, claimed)
        if reason is Reason.REVEAL_MISMATCH:
            self._out += evidence.strike(self, sender)
        self._count(reason)

    # ---- triggers and the table (swarmd.core.phases) ----------------------------------

    def _poll(self, now: float) -> None:
        """Fire every trigger whose condition holds at `now`; then, if decisions came
        in and we have none of our own, see whether one can be adopted."""
        for _ in range(MAX_POLL_PASSES):
            trigger = triggers.due(self, now)
            if trigger is not None:
                self._fire(trigger, now)
                continue
            if not self._adoption_due or self.phase in TERMINAL:
                return  # nothing to adopt, or nothing left to adopt for
            self._adoption_due = False
            self._try_adopt(now)  # a drone that decided itself has moved on already
        raise PollNotSettledError(
            f"still firing after {MAX_POLL_PASSES} passes at {now}: {self.phase.value},"
            f" step {self.step}, attempt {self.attempt}"
        )

    def _fire(
        self, trigger: Trigger, now: float, *, end: StepEnd | None = None, why: str = ""
    ) -> None:
        """Apply the table's entry for (phase, trigger): the only code that sets `phase`.

        `end` is how we leave the step (SOLVED, ADOPTED, LAST_STEP), `why` the reason
        of an abstention."""
        entry = TRANSITIONS.get((self.phase, trigger))
        if entry is None:
            raise IllegalTransitionError(self.phase, trigger, self.step)
        self.phase = entry.next
        if entry.restarts:
            self.phase_since = now
        firing = effects.Firing(trigger, now, end, why)
        for effect in entry.effects:
            if effect is Effect.SOLVE:
                self._solve(now)
            elif effect is Effect.TRY_ADOPT:
                self._try_adopt(now)
            else:
                self._out += effects.apply(self, effect, firing)

    # ---- solving and adopting ---------------------------------------------------------

    def _live_count(self) -> int:
        """m_s for the roster-mode budget: live, non-excluded members (DESIGN §4.5).

        Withdrawn drones still count. They are alive and (as far as we know) honest;
        if they lowered f_s and T_s, liars who froze the commit set early could make
        honest latecomers withdraw until the liars' reports alone met the threshold."""
        return len(self.members)

    def _solve(self, now: float) -> None:
        """Solve the frozen round and fire the outcome."""
        p = self.params
        ids, points = self.round.points(frozenset(self.excluded))
        threshold = p.threshold_at(self.step, self._live_count())
        reveals = self.round.reveals  # `points` are their positions, as an array
        self.solved_with = (tuple((d, reveals[d][0]) for d in ids), threshold)
        if len(ids) < p.dim + 1:
            self._fire(Trigger.TOO_FEW_REPORTS, now, why="not_enough_reports")
            return
        result = solve(
            points,
            np.array(p.directions[self.step]),
            tolerance_m=p.tolerance_m,
            threshold=threshold,
            rng=self.rng,
            ambiguity_m=p.match_m,
            max_outliers=p.fault_budget_at(self.step, self._live_count()),
        )
        if not isinstance(result, Solution):
            self._fire(Trigger.NO_SOLUTION, now, why=result.reason.value)
            return
        own = own_decision(result, ids, effects.own_header(self), self.round)
        for drone in own.outliers:
            self._out += evidence.strike(self, drone)
        end = StepEnd(own.waypoint_enu_m, own.inliers, own.outliers, own)
        self._fire(self._leaving(Trigger.SOLVED), now, end=end)

    def _try_adopt(self, now: float) -> None:
        """Follow peers' decisions if enough of them match (swarmd.core.adoption)."""
        p = self.params
        budget = p.fault_budget_at(self.step, self._live_count())
        needed = decisions_needed(len(self.members), p.dim, budget)
        waypoint = adoptable(
            self.decisions, self.members, dim=p.dim, match_m=p.match_m, needed=needed
        )
        if waypoint is not None:
            self._fire(self._leaving(Trigger.ADOPTED), now, end=StepEnd(waypoint))

    def _leaving(self, trigger: Trigger) -> Trigger:
        """`trigger`, or LAST_STEP if the step we leave is the mission's last."""
        return Trigger.LAST_STEP if self.step + 1 >= self.params.steps else trigger

    # ---- small helpers ----------------------------------------------------------------

    def _count(self, reason: Reason | None) -> None:
        if reason is not None:
            self.rejections[reason] += 1

    def _flush(self) -> list[ev.Action]:
        out, self._out = self._out, []
        return out
