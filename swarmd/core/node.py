"""One drone's protocol core: a sans-I/O state machine (feed events, collect actions).

Theory of operation
-------------------
For each step s (and each retry `attempt` of it) a drone walks these phases:

  FLY      fly to Q_{s-1} + δ_{i,s}. Too slow (fly_timeout_s): withdraw, listen only.
  MEASURE  average GNSS fixes for measure_window_s. No fix: withdraw, listen only.
  COMMIT   publish H(p ‖ nonce); collect commitments until every live member has
           committed or withdrawn, the commit deadline passes, or a reveal is seen.
           The commit set is then frozen. (Skipped in plain-broadcast mode.)
  REVEAL   publish (p, nonce) reveal_delay_s after freezing (so that our own
           commitment reaches every peer before any reveal makes them freeze); accept
           reveals that match a frozen commitment, until all committers revealed or the
           reveal deadline passes. In plain mode this is the only collection phase,
           bounded by the commit deadline, and the reveal goes out at once.
  DECIDE   solve (swarmd.core.geometry) with threshold T_s = f_s + m*_s + 1.
           Decided: fly on at once (the certificate makes our own decision the
           truth; waiting for peers' would change nothing but the time). The
           Decide itself is held until someone needs it: it goes out when a peer
           abstains in that step, or when we stop flying to the next point (we
           arrived, or gave up), whichever is first; in the final step at once.
           No decision: publish an abstention, adopt if peers' decisions allow
           (below), and otherwise HOLD at the decide deadline.
  HOLD     wait retry_hold_s, then retry the step (attempt + 1); after max_retries
           failed attempts, ABORT (return to launch). Never follow a guess.

At any point before its own decision, a drone adopts a waypoint that more live peers
decided than the paper's bound of liars could forge (so at least one is honest).

Evidence: two different signed messages from one sender for the same (step, attempt,
phase) prove equivocation: the sender is excluded at once and the proof published.
Decisions list digests of the reveals they used; a mismatch with ours makes us relay
our copy, so whoever holds the other copy can prove the equivocation; decisions for
the step we have just left are checked so too, against the round we kept for it.

Why a Decide waits: a drone that decided needs nobody's Decide, so only abstainers
(to adopt) and the equivocation check above read them, and the check runs once the
reader is at its next point anyway. Sent at once, the N Decides of a step are a second
all-to-all fan-in that competes for the CPU and the links with the Reveals and solves
of the peers still deciding; held, they go out while the swarm flies.
Outliers get strikes; strike_limit strikes exclude locally. Bad peer input is counted
by reason and dropped: it never raises.
"""

from __future__ import annotations

import enum
import functools
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from swarmd.core import events as ev
from swarmd.core.geometry import FloatArray, Solution, solve
from swarmd.core.messages import (
    NONCE_BYTES,
    Abstain,
    Commit,
    Decide,
    DroneId,
    Evidence,
    Header,
    Message,
    MessageKind,
    Reveal,
    Withdraw,
    commitment_digest,
    kind_of,
    pack_seen,
)
from swarmd.core.params import ProtocolParams
from swarmd.core.placement import Placement, placement
from swarmd.core.randomness import Randomness
from swarmd.core.reasons import Reason
from swarmd.core.round import Round, header


class Phase(enum.Enum):
    FLY = "fly"
    MEASURE = "measure"
    COMMIT = "commit"
    REVEAL = "reveal"
    DECIDE = "decide"
    HOLD = "hold"
    DONE = "done"
    ABORTED = "aborted"


_ADVANCE = {Phase.FLY, Phase.DONE, Phase.ABORTED}  # moving on, finishing or giving up
TRANSITIONS: dict[Phase, frozenset[Phase]] = {
    Phase.FLY: frozenset({Phase.MEASURE, Phase.COMMIT, Phase.REVEAL, *_ADVANCE}),
    Phase.MEASURE: frozenset({Phase.COMMIT, Phase.REVEAL, *_ADVANCE}),
    Phase.COMMIT: frozenset({Phase.REVEAL, *_ADVANCE}),
    Phase.REVEAL: frozenset({Phase.DECIDE, *_ADVANCE}),
    Phase.DECIDE: frozenset({Phase.HOLD, *_ADVANCE}),
    Phase.HOLD: frozenset({Phase.MEASURE, Phase.COMMIT, Phase.REVEAL, *_ADVANCE}),
    Phase.DONE: frozenset(),
    Phase.ABORTED: frozenset(),
}
BUFFER_PER_DRONE = 16  # messages held for a later step or attempt, per roster member
RecordKey = tuple[DroneId, int, int, MessageKind]


