"""What the transitions do: the effects of `swarmd.core.phases.TRANSITIONS`.

`Node._fire` sets the phase, then runs the entry's effects in order. `apply` runs one
effect: it updates the node's state and returns the actions it causes. The three
effects that feed the node further input, and so may fire further triggers (SOLVE,
TRY_ADOPT), are the node's own and are not handled here.
"""

from __future__ import annotations

from collections import Counter
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from swarmd.core import events as ev
from swarmd.core import evidence, recovery
from swarmd.core.decision import StepEnd
from swarmd.core.messages import (
    NONCE_BYTES,
    Abstain,
    Commit,
    Decide,
    Header,
    Reveal,
    Withdraw,
    commitment_digest,
)
from swarmd.core.phases import WITHDRAW_REASONS, Effect, Trigger
from swarmd.core.round import Round, header

if TYPE_CHECKING:
    from swarmd.core.node import Node


class Firing(NamedTuple):
    """One application of a table entry: what fired, when, and what it carries."""

    trigger: Trigger
    now: float
    end: StepEnd | None = None  # how we leave the step (SOLVED, ADOPTED, LAST_STEP)
    why: str = ""  # an abstention's reason (TOO_FEW_REPORTS, NO_SOLUTION)

    @property
    def leaving(self) -> StepEnd:
        if self.end is None:
            raise TypeError(f"our bug: {self.trigger.value} was fired without a StepEnd")
        return self.end


def apply(node: Node, effect: Effect, firing: Firing) -> list[ev.Action]:
    """Run `effect` on `node`; the actions it causes, in order."""
    now = firing.now
    if effect is Effect.BEGIN_STEP:
        return begin_step(node, now)
    if effect is Effect.NEXT_STEP:
        node.step += 1
        return begin_step(node, now)
    if effect is Effect.RELEASE_DECIDE:
        return _sent(node.left_decision.release() if node.left_decision else None)
    if effect is Effect.WITHDRAW:
        return withdraw(node, now, WITHDRAW_REASONS[firing.trigger])
    if effect is Effect.REPORT:
        return report(node, now)
    if effect is Effect.FREEZE:
        node.round.freeze(now)
        return []
    if effect is Effect.REVEAL_OWN:
        return reveal_own(node)
    if effect is Effect.ABSTAIN:
        abstained = ev.Abstained(node.step, node.attempt, firing.why, *node.solved_with)
        return [ev.Publish(Abstain(own_header(node), firing.why)), abstained]
    if effect is Effect.ASK:
        return recovery.ask(node, now)
    if effect is Effect.SETTLE_REPORT:
        return settle_report(node, now)
    return _ending(node, effect, firing)


def _ending(node: Node, effect: Effect, firing: Firing) -> list[ev.Action]:
    """The effects that end a step (leaving it, finishing) or an attempt (retry, abort)."""
    if effect is Effect.RECORD_DECISION:
        return [decided(node, firing.leaving)]
    if effect is Effect.LEAVE_STEP:
        return leave_step(node, firing.leaving)
    if effect is Effect.SEND_DECIDE:
        return answer(node, node.attempt)
    if effect is Effect.FINISH:
        waypoint = firing.leaving.waypoint_enu_m
        return [ev.FlyTo(waypoint, node.params.steps), ev.Finished(waypoint)]
    if effect is Effect.RETRY:
        node.attempt += 1
        node.round = Round(node.step, node.attempt, firing.now)
        node.fixes = []
        node.quiet -= node.heard  # heard from in this step after all: waited for again
        return []
    if effect is Effect.ABORT:
        reason = f"no decision after {node.attempt + 1} attempts"
        return [ev.Aborted(node.step, reason), ev.FlyTo(node.params.launch_enu_m, -1)]
    raise ValueError(f"our bug: {effect.value} is the node's own effect, not one to apply")


