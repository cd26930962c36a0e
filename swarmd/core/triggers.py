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

from collections.abc import Callable
from typing import TYPE_CHECKING

from swarmd.core import recovery
from swarmd.core.phases import Phase, Trigger

if TYPE_CHECKING:
    from swarmd.core.node import Node


def due(node: Node, now: float) -> Trigger | None:
    """The trigger whose condition holds for `node` at `now` (None: none yet)."""
    check = _CHECKS.get(node.phase)
    return None if check is None else check(node, now)


def _fly(node: Node, now: float) -> Trigger | None:
    return Trigger.FLY_DEADLINE if now >= node.phase_since + node.params.fly_timeout_s else None


def _measure(node: Node, now: float) -> Trigger | None:
    if now < node.phase_since + node.params.measure_window_s:
        return None
    if not node.fixes:
        return Trigger.NO_FIX
    return Trigger.LATE if node.round.frozen else Trigger.MEASURED  # LATE: frozen without us


def _commit(node: Node, now: float) -> Trigger | None:
    p, r = node.params, node.round
    if not p.commit_reveal:
        return Trigger.PLAIN_BROADCAST
    if not r.awaiting_commits(node.members - node.quiet):
        return Trigger.COMMITS_IN
    return Trigger.COMMIT_DEADLINE if now >= r.started_at + p.commit_timeout_s else None


def _reveal(node: Node, now: float) -> Trigger | None:
    if now >= own_reveal_due(node):
        return Trigger.REVEAL_DUE
    if not node.round.awaiting_reveals(node.members, node.params.commit_reveal):
        return Trigger.REVEALS_IN
    if now >= reveal_deadline(node):
        return Trigger.REVEAL_DEADLINE
    return _ask_due(node, now)


def _decide(node: Node, now: float) -> Trigger | None:
    p = node.params
    if now >= node.phase_since + p.decide_timeout_s:
        return Trigger.RETRIES_SPENT if node.attempt >= p.max_retries else Trigger.DECIDE_DEADLINE
    return _ask_due(node, now)


def _hold(node: Node, now: float) -> Trigger | None:
    if now < node.phase_since + node.params.retry_hold_s:
        return None
    return Trigger.HOLD_OVER if node.arrived else Trigger.HOLD_OVER_AWAY


_CHECKS: dict[Phase, Callable[[Node, float], Trigger | None]] = {
    Phase.FLY: _fly,
    Phase.MEASURE: _measure,
    Phase.COMMIT: _commit,
    Phase.REVEAL: _reveal,
    Phase.DECIDE: _decide,
    Phase.HOLD: _hold,
}


def next_deadline(node: Node) -> float | None:
    """The earliest time at which `due` could return a trigger without any new event
    (None: no deadline, the node waits for events)."""
    p, phase = node.params, node.phase
    ask_at = recovery.ask_due_at(node) if phase in _ASKING else None
    if phase is Phase.REVEAL:
        return min(reveal_deadline(node), own_reveal_due(node), ask_at or float("inf"))
    if phase is Phase.COMMIT:
        return node.round.started_at + p.commit_timeout_s
    wait = {
        Phase.FLY: p.fly_timeout_s,
        Phase.MEASURE: p.measure_window_s,
        Phase.DECIDE: p.decide_timeout_s,
        Phase.HOLD: p.retry_hold_s,
    }.get(phase)
    due = None if wait is None else node.phase_since + wait
    return min(due, ask_at) if due is not None and ask_at is not None else due


_ASKING = frozenset({Phase.REVEAL, Phase.DECIDE})


def _ask_due(node: Node, now: float) -> Trigger | None:
    """ASK_DUE if our next ask for missing messages is due (swarmd.core.recovery)."""
    at = recovery.ask_due_at(node)
    return Trigger.ASK_DUE if at is not None and now >= at else None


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
