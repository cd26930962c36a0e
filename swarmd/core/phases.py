"""The round phases of one drone, and the one table of their transitions.

Theory of operation
-------------------
For each step s (and each retry `attempt` of it) a drone walks these phases:

  FLY      fly to Q_{s-1} + δ_{i,s}. Too slow (fly_timeout_s): withdraw, listen only.
  MEASURE  average GNSS fixes for measure_window_s. No fix, or the commit set froze
           without us: withdraw, listen only.
  COMMIT   publish H(p ‖ nonce); collect commitments until every live member has
           committed or withdrawn, the commit deadline passes, or a reveal is seen.
           The commit set is then frozen. Plain-broadcast mode (commit_reveal off)
           has no commitments: it passes straight on to REVEAL.
  REVEAL   publish (p, nonce) reveal_delay_s after freezing (so that our own
           commitment reaches every peer before any reveal makes them freeze); accept
           reveals that match a frozen commitment, until all committers revealed or
           the reveal deadline passes. In plain mode this is the only collection
           phase, bounded by the commit deadline, and the reveal goes out at once.
  DECIDE   solve (swarmd.core.geometry) with threshold T_s = f_s + m*_s + 1.
           Solved: fly on at once (the certificate makes our own decision the truth;
           waiting for peers' would change nothing but the time), holding our Decide
           back (swarmd.core.decision). No solution: publish an abstention, adopt if
           peers' decisions allow, and otherwise HOLD at the decide deadline.
  HOLD     wait retry_hold_s, then retry the step (attempt + 1); after max_retries
           failed attempts, ABORT (return to launch). Never follow a guess.

At any point before its own decision, a drone adopts a waypoint that more live peers
decided than the paper's bound of liars could forge (swarmd.core.adoption). Evidence
and exclusions (swarmd.core.evidence) and the placement of messages by step and
attempt (swarmd.core.placement) never change the phase.

The table
---------
`TRANSITIONS[(phase, trigger)]` is the phase that follows and the effects of the
change (`Effect`), run in order after the phase is set. The node detects triggers:
events (an arrival, a peer's reveal), outcomes (of a solve, of an adoption check) and
the deadlines and conditions of `swarmd.core.triggers`. `Node._fire` applies the
entry, and is the only code that sets the phase; `swarmd.core.effects` runs the
effects. A (phase, trigger) the table does not list is our own bug and raises
`IllegalTransitionError`. Every transition out of FLY releases the Decide held for
the step just left: we no longer fly to the next point, so peers may read it.
"""

from __future__ import annotations

import enum
from typing import NamedTuple


class Phase(enum.Enum):
    """Where a drone is in the current step (see the theory of operation above)."""

    FLY = "fly"
    MEASURE = "measure"
    COMMIT = "commit"
    REVEAL = "reveal"
    DECIDE = "decide"
    HOLD = "hold"
    DONE = "done"
    ABORTED = "aborted"


TERMINAL = frozenset({Phase.DONE, Phase.ABORTED})


class Trigger(enum.Enum):
    """What happened, as the node detects it."""

    START = "start"  # the mission begins
    ARRIVED = "arrived"  # the vehicle reached this step's target
    FLY_DEADLINE = "fly_deadline"  # fly_timeout_s passed on the way
    MEASURED = "measured"  # the window closed with fixes, before the commit set froze
    NO_FIX = "no_fix"  # the window closed without a fix
    LATE = "late"  # the window closed with fixes, but peers froze their commit set
    PLAIN_BROADCAST = "plain_broadcast"  # commit_reveal is off: no commitments
    COMMITS_IN = "commits_in"  # every live member committed or withdrew
    COMMIT_DEADLINE = "commit_deadline"
    FIRST_REVEAL = "first_reveal"  # a peer's reveal arrived: it freezes the commit set
    REVEAL_DUE = "reveal_due"  # reveal_delay_s after the freeze: our reveal goes out
    REVEALS_IN = "reveals_in"  # every committer (plain: live member) revealed or withdrew
    REVEAL_DEADLINE = "reveal_deadline"
    SOLVED = "solved"  # our own decision, for a step before the last
    TOO_FEW_REPORTS = "too_few_reports"  # fewer than d + 1 reports: nothing to solve
    NO_SOLUTION = "no_solution"  # no sphere reached the threshold, or two rivals did
    ADOPTED = "adopted"  # peers' decisions, for a step before the last
    LAST_STEP = "last_step"  # solved or adopted the last step
    DECIDE_DEADLINE = "decide_deadline"  # still no decision, retries left
    RETRIES_SPENT = "retries_spent"  # the decide deadline of the last allowed attempt
    HOLD_OVER = "hold_over"  # retry_hold_s passed, at this step's point
    HOLD_OVER_AWAY = "hold_over_away"  # retry_hold_s passed, never arrived
    ASK_DUE = "ask_due"  # messages of this attempt are missing: ask for them again