@dataclass
class _Record:
    """The first envelope seen per (sender, step, attempt, kind), and how it came."""

    envelope: bytes
    message: Message
    direct: bool  # False: only seen relayed inside someone's evidence


@dataclass
class _OwnDecision:
    """Our decision for the step we left: whether its Decide is out, and which
    attempts' abstentions it has answered.

    The Decide itself is built when first asked for: its `seen` digests every reveal
    envelope of the round (a hash each, 99 at n = 100), and nobody needs it before
    it is released, which is after the step's decisions."""

    header: Header
    waypoint_enu_m: tuple[float, ...]
    inliers: tuple[DroneId, ...]
    outliers: tuple[DroneId, ...]
    reporters: tuple[DroneId, ...]  # whose reveals we used, ourselves included
    round: Round
    sent: bool = False
    answered: set[int] = field(default_factory=set)

    @functools.cached_property
    def decide(self) -> Decide:
        me, r = self.header.sender, self.round
        seen = pack_seen((d, r.reveal_digest(d) or b"") for d in self.reporters if d != me)
        return Decide(self.header, self.waypoint_enu_m, self.inliers, self.outliers, seen)


class IllegalTransitionError(RuntimeError):
    """Our own bug: the node tried a transition the table forbids."""


@dataclass
class Node:
    """The protocol core of drone `me`. Construct, call `start`, then `handle` events."""

    params: ProtocolParams
    me: DroneId
    offsets: tuple[tuple[float, ...], ...]  # δ_{me,s} for every step (the secret clue)
    rng: Randomness  # nonces and RANSAC draws (swarmd.core.randomness)
    phase: Phase = Phase.FLY
    step: int = 0
    attempt: int = 0
    base: tuple[float, ...] = ()
    phase_since: float = 0.0
    fixes: list[tuple[float, ...]] = field(default_factory=list)
    round: Round = field(default_factory=lambda: Round(0, 0, 0.0))
    left_round: Round | None = None  # the round of the step we last moved on from
    decisions: dict[DroneId, Decide] = field(default_factory=dict)
    left_decision: _OwnDecision | None = None  # ours, for the step we last decided and left
    alive: frozenset[DroneId] = frozenset()
    excluded: set[DroneId] = field(default_factory=set)
    strikes: Counter[DroneId] = field(default_factory=Counter)
    rejections: Counter[Reason] = field(default_factory=Counter)
    records: dict[RecordKey, _Record] = field(default_factory=dict)
    pending: list[ev.Received] = field(default_factory=list)
    arrived: bool = False  # at this step's target
    solved_with: tuple[ev.Reports, int] = ((), 0)  # last solve's reports and threshold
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
        self._begin_step(now)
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
        re-checking every condition after each cost more than the messages themselves."""
        self._out = []
        if events and self.phase not in (Phase.DONE, Phase.ABORTED):
            for event in events:
                self._dispatch(event)
            self._poll(events[-1].now)
        return self._flush()

    def next_deadline(self) -> float | None:
        """The earliest time at which a Tick could change anything (None: no deadline)."""
        p, phase = self.params, self.phase
        if phase is Phase.REVEAL:
            return min(self._reveal_deadline(), self._own_reveal_due())
        if phase is Phase.COMMIT:
            return self.round.started_at + p.commit_timeout_s
        wait = {
            Phase.FLY: p.fly_timeout_s,
            Phase.MEASURE: p.measure_window_s,
            Phase.DECIDE: p.decide_timeout_s,
            Phase.HOLD: p.retry_hold_s,
        }.get(phase)
        return None if wait is None else self.phase_since + wait

    @property
    def members(self) -> frozenset[DroneId]:
        """Live, non-excluded roster members."""
        # Asked several times per event; `excluded` only grows, so its size is its version.
        key = (self.alive, len(self.excluded))
        if self._members_key != key:
            self._members_key, self._members = key, self.alive - frozenset(self.excluded)
        return self._members

    # ---- event dispatch ---------------------------------------------------------------

    def _dispatch(self, event: ev.Event) -> None:
        if isinstance(event, ev.Received):
            self._on_received(event)
        elif isinstance(event, ev.Rejected):
            self.rejections[event.reason] += 1
        elif isinstance(event, ev.Arrived):
            self.arrived = True
            if self.phase is Phase.FLY:
                self._go(Phase.MEASURE, event.now)
        elif isinstance(event, ev.Fix) and self.phase is Phase.MEASURE:
            self.fixes.append(event.pos_enu_m)
        elif isinstance(event, ev.Membership):
            self.alive = event.alive & self.params.roster

    def _on_received(self, event: ev.Received, *, recorded: bool = False) -> None:
        msg = event.message
        sender = msg.header.sender
        if sender == self.me:
            return  # our own publication looped back
        if sender in self.excluded:
            self.rejections[Reason.EXCLUDED_SENDER] += 1
            return
        if not recorded and not self._record(msg, event.envelope, direct=not event.relayed):
            return
        if event.relayed:
            return
        where = placement(msg, self.step, self.attempt, self.left_decision is not None)
        if where is Placement.NOW:
            self._route(msg, event)
        elif where is Placement.LEFT and isinstance(msg, Decide):
            self._check_seen(msg)
        elif where is Placement.LEFT:
            self._answer_abstention(msg.header.attempt)
        elif where is Placement.LATER:
            self._hold_for_later(event)
        else:
            self.rejections[where] += 1

    def _route(self, msg: Message, event: ev.Received) -> None:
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
            self._on_decide(msg, event.now)
        elif isinstance(msg, Abstain):
            self.round.abstained.add(msg.header.sender)  # our Decide, once made, goes out

    def _on_reveal(self, msg: Reveal, event: ev.Received) -> None:
        sender = msg.header.sender
        if self.params.commit_reveal and not self.round.frozen and sender not in self.round.commits:
            self.round.early[sender] = (msg, event.envelope)  # its commitment is still in flight
            return
        if self.params.commit_reveal and not self.round.frozen:
            # The commit set is frozen at the first reveal seen, whatever our phase.
            if self.phase is Phase.COMMIT:
                self._freeze(event.now)
            else:
                self.round.freeze(event.now)
        reason = self.round.add_reveal(msg, event.envelope, self.params.commit_reveal)
        if reason is Reason.REVEAL_MISMATCH:
            self._strike(sender)
        self._count(reason)

    def _on_decide(self, msg: Decide, now: float) -> None:
        self.decisions[msg.header.sender] = msg
        self._check_seen(msg)
        self._adoption_due = True  # `_poll` looks for a waypoint to adopt

    # ---- equivocation evidence ----------------------------------------------------------

    def _record(self, msg: Message, envelope: bytes, *, direct: bool) -> bool:
        """Remember the first message per (sender, step, attempt, kind).

        Returns False when the message must go no further: a duplicate, or the second
        half of an equivocation (which is proved and excludes the sender)."""
        kind = kind_of(msg)
        if kind is MessageKind.EVIDENCE:
            return True  # a drone may publish several pieces of evidence per step
        h = msg.header
        key = (h.sender, h.step, h.attempt, kind)
        first = self.records.get(key)
        if first is None:
            self.records[key] = _Record(envelope, msg, direct)
            return True
        if first.envelope != envelope and first.message != msg:
            self._prove_equivocation(h.sender, first.envelope, envelope, h.step)
            return False
        if direct and not first.direct:
            first.direct = True  # seen relayed before; this is the real delivery
            return True
        self.rejections[Reason.DUPLICATE] += 1
        return False

    def _prove_equivocation(self, accused: DroneId, first: bytes, second: bytes, step: int) -> None:
        self._publish(Evidence(self._header(step), accused, (first, second)))
        self._exclude(accused, "equivocation")

    def _check_seen(self, msg: Decide) -> None:
        """Relay our copy of any reveal the decider saw differently."""
        h = msg.header
        rounds = (self.round, self.left_round)
        r = next((r for r in rounds if r is not None and r.step == h.step), None)
        if r is None or r.attempt != h.attempt:
            return
        # Not us: we know what we sent, and nobody can forge our signature.
        for drone in r.seen_differently(msg.seen, h.sender, self.me):
            if drone not in r.notices_sent:
                r.notices_sent.add(drone)
                envelope = r.reveals[drone][1]
                self._publish(Evidence(self._header(self.step), drone, (envelope,)))

    def _exclude(self, drone: DroneId, reason: str) -> None:
        if drone not in self.excluded and drone != self.me:
            self.excluded.add(drone)
            self._out.append(ev.Excluded(drone, reason))

    def _strike(self, drone: DroneId) -> None:
        self.strikes[drone] += 1
        if self.strikes[drone] >= self.params.strike_limit:
            self._exclude(drone, "strikes")

    # ---- deadlines and phase changes ------------------------------------------------------

    def _poll(self, now: float) -> None:
        """Advance through every phase whose condition now holds; then, if decisions
        came in and we have none of our own, see whether one can be adopted."""
        for _ in range(16):  # each pass either changes phase or stops
            before = (self.phase, self.step, self.attempt)
            self._poll_once(now)
            if (self.phase, self.step, self.attempt) != before:
                continue
            if not self._adoption_due or self.phase in (Phase.DONE, Phase.ABORTED):
                return  # nothing to adopt, or nothing left to adopt for
            self._adoption_due = False
            self._try_adopt(now)  # a drone that decided itself has moved on already

    def _poll_once(self, now: float) -> None:
        p, r = self.params, self.round
        if self.phase is Phase.FLY and now >= self.phase_since + p.fly_timeout_s:
            self._withdraw(now, "unreachable")
        elif self.phase is Phase.MEASURE and now >= self.phase_since + p.measure_window_s:
            self._finish_measuring(now)
        elif self.phase is Phase.COMMIT and (
            not r.awaiting_commits(self.members) or now >= r.started_at + p.commit_timeout_s
        ):
            self._freeze(now)
        elif self.phase is Phase.REVEAL:
            if not r.revealed and r.reporting and now >= self._own_reveal_due():
                self._publish_reveal()
            if (
                not r.awaiting_reveals(self.members, p.commit_reveal)
                or now >= self._reveal_deadline()
            ):
                self._solve(now)
        elif self.phase is Phase.DECIDE:
            self._poll_decide(now)
        elif self.phase is Phase.HOLD and now >= self.phase_since + p.retry_hold_s:
            self._retry(now)

    def _own_reveal_due(self) -> float:
        r = self.round
        if r.revealed or not r.reporting or r.frozen_at is None:
            return float("inf")
        return r.frozen_at + self.params.reveal_delay_s

    def _reveal_deadline(self) -> float:
        r, p = self.round, self.params
        if p.commit_reveal:
            return (r.frozen_at if r.frozen_at is not None else r.started_at) + p.reveal_timeout_s
        return r.started_at + p.commit_timeout_s

    def _go(self, phase: Phase, now: float) -> None:
        if phase not in TRANSITIONS[self.phase]:
            raise IllegalTransitionError(f"{self.phase.value} -> {phase.value} at step {self.step}")
        if phase is not Phase.FLY:
            self._release_decide()  # no longer flying to the next point: say what we decided
        self.phase, self.phase_since = phase, now

    def _begin_step(self, now: float) -> None:
        target = tuple(
            float(b + o) for b, o in zip(self.base, self.offsets[self.step], strict=True)
        )
        self.attempt, self.decisions = 0, {}
        self.arrived, self.fixes = False, []
        self.round = Round(self.step, 0, now)
        self._out.append(ev.FlyTo(target, self.step))
        self.phase, self.phase_since = Phase.FLY, now
        self._replay_pending(now)

    def _finish_measuring(self, now: float) -> None:
        if not self.fixes:
            self._withdraw(now, "no_fix")
            return
        if self.round.frozen:
            self._withdraw(now, "late")  # peers froze their commit sets without us
            return
        pos = tuple(float(x) for x in np.mean(np.array(self.fixes), axis=0))
        r = self.round
        r.reporting, r.own_pos, r.started_at = True, pos, now
        r.own_nonce = self.rng.bytes(NONCE_BYTES) if self.params.commit_reveal else b""
        h = self._header(self.step)
        if self.params.commit_reveal:
            r.commits[self.me] = commitment_digest(h, pos, r.own_nonce)
            self._publish(Commit(h, r.commits[self.me]))
            self._go(Phase.COMMIT, now)
        else:
            self._publish_reveal()
            self._go(Phase.REVEAL, now)

    def _withdraw(self, now: float, reason: str) -> None:
        self.round.reporting, self.round.started_at = False, now
        self.round.withdrawn.add(self.me)
        self._publish(Withdraw(self._header(self.step), reason))
        self._out.append(ev.Withdrew(self.step, self.attempt, reason))
        self._go(Phase.COMMIT if self.params.commit_reveal else Phase.REVEAL, now)

    def _freeze(self, now: float) -> None:
        self.round.freeze(now)
        if self.phase is Phase.COMMIT:
            self._go(Phase.REVEAL, now)

    def _publish_reveal(self) -> None:
        r = self.round
        assert r.own_pos is not None
        msg = Reveal(self._header(self.step), r.own_pos, r.own_nonce)
        r.reveals[self.me] = (r.own_pos, b"")  # our own envelope is the shell's business
        r.revealed = True
        self._publish(msg)

    # ---- solving, the decision barrier, retries ------------------------------------------

    def _live_count(self) -> int:
        """m_s for the roster-mode budget: live, non-excluded members (DESIGN §4.5).

        Withdrawn drones still count. They are alive and (as far as we know) honest;
        if they lowered f_s and T_s, liars who froze the commit set early could make
        honest latecomers withdraw until the liars' reports alone met the threshold."""
        return len(self.members)

    def _solve(self, now: float) -> None:
        p = self.params
        self.round.freeze(now)
        ids, points = self.round.points(frozenset(self.excluded))
        threshold = p.threshold_at(self.step, self._live_count())
        self._go(Phase.DECIDE, now)
        reveals = self.round.reveals  # `points` are their positions, as an array
        self.solved_with = (tuple((d, reveals[d][0]) for d in ids), threshold)
        if len(ids) < p.dim + 1:
            self._abstain("not_enough_reports")
            return
        direction = np.array(p.directions[self.step])
        result = solve(
            points,
            direction,
            tolerance_m=p.tolerance_m,
            threshold=threshold,
            rng=self.rng,
            ambiguity_m=p.match_m,
            max_outliers=p.fault_budget_at(self.step, self._live_count()),
        )
        if isinstance(result, Solution):
            own = self._decide(result, ids)
            self._move_on(now, own.waypoint_enu_m, own.inliers, own.outliers, decision=own)
        else:
            self._abstain(result.reason.value)
            self._try_adopt(now)

    def _decide(self, result: Solution, ids: list[DroneId]) -> _OwnDecision:
        inliers = tuple(ids[i] for i in result.inliers)
        outliers = tuple(ids[i] for i in result.outliers)
        waypoint = tuple(float(x) for x in result.waypoint)
        header = self._header(self.step)
        decision = _OwnDecision(header, waypoint, inliers, outliers, tuple(ids), self.round)
        for drone in outliers:
            self._strike(drone)
        return decision

    def _abstain(self, reason: str) -> None:
        self._publish(Abstain(self._header(self.step), reason))
        self._out.append(ev.Abstained(self.step, self.attempt, reason, *self.solved_with))

    def _poll_decide(self, now: float) -> None:
        """Without a decision of our own (we abstained), wait for peers' until the
        deadline. With one, `_solve` has already moved on."""
        if now >= self.phase_since + self.params.decide_timeout_s:
            if self.attempt >= self.params.max_retries:
                self._abort(now, f"no decision after {self.attempt + 1} attempts")
            else:
                self._go(Phase.HOLD, now)

    def _member_decisions(self) -> tuple[list[Decide], FloatArray]:
        """Decisions from current members, and their waypoints as rows."""
        members = self.members
        chosen = [d for s, d in self.decisions.items() if s in members]
        rows = np.array([d.waypoint_enu_m for d in chosen], dtype=np.float64)
        return chosen, rows.reshape(len(chosen), self.params.dim)

    def _try_adopt(self, now: float) -> None:
        """Follow a waypoint that more peers decided than liars could forge.

        Within the budget f_s + 1 matching decisions would do. Taking the paper's bound
        P = ⌊(m - d - 1)/2⌋ instead (no algorithm tolerates more liars than that) keeps
        a forged set of decisions out up to P liars, while a drone that missed a report
        still finds P + 1 honest peers to follow (T_s would often be too many)."""
        members = len(self.members)
        paper_bound = (members - self.params.dim - 1) // 2
        need = max(self.params.fault_budget_at(self.step, self._live_count()), paper_bound) + 1
        chosen, rows = self._member_decisions()
        if len(chosen) < need:
            return
        # All pairs at once: decision i's group is every decision within match_m of it.
        gaps = np.linalg.norm(rows[:, None, :] - rows[None, :, :], axis=2)
        close = gaps <= self.params.match_m
        best = int(np.argmax(close.sum(axis=1)))  # the first of the largest groups
        if int(close[best].sum()) >= need:
            median = np.median(rows[close[best]], axis=0)
            waypoint = tuple(float(x) for x in median)
            self._move_on(now, waypoint, (), (), decision=None)

    def _move_on(
        self,
        now: float,
        waypoint: tuple[float, ...],
        inliers: tuple[DroneId, ...],
        outliers: tuple[DroneId, ...],
        *,
        decision: _OwnDecision | None,
    ) -> None:
        """Leave the step for `waypoint`: our own `decision`, or adopted (None)."""
        adopted = decision is None
        reports, threshold = ((), 0) if adopted else self.solved_with
        self._out.append(
            ev.Decided(
                self.step, self.attempt, waypoint, inliers, outliers, adopted, reports, threshold
            )
        )
        self._release_decide()  # an earlier one, if we adopt this step while still flying
        self.left_decision = decision
        if self.step + 1 >= self.params.steps or self.round.abstained - self.excluded:
            self._answer_abstention(self.attempt)  # someone waits, or there is no next point
        self.base = waypoint
        self.left_round = self.round
        self._prune_records()
        if self.step + 1 >= self.params.steps:
            self._out.append(ev.FlyTo(waypoint, self.params.steps))
            self._out.append(ev.Finished(waypoint))
            self._go(Phase.DONE, now)
            return
        self._go(Phase.FLY, now)
        self.step += 1
        self._begin_step(now)

    def _retry(self, now: float) -> None:
        self.attempt += 1
        self.round = Round(self.step, self.attempt, now)
        self.fixes = []
        if self.arrived:
            self._go(Phase.MEASURE, now)  # measure afresh: a jammer may have moved on
        else:
            self._withdraw(now, "unreachable")
        self._replay_pending(now)

    def _abort(self, now: float, reason: str) -> None:
        self._out.append(ev.Aborted(self.step, reason))
        self._out.append(ev.FlyTo(self.params.launch_enu_m, -1))
        self._go(Phase.ABORTED, now)

    # ---- small helpers ---------------------------------------------------------------------

    def _header(self, step: int) -> Header:
        return header(self.params.mission_id, step, self.attempt, self.me)

    def _publish(self, message: Message) -> None:
        self._out.append(ev.Publish(message))

    def _release_decide(self) -> None:
        """Send our Decide for the step we left, unless it went out already."""
        own = self.left_decision
        if own is not None and not own.sent:
            own.sent = True
            self._publish(own.decide)

    def _answer_abstention(self, attempt: int) -> None:
        """A peer found no decision in `attempt` of the step we left: send ours, again
        if it went out already (it may be what the peer lost), once per attempt, so
        that a liar's abstentions cannot make us flood the swarm."""
        own = self.left_decision
        if own is not None and attempt not in own.answered:
            own.answered.add(attempt)
            own.sent = True
            self._publish(own.decide)  # a resend is byte-identical: a duplicate, not a lie

    def _count(self, reason: Reason | None) -> None:
        if reason is not None:
            self.rejections[reason] += 1

    def _hold_for_later(self, event: ev.Received) -> None:
        if len(self.pending) >= BUFFER_PER_DRONE * self.params.drones:
            self.rejections[Reason.BUFFER_FULL] += 1
            return
        self.pending.append(event)

    def _replay_pending(self, now: float) -> None:
        waiting, self.pending = self.pending, []
        for event in waiting:
            self._on_received(ev.Received(now, event.message, event.envelope), recorded=True)

    def _prune_records(self) -> None:
        """Forget equivocation records older than the step we are finishing."""
        self.records = {k: v for k, v in self.records.items() if k[1] >= self.step}

    def _flush(self) -> list[ev.Action]:
        out, self._out = self._out, []
        return out
