"""When a trigger fires on its own: the deadlines and conditions of each phase.

`swarmd.core.phases` says what each (phase, trigger) leads to; this module says when
the triggers that no event carries hold: a deadline has passed, or a round's
collection is complete. `Node._poll` fires what `due` returns until nothing is due.
The triggers that events and outcomes carry (START, ARRIVED, FIRST_REVEAL, SOLVED,
TOO_FEW_REPORTS, NO_SOLUTION, ADOPTED, LAST_STEP) are fired where they happen.

Deadlines count from when the phase was entered, except in COMMIT and REVEAL, which
count from the round: when our collection began (`Round.started_at`, at the end of
measuring) and when the commit set froze.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from swarmd.core.phases import Phase, Trigger

if TYPE_CHECKING:
    from swarmd.core.node import Node


def due(node: Node, now: float) -> Trigger | None:
    """The trigger whose condition holds for `node` at `now` (None: none yet)."""
    p, r, since = node.params, node.round, node.phase_since
    if node.phase is Phase.FLY:
        return Trigger.FLY_DEADLINE if now >= since + p.fly_timeout_s else None
    if node.phase is Phase.MEASURE:
        if now < since + p.measure_window_s:
            return None
        if not node.fixes:
            return Trigger.NO_FIX
        return Trigger.LATE if r.frozen else Trigger.MEASURED  # LATE: frozen without us
    if node.phase is Phase.COMMIT:
        if not p.commit_reveal:
            return Trigger.PLAIN_BROADCAST
        if not r.awaiting_commits(node.members):
            return Trigger.COMMITS_IN
        return Trigger.COMMIT_DEADLINE if now >= r.started_at + p.commit_timeout_s else None
    if node.phase is Phase.REVEAL:
        if now >= own_reveal_due(node):
            return Trigger.REVEAL_DUE
        if not r.awaiting_reveals(node.members, p.commit_reveal):
            return Trigger.REVEALS_IN
        return Trigger.REVEAL_DEADLINE if now >= reveal_deadline(node) else None
    if node.phase is Phase.DECIDE and now >= since + p.decide_timeout_s:
        spent = node.attempt >= p.max_retries
        return Trigger.RETRIES_SPENT if spent else Trigger.DECIDE_DEADLINE
    if node.phase is Phase.HOLD and now >= since + p.retry_hold_s:
        return Trigger.HOLD_OVER if node.arrived else Trigger.HOLD_OVER_AWAY
    return None


def next_deadline(node: Node) -> float | None:
    """The earliest time at which `due` could return a trigger without any new event
    (None: no deadline, the node waits for events)."""
    p, phase = node.params, node.phase
    if phase is Phase.REVEAL:
        return min(reveal_deadline(node), own_reveal_due(node))
    if phase is Phase.COMMIT:
        return node.round.started_at + p.commit_timeout_s
    wait = {
        Phase.FLY: p.fly_timeout_s,
        Phase.MEASURE: p.measure_window_s,
        Phase.DECIDE: p.decide_timeout_s,
        Phase.HOLD: p.retry_hold_s,
    }.get(phase)
    return None if wait is None else node.phase_since + wait


def own_reveal_due(node: Node) -> float:
    """When our reveal goes out: reveal_delay_s after the freeze, so that our own
    commitment reaches every peer before any reveal makes them freeze (inf: not due,
    because it is out, we withdrew, or nothing froze yet)."""
    r = node.round
    if r.revealed or not r.reporting or r.frozen_at is None:
        return float("inf")
    return r.frozen_at + node.params.reveal_delay_s


def reveal_deadline(node: Node) -> float:
    """The end of reveal collection: reveal_timeout_s after the freeze, or in plain
    mode (no commitments) the commit deadline."""
    r, p = node.round, node.params
    if p.commit_reveal:
        return (r.frozen_at if r.frozen_at is not None else r.started_at) + p.reveal_timeout_s
    return r.started_at + p.commit_timeout_s