class Effect(enum.Enum):
    """What a transition does besides changing the phase: run by `swarmd.core.effects`,
    or by the node itself for the `NODE_EFFECTS`."""

    BEGIN_STEP = "begin_step"  # attempt 0 of this step: a fresh round; fly to its point
    NEXT_STEP = "next_step"  # step + 1, then BEGIN_STEP
    RELEASE_DECIDE = "release_decide"  # send the Decide held for the step left, if not out
    WITHDRAW = "withdraw"  # publish a Withdraw (reason: WITHDRAW_REASONS) and only listen
    REPORT = "report"  # our measured position into the round; commit-reveal: publish Commit
    FREEZE = "freeze"  # freeze the round (no-op when it is frozen already)
    REVEAL_OWN = "reveal_own"  # publish our Reveal, if we report this attempt
    SOLVE = "solve"  # solve the frozen round; fires SOLVED, TOO_FEW_REPORTS or NO_SOLUTION
    ABSTAIN = "abstain"  # publish an Abstain with the solve's reason
    TRY_ADOPT = "try_adopt"  # adopt peers' decisions if they allow (fires ADOPTED)
    RECORD_DECISION = "record_decision"  # the Decided action, for the shell's log
    LEAVE_STEP = "leave_step"  # hold our decision (answering abstainers); Q_s is the base
    SEND_DECIDE = "send_decide"  # send our decision now: there is no next point to wait for
    FINISH = "finish"  # fly to Q_{K-1}; Finished
    RETRY = "retry"  # attempt + 1, a fresh round
    ABORT = "abort"  # Aborted; fly back to launch
    ASK = "ask"  # publish an Ask for the reveals or decisions still missing
    SETTLE_REPORT = "settle_report"  # adopting: reveal if frozen, else withdraw


class Transition(NamedTuple):
    """One entry of the table: the phase that follows, and the effects, in order.
    `restarts`: whether the phase's clock restarts (an ask is no new phase)."""

    next: Phase
    effects: tuple[Effect, ...]
    restarts: bool = True


class IllegalTransitionError(RuntimeError):
    """Our own bug: the node fired a trigger its phase has no transition for."""

    def __init__(self, phase: Phase, trigger: Trigger, step: int) -> None:
        super().__init__(f"{phase.value} has no transition on {trigger.value} (step {step})")
        self.phase, self.trigger, self.step = phase, trigger, step


class PollNotSettledError(RuntimeError):
    """Our own bug: the phase conditions kept firing at one `now` without settling."""


class UnplacedMessageError(RuntimeError):
    """Our own bug: the shell fed a message for a later step or attempt, which is the
    shell's to hold until the node gets there (`swarmd.intake`)."""


WITHDRAW_REASONS = {
    Trigger.FLY_DEADLINE: "unreachable",
    Trigger.HOLD_OVER_AWAY: "unreachable",
    Trigger.NO_FIX: "no_fix",
    Trigger.LATE: "late",
}

# The effects the node runs itself: they feed it input (a solve ends in its outcome, an
# adoption moves on), so they may fire a further trigger. Each comes last in its entry;
# the others are `swarmd.core.effects`.
NODE_EFFECTS = frozenset({Effect.SOLVE, Effect.TRY_ADOPT})

_NEXT = (Effect.RECORD_DECISION, Effect.LEAVE_STEP, Effect.NEXT_STEP)
_LAST = (Effect.RECORD_DECISION, Effect.LEAVE_STEP, Effect.SEND_DECIDE, Effect.FINISH)


def _adoption(phase: Phase) -> dict[tuple[Phase, Trigger], Transition]:
    """Adopting peers' decisions, which every phase before our own decision allows;
    our own report is settled first (revealed or withdrawn), so nobody waits for it."""
    return {
        (phase, Trigger.ADOPTED): Transition(Phase.FLY, (Effect.SETTLE_REPORT, *_NEXT)),
        (phase, Trigger.LAST_STEP): Transition(Phase.DONE, (Effect.SETTLE_REPORT, *_LAST)),
    }