def begin_step(node: Node, now: float) -> list[ev.Action]:
    """Attempt 0 of `node.step`: a fresh round, and off to this step's point."""
    offset = node.offsets[node.step]
    target = tuple(float(b + o) for b, o in zip(node.base, offset, strict=True))
    node.attempt, node.decisions = 0, {}
    node.arrived, node.fixes = False, []
    node.round = Round(node.step, 0, now)
    # A member we did not hear from in the whole step before (a silent liar, or a drone
    # gone dark) is not waited for at commit time; it is still a member, and what it
    # sends before the freeze still counts. Nobody is quiet at the first step.
    quiet = node.params.roster - node.heard - {node.me}
    node.quiet = frozenset(quiet) if node.step > 0 else frozenset()
    node.heard = set()
    node.answered = Counter({k: n for k, n in node.answered.items() if k[1] >= node.step - 1})
    node.resent_at = {k: t for k, t in node.resent_at.items() if k[0] >= node.step - 1}
    return [ev.FlyTo(target, node.step)]


def report(node: Node, now: float) -> list[ev.Action]:
    """Our measured position goes into the round; under commit-reveal, committed."""
    r, commit_reveal = node.round, node.params.commit_reveal
    r.own_pos = tuple(float(x) for x in np.mean(np.array(node.fixes), axis=0))
    r.reporting, r.started_at = True, now
    r.own_nonce = node.rng.bytes(NONCE_BYTES) if commit_reveal else b""
    if not commit_reveal:
        return []  # the reveal goes out on PLAIN_BROADCAST
    h = own_header(node)
    r.commits[node.me] = commitment_digest(h, r.own_pos, r.own_nonce)
    return [ev.Publish(Commit(h, r.commits[node.me]))]


def withdraw(node: Node, now: float, reason: str) -> list[ev.Action]:
    """Sit this attempt out: we report nothing and only listen."""
    node.round.reporting, node.round.started_at = False, now
    node.round.withdrawn.add(node.me)
    withdrawal = Withdraw(own_header(node), reason)
    return [ev.Publish(withdrawal), ev.Withdrew(node.step, node.attempt, reason)]


def reveal_own(node: Node) -> list[ev.Action]:
    """Our reveal, unless we withdrew from this attempt. Under commit-reveal it says
    which commit set we froze, so that peers who lost a commitment can recover it."""
    r = node.round
    if not r.reporting or r.revealed:
        return []
    assert r.own_pos is not None
    r.reveals[node.me] = (r.own_pos, b"")  # our own envelope is the shell's business
    r.revealed = True
    frozen = recovery.own_frozen(r) if node.params.commit_reveal else (b"", b"")
    r.own_reveal = Reveal(own_header(node), r.own_pos, r.own_nonce, *frozen)
    return [ev.Publish(r.own_reveal)]


def settle_report(node: Node, now: float) -> list[ev.Action]:
    """Leaving a step by adoption before our report is out: reveal it if the commit set
    is frozen (peers that froze with our commitment wait for it), and otherwise
    withdraw, so that nobody waits for a commitment or reveal that will not come."""
    r = node.round
    if r.revealed or node.me in r.withdrawn:
        return []
    if r.reporting and r.frozen:
        return reveal_own(node)
    r.withdrawn.add(node.me)
    return [ev.Publish(Withdraw(own_header(node), "adopted"))]


def decided(node: Node, end: StepEnd) -> ev.Decided:
    """The Decided action: the waypoint we follow, and what we solved with (if we did)."""
    reports, threshold = ((), 0) if end.adopted else node.solved_with
    return ev.Decided(
        node.step,
        node.attempt,
        end.waypoint_enu_m,
        end.inliers,
        end.outliers,
        end.adopted,
        reports,
        threshold,
    )


def leave_step(node: Node, end: StepEnd) -> list[ev.Action]:
    """Hold our decision for the step we leave (sent at once if someone in this step
    waits for it), and make its waypoint the base of the next."""
    node.left_decision = end.own
    out = answer(node, node.attempt) if node.round.abstained - node.excluded else []
    node.base = end.waypoint_enu_m
    node.left_round = node.round
    node.records = evidence.prune(node.records, node.step)
    return out


def answer(node: Node, attempt: int) -> list[ev.Action]:
    """Our decision for the step we left, for whoever abstained in `attempt`."""
    return _sent(node.left_decision.answer(attempt) if node.left_decision else None)


def own_header(node: Node) -> Header:
    return header(node.params.mission_id, node.step, node.attempt, node.me)


def _sent(decide: Decide | None) -> list[ev.Action]:
    return [] if decide is None else [ev.Publish(decide)]