def _asking(phase: Phase) -> dict[tuple[Phase, Trigger], Transition]:
    """Asking again for what is missing, which changes nothing else."""
    return {(phase, Trigger.ASK_DUE): Transition(phase, (Effect.ASK,), restarts=False)}


TRANSITIONS: dict[tuple[Phase, Trigger], Transition] = {
    # FLY: on the way to this step's point
    (Phase.FLY, Trigger.START): Transition(Phase.FLY, (Effect.BEGIN_STEP,)),
    (Phase.FLY, Trigger.ARRIVED): Transition(Phase.MEASURE, (Effect.RELEASE_DECIDE,)),
    (Phase.FLY, Trigger.FLY_DEADLINE): Transition(
        Phase.COMMIT, (Effect.WITHDRAW, Effect.RELEASE_DECIDE)
    ),
    (Phase.FLY, Trigger.ADOPTED): Transition(
        Phase.FLY,
        (
            Effect.SETTLE_REPORT,
            Effect.RECORD_DECISION,
            Effect.RELEASE_DECIDE,
            Effect.LEAVE_STEP,
            Effect.NEXT_STEP,
        ),
    ),
    (Phase.FLY, Trigger.LAST_STEP): Transition(
        Phase.DONE,
        (
            Effect.SETTLE_REPORT,
            Effect.RECORD_DECISION,
            Effect.RELEASE_DECIDE,
            Effect.LEAVE_STEP,
            Effect.SEND_DECIDE,
            Effect.FINISH,
        ),
    ),
    # MEASURE: at the point, averaging fixes
    (Phase.MEASURE, Trigger.MEASURED): Transition(Phase.COMMIT, (Effect.REPORT,)),
    (Phase.MEASURE, Trigger.NO_FIX): Transition(Phase.COMMIT, (Effect.WITHDRAW,)),
    (Phase.MEASURE, Trigger.LATE): Transition(Phase.COMMIT, (Effect.WITHDRAW,)),
    **_adoption(Phase.MEASURE),
    # COMMIT: collecting commitments
    (Phase.COMMIT, Trigger.PLAIN_BROADCAST): Transition(Phase.REVEAL, (Effect.REVEAL_OWN,)),
    (Phase.COMMIT, Trigger.COMMITS_IN): Transition(Phase.REVEAL, (Effect.FREEZE,)),
    (Phase.COMMIT, Trigger.COMMIT_DEADLINE): Transition(Phase.REVEAL, (Effect.FREEZE,)),
    (Phase.COMMIT, Trigger.FIRST_REVEAL): Transition(Phase.REVEAL, (Effect.FREEZE,)),
    **_adoption(Phase.COMMIT),
    # REVEAL: collecting reveals
    (Phase.REVEAL, Trigger.REVEAL_DUE): Transition(Phase.REVEAL, (Effect.REVEAL_OWN,)),
    (Phase.REVEAL, Trigger.REVEALS_IN): Transition(Phase.DECIDE, (Effect.FREEZE, Effect.SOLVE)),
    (Phase.REVEAL, Trigger.REVEAL_DEADLINE): Transition(
        Phase.DECIDE, (Effect.FREEZE, Effect.SOLVE)
    ),
    **_adoption(Phase.REVEAL),
    **_asking(Phase.REVEAL),
    # DECIDE: solving, then (without a solution) waiting for peers' decisions
    (Phase.DECIDE, Trigger.SOLVED): Transition(Phase.FLY, _NEXT),
    (Phase.DECIDE, Trigger.TOO_FEW_REPORTS): Transition(Phase.DECIDE, (Effect.ABSTAIN,)),
    (Phase.DECIDE, Trigger.NO_SOLUTION): Transition(
        Phase.DECIDE, (Effect.ABSTAIN, Effect.TRY_ADOPT)
    ),
    (Phase.DECIDE, Trigger.DECIDE_DEADLINE): Transition(Phase.HOLD, ()),
    (Phase.DECIDE, Trigger.RETRIES_SPENT): Transition(Phase.ABORTED, (Effect.ABORT,)),
    **_adoption(Phase.DECIDE),
    **_asking(Phase.DECIDE),
    # HOLD: waiting to retry the step
    (Phase.HOLD, Trigger.HOLD_OVER): Transition(Phase.MEASURE, (Effect.RETRY,)),
    (Phase.HOLD, Trigger.HOLD_OVER_AWAY): Transition(Phase.COMMIT, (Effect.RETRY, Effect.WITHDRAW)),
    **_adoption(Phase.HOLD),
}
