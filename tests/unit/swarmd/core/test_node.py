"""The protocol core's state machine, driven by hand-built events (no simulator).

Five drones in 2-D, fault budget f = 1 and m* = 2, so the threshold is T = 4 and
f + 1 = 2 matching decisions are enough to adopt. We are drone 0; peers 1-4 are
played by hand. Every peer message is a real signed envelope from `swarmd.codec`,
so the equivocation and duplicate checks see the bytes a network would carry.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import replace
from typing import Any, TypeVar

import numpy as np
import pytest

from swarmd.codec import Decoder, encode, verify_equivocation
from swarmd.core import events as ev
from swarmd.core.messages import (
    NONCE_BYTES,
    Abstain,
    Commit,
    Decide,
    DroneId,
    Evidence,
    Header,
    Message,
    Reveal,
    Withdraw,
    commitment_digest,
    envelope_digest,
    pack_seen,
)
from swarmd.core.node import (
    IllegalTransitionError,
    Node,
    Phase,
    PollNotSettledError,
    UnplacedMessageError,
)
from swarmd.core.params import ProtocolParams
from swarmd.core.phases import TRANSITIONS, Trigger
from swarmd.core.reasons import Reason
from swarmd.crypto import Signer

MISSION = "node-test"
N = 5
ME = DroneId(0)
PEERS = [DroneId(i) for i in range(1, N)]
SIGNERS = [Signer.from_hex(hashlib.sha256(f"node-{i}".encode()).hexdigest()) for i in range(N)]
LAUNCH = (0.0, 0.0)
# Step 0: circle centre (100, 0), radius 50, v = +y, so Q0 = (100, 50).
# Step 1: circle centre Q0 + (0, 200), radius 60, v = +x, so Q1 = Q0 + (60, 200).
CENTRES = ((100.0, 0.0), (100.0, 250.0))
RADII = (50.0, 60.0)
DIRECTIONS = ((0.0, 1.0), (1.0, 0.0))
Q = ((100.0, 50.0), (160.0, 250.0))
FAR = (100.0, 90.0)  # 40 m from Q0: beyond the matching distance 4τ = 4 m
FAR2 = (140.0, 50.0)

M = TypeVar("M", bound=Message)


def point(drone: int, step: int = 0) -> tuple[float, ...]:
    angle = 2 * math.pi * drone / N + 0.3
    cx, cy = CENTRES[step]
    return (cx + RADII[step] * math.cos(angle), cy + RADII[step] * math.sin(angle))


def offsets(drone: int) -> tuple[tuple[float, ...], ...]:
    previous = (LAUNCH, Q[0])
    return tuple(
        tuple(p - b for p, b in zip(point(drone, s), previous[s], strict=True)) for s in range(2)
    )


PARAMS = ProtocolParams(
    mission_id=MISSION,
    drones=N,
    dim=2,
    launch_enu_m=LAUNCH,
    directions=DIRECTIONS,
    m_stars=(2, 2),
    tolerance_m=1.0,
    error_bound_m=20.0,
    fault_mode="fixed",
    fault_budget=1,
    slack=0,
    commit_reveal=True,
)


def make_node(**overrides: Any) -> Node:
    node = Node(replace(PARAMS, **overrides), ME, offsets(ME), np.random.default_rng(1))
    node.start(0.0)
    return node


# ---- peer messages, signed for real ----------------------------------------------------------


def hdr(sender: int, step: int = 0, attempt: int = 0) -> Header:
    return Header(MISSION, step, attempt, DroneId(sender))


def nonce(sender: int) -> bytes:
    return bytes([sender]) * NONCE_BYTES


def commit(
    sender: int, step: int = 0, attempt: int = 0, pos: tuple[float, ...] | None = None
) -> Commit:
    h = hdr(sender, step, attempt)
    return Commit(h, commitment_digest(h, pos or point(sender, step), nonce(sender)))


def reveal(
    sender: int, step: int = 0, attempt: int = 0, pos: tuple[float, ...] | None = None
) -> Reveal:
    return Reveal(hdr(sender, step, attempt), pos or point(sender, step), nonce(sender))


def decide(
    sender: int, waypoint: tuple[float, ...] = Q[0], step: int = 0, attempt: int = 0
) -> Decide:
    everyone = tuple(DroneId(i) for i in range(N))
    return Decide(hdr(sender, step, attempt), waypoint, everyone, (), b"")


def envelope(message: Message) -> bytes:
    return encode(message, SIGNERS[message.header.sender])


def rx(now: float, message: Message, *, relayed: bool = False) -> ev.Received:
    return ev.Received(now, message, envelope(message), relayed=relayed)


def published(actions: list[ev.Action], kind: type[M]) -> list[M]:
    return [a.message for a in actions if isinstance(a, ev.Publish) and isinstance(a.message, kind)]


def of_type(actions: list[ev.Action], kind: type[object]) -> list[object]:
    return [a for a in actions if isinstance(a, kind)]


def phase(node: Node) -> Phase:
    return node.phase  # a call, so that mypy does not narrow across node.handle(...)


def rejected(node: Node, reason: str) -> int:
    return node.rejections[Reason(reason)]  # Reason(...) also checks the name is one


# ---- driving our own drone -------------------------------------------------------------------


def measure(node: Node, now: float, pos: tuple[float, ...] | None = None) -> list[ev.Action]:
    """Arrive at `now`, take two fixes, and end the measuring window."""
    out = node.handle(ev.Arrived(now))
    for k in (1, 2):
        out += node.handle(ev.Fix(now + 0.3 * k, pos or point(ME, node.step)))
    return out + node.handle(ev.Tick(now + PARAMS.measure_window_s))


def commit_round(node: Node, now: float = 10.0) -> float:
    """Measure, then take every peer's commitment: the node freezes and enters REVEAL."""
    measure(node, now)
    for i, peer in enumerate(PEERS):
        node.handle(rx(now + 2 + 0.1 * i, commit(peer)))
    assert phase(node) is Phase.REVEAL
    return now + 3


def tick_out(node: Node) -> list[ev.Action]:
    """Tick at each deadline until the phase changes: asks for missing messages
    (swarmd.core.recovery) fall due before the phase's own deadline."""
    start, out = node.phase, []
    for _ in range(10):
        out += node.handle(ev.Tick(node.next_deadline() or math.inf))
        if node.phase is not start:
            return out
    raise AssertionError(f"still in {node.phase} after 10 deadlines")


def run_until_terminal(node: Node, *, limit: int = 200) -> list[ev.Action]:
    """No peer ever speaks: tick at every deadline, giving fixes whenever it measures."""
    out: list[ev.Action] = []
    for _ in range(limit):
        if node.phase in (Phase.DONE, Phase.ABORTED):
            return out
        if node.phase is Phase.FLY:
            out += measure(node, node.phase_since + 1.0)
            continue
        if node.phase is Phase.MEASURE and not node.fixes:
            out += node.handle(ev.Fix(node.phase_since + 0.1, point(ME)))
        deadline = node.next_deadline()
        assert deadline is not None
        out += node.handle(ev.Tick(deadline))
    raise AssertionError(f"still in {node.phase} after {limit} deadlines")


# ---- phases and transitions ------------------------------------------------------------------


def test_start_flies_to_the_first_clue() -> None:
    node = Node(PARAMS, ME, offsets(ME), np.random.default_rng(1))
    actions = node.start(0.0)
    assert actions == [ev.FlyTo(point(ME), 0)]
    assert phase(node) is Phase.FLY and node.step == 0


def test_a_clean_step_walks_every_phase_in_order() -> None:
    node = make_node()
    seen = [node.phase]
    actions = node.handle(ev.Arrived(1.0))
    seen.append(node.phase)
    node.handle(ev.Fix(1.5, point(ME)))
    actions = node.handle(ev.Tick(2.0))
    seen.append(node.phase)
    (own_commit,) = published(actions, Commit)
    for peer in PEERS:
        node.handle(rx(3.0, commit(peer)))
    seen.append(node.phase)  # every live member committed: frozen at once
    (own_reveal,) = published(node.handle(ev.Tick(3.0 + PARAMS.reveal_delay_s)), Reveal)
    assert commitment_digest(own_reveal.header, own_reveal.pos_enu_m, own_reveal.nonce) == (
        own_commit.digest
    )
    actions = []
    for peer in PEERS[:-1]:
        actions += node.handle(rx(4.0, reveal(peer)))
    assert phase(node) is Phase.REVEAL and not actions
    # The last reveal: solve and fly on at once. Our own decision is the truth (the
    # certificate), so peers' decisions could only delay us, and nobody needs ours yet.
    actions = node.handle(rx(4.0, reveal(PEERS[-1])))
    seen.append(node.phase)
    assert not published(actions, Decide)
    assert node.left_decision is not None and not node.left_decision.sent
    own_decision = node.left_decision.decide
    assert own_decision.header.step == 0
    assert np.allclose(own_decision.waypoint_enu_m, Q[0], atol=1e-6)
    assert set(own_decision.inliers) == set(range(N)) and own_decision.outliers == ()
    (decided,) = of_type(actions, ev.Decided)
    assert isinstance(decided, ev.Decided) and not decided.adopted and decided.threshold == 4
    assert seen == [Phase.FLY, Phase.MEASURE, Phase.COMMIT, Phase.REVEAL, Phase.FLY]
    assert node.step == 1
    target = tuple(q + o for q, o in zip(decided.waypoint_enu_m, offsets(ME)[1], strict=True))
    assert of_type(actions, ev.FlyTo) == [ev.FlyTo(target, 1)]
    # Peers' decisions for the step we left are checked, not refused as stale.
    assert node.handle(rx(5.0, decide(PEERS[0]))) == []
    assert not rejected(node, "stale_step")
    # At the next point our decision goes out, once.
    assert published(node.handle(ev.Arrived(6.0)), Decide) == [own_decision]
    assert not published(node.handle(ev.Tick(7.0)), Decide)


def test_the_last_step_finishes_and_then_ignores_everything() -> None:
    node = make_node(directions=DIRECTIONS[:1], m_stars=(2,))
    actions = node.handle(rx(1.0, decide(1))) + node.handle(rx(1.1, decide(2)))
    assert phase(node) is Phase.DONE
    assert of_type(actions, ev.Finished) and of_type(actions, ev.FlyTo) == [ev.FlyTo(Q[0], 1)]
    assert node.handle(rx(2.0, commit(3))) == []
    assert node.handle(ev.Tick(1e6)) == []
    assert node.next_deadline() is None


def test_a_trigger_the_table_does_not_list_raises_and_changes_nothing() -> None:
    node = make_node()
    with pytest.raises(IllegalTransitionError, match="fly has no transition on solved") as err:
        node._fire(Trigger.SOLVED, 1.0)  # our bug: FLY has nothing to have solved
    assert (err.value.phase, err.value.trigger, err.value.step) == (Phase.FLY, Trigger.SOLVED, 0)
    assert phase(node) is Phase.FLY and node.phase_since == 0.0
    finished = make_node(directions=DIRECTIONS[:1], m_stars=(2,))
    finished.handle_all([rx(1.0, decide(1)), rx(1.1, decide(2))])
    assert phase(finished) is Phase.DONE
    for trigger in Trigger:
        with pytest.raises(IllegalTransitionError):
            finished._fire(trigger, 2.0)


def test_every_entry_of_the_table_is_reached(monkeypatch: pytest.MonkeyPatch) -> None:
    fired: set[tuple[Phase, Trigger]] = set()
    fire = Node._fire

    def recording(node: Node, trigger: Trigger, now: float, **kwargs: Any) -> None:
        fired.add((node.phase, trigger))
        fire(node, trigger, now, **kwargs)

    monkeypatch.setattr(Node, "_fire", recording)
    for scenario in SCENARIOS:
        scenario()
    assert sorted(set(TRANSITIONS) - fired, key=str) == []
    assert fired <= set(TRANSITIONS)


def test_a_poll_that_never_settles_raises() -> None:
    # With zero-length deadlines every phase is due the moment it begins, so a drone
    # without fixes would withdraw, abstain and retry for ever within one `now`.
    zero = {name: 0.0 for name in ("measure_window_s", "commit_timeout_s", "reveal_timeout_s")}
    node = make_node(**zero, decide_timeout_s=0.0, retry_hold_s=0.0, max_retries=10**6)
    with pytest.raises(PollNotSettledError, match="still firing after 16 passes"):
        node.handle(ev.Arrived(1.0))


# ---- scenarios that reach every entry of the table (see the test above) ------------------------


def reach_decide(**overrides: Any) -> Node:
    """A node in DECIDE after NO_SOLUTION: three reports, T = 4."""
    node = make_node(**overrides)
    at = commit_round(node)
    node.handle(ev.Tick(at + PARAMS.reveal_delay_s))  # REVEAL_DUE: ours goes out
    node.handle_all([rx(at + 1, reveal(1)), rx(at + 1, reveal(2))])
    tick_out(node)  # REVEAL_DEADLINE
    assert phase(node) is Phase.DECIDE and len(node.round.reveals) == 3
    return node


def reach(target: Phase, **overrides: Any) -> Node:
    """A node at step 0 in `target`, with no decision of its own yet."""
    if target is Phase.DECIDE:
        return reach_decide(**overrides)
    if target is Phase.HOLD:
        node = reach_decide(**overrides)
        tick_out(node)  # DECIDE_DEADLINE
        return node
    node = make_node(**overrides)
    if target is not Phase.FLY:
        node.handle(ev.Arrived(1.0))
    if target in (Phase.COMMIT, Phase.REVEAL):
        node.handle(ev.Fix(1.5, point(ME)))
        node.handle(ev.Tick(1.0 + PARAMS.measure_window_s))
    if target is Phase.REVEAL:
        node.handle_all([rx(3.0, commit(peer)) for peer in PEERS])
    assert phase(node) is target
    return node


def scenario_adopting_in_every_phase() -> None:
    one_step = {"directions": DIRECTIONS[:1], "m_stars": (2,)}
    for target in (Phase.FLY, Phase.MEASURE, Phase.COMMIT, Phase.REVEAL, Phase.DECIDE):
        for overrides in ({}, one_step):  # ADOPTED, then LAST_STEP
            node = reach(target, **overrides)
            node.handle_all([rx(50.0, decide(1)), rx(50.0, decide(2))])
            assert phase(node) is (Phase.DONE if overrides else Phase.FLY)
    for overrides in ({}, one_step):
        node = reach(Phase.HOLD, **overrides)
        node.handle_all([rx(90.0, decide(1)), rx(90.0, decide(2))])
        assert phase(node) is (Phase.DONE if overrides else Phase.FLY)


def scenario_a_clean_step_and_the_last_one() -> None:
    # START, ARRIVED, MEASURED, COMMITS_IN, REVEAL_DUE, REVEALS_IN, SOLVED, LAST_STEP
    node = make_node()
    for step, at in ((0, 10.0), (1, 100.0)):
        measure(node, at)
        node.handle_all([rx(at + 2, commit(peer, step=step)) for peer in PEERS])
        node.handle(ev.Tick(at + 2 + PARAMS.reveal_delay_s))
        node.handle_all([rx(at + 3, reveal(peer, step=step)) for peer in PEERS])
    assert phase(node) is Phase.DONE


def scenario_withdrawals_and_deadlines() -> None:
    late = make_node()  # LATE: the commit set froze while we measured
    late.handle(ev.Arrived(1.0))
    late.handle_all([rx(1.1, commit(1)), rx(1.2, reveal(1)), ev.Fix(1.3, point(ME))])
    late.handle(ev.Tick(1.0 + PARAMS.measure_window_s))
    assert late.round.withdrawn == {ME}
    no_fix = reach(Phase.MEASURE)  # NO_FIX, COMMIT_DEADLINE, then too few reports
    no_fix.handle(ev.Tick(1.0 + PARAMS.measure_window_s))
    tick_out(no_fix)  # nobody commits, nor do we
    assert phase(no_fix) is Phase.DECIDE and no_fix.solved_with[0] == ()
    away = make_node(max_retries=1)  # FLY_DEADLINE ... HOLD_OVER_AWAY ... RETRIES_SPENT
    away.handle(ev.Tick(PARAMS.fly_timeout_s))
    while phase(away) is not Phase.ABORTED:
        away.handle(ev.Tick(away.next_deadline() or math.inf))
    assert away.attempt == 1 and not away.arrived


def scenario_first_reveal_hold_over_and_plain_broadcast() -> None:
    node = reach(Phase.COMMIT)  # FIRST_REVEAL
    node.handle_all([rx(3.0, commit(1)), rx(3.1, reveal(1))])
    assert phase(node) is Phase.REVEAL
    node = reach(Phase.HOLD)  # HOLD_OVER: at the point, so measure again
    tick_out(node)
    assert phase(node) is Phase.MEASURE and node.attempt == 1
    plain = make_node(commit_reveal=False)  # PLAIN_BROADCAST
    measure(plain, 1.0)
    assert phase(plain) is Phase.REVEAL and plain.round.revealed


SCENARIOS = (
    scenario_adopting_in_every_phase,
    scenario_a_clean_step_and_the_last_one,
    scenario_withdrawals_and_deadlines,
    scenario_first_reveal_hold_over_and_plain_broadcast,
)


# ---- commit-reveal -----------------------------------------------------------------------------


def test_the_commit_set_freezes_at_the_first_reveal() -> None:
    node = make_node()
    measure(node, 1.0)
    node.handle(rx(2.0, commit(1)))
    node.handle(rx(2.1, commit(2)))
    assert phase(node) is Phase.COMMIT  # drones 3 and 4 have not committed yet
    node.handle(rx(2.5, reveal(1)))
    assert phase(node) is Phase.REVEAL and node.round.frozen_at == 2.5
    assert DroneId(1) in node.round.reveals
    node.handle(rx(2.6, commit(3)))
    assert rejected(node, "late_commit") == 1
    assert DroneId(3) not in node.round.commits


def test_an_early_reveal_is_held_until_its_commitment_arrives() -> None:
    node = make_node()
    measure(node, 1.0)
    node.handle(rx(2.0, reveal(2)))  # overtook its own commitment on the network
    assert phase(node) is Phase.COMMIT and not node.round.frozen
    assert DroneId(2) not in node.round.reveals
    node.handle(rx(2.2, commit(2)))
    assert node.round.frozen_at == 2.2 and phase(node) is Phase.REVEAL
    assert node.round.reveals[DroneId(2)][0] == point(2)
    assert sum(node.rejections.values()) == 0


def test_a_reveal_that_breaks_its_commitment_is_rejected_and_struck() -> None:
    node = make_node()
    measure(node, 1.0)
    node.handle(rx(2.0, commit(1)))
    node.handle(rx(2.1, reveal(1, pos=FAR)))
    assert rejected(node, "reveal_mismatch") == 1 and node.strikes[DroneId(1)] == 1
    assert DroneId(1) not in node.round.reveals


def test_strikes_up_to_the_limit_exclude() -> None:
    node = make_node(strike_limit=1)
    measure(node, 1.0)
    node.handle(rx(2.0, commit(1)))
    actions = node.handle(rx(2.1, reveal(1, pos=FAR)))
    assert ev.Excluded(DroneId(1), "strikes") in actions
    node.handle(rx(2.2, commit(1, attempt=0, pos=FAR)))
    assert rejected(node, "excluded_sender") == 1


def test_a_reveal_with_no_commitment_after_the_freeze_is_rejected() -> None:
    node = make_node()
    measure(node, 1.0)
    node.handle(rx(2.0, commit(1)))
    node.handle(rx(2.1, reveal(1)))  # freezes: drone 2 never committed
    node.handle(rx(2.2, reveal(2)))
    assert rejected(node, "uncommitted_reveal") == 1
    assert DroneId(2) not in node.round.reveals


def test_plain_broadcast_reveals_at_once_and_refuses_late_reveals() -> None:
    node = make_node(commit_reveal=False)
    actions = measure(node, 1.0)
    (own,) = published(actions, Reveal)
    assert own.nonce == b"" and not published(actions, Commit)
    assert phase(node) is Phase.REVEAL
    plain = Reveal(hdr(1), point(1), b"")
    node.handle(rx(2.0, plain))
    assert DroneId(1) in node.round.reveals
    node.handle(ev.Tick(2.0 + PARAMS.commit_timeout_s))  # the window closes: solve
    assert phase(node) is Phase.DECIDE
    node.handle(rx(33.0, Reveal(hdr(2), point(2), b"")))
    assert DroneId(2) not in node.round.reveals and rejected(node, "late_reveal") == 1


# ---- no fix, no decision -----------------------------------------------------------------------


def test_no_fix_withdraws_and_listens() -> None:
    node = make_node()
    node.handle(ev.Arrived(1.0))
    actions = node.handle(ev.Tick(1.0 + PARAMS.measure_window_s))
    (withdraw,) = published(actions, Withdraw)
    assert withdraw.reason == "no_fix" and withdraw.header == hdr(ME)
    assert ev.Withdrew(0, 0, "no_fix") in actions
    assert phase(node) is Phase.COMMIT and not node.round.reporting
    assert ME in node.round.withdrawn and not published(actions, Commit)


def test_too_slow_a_flight_withdraws_as_unreachable() -> None:
    node = make_node()
    actions = node.handle(ev.Tick(PARAMS.fly_timeout_s))
    assert [w.reason for w in published(actions, Withdraw)] == ["unreachable"]


def test_withdrawals_do_not_lower_the_roster_threshold() -> None:
    # Roster mode, N = 5, m* = 2: f_s = 1 and T_s = 4 while all five are live. Drones 1
    # and 2 withdraw; liars 3 and 4 report points on a fake circle through ours. Had
    # the withdrawals counted, f_s = 0 and T_s = 3 = our report + the liars' two, and
    # the exact circle through those three points would be followed.
    node = make_node(fault_mode="roster")
    measure(node, 10.0)
    fake = ((100.0, 90.0), (60.0, 50.0))  # with ours, on a circle that is not step 0's
    for i, sender in enumerate((1, 2)):
        node.handle(rx(11.0 + 0.1 * i, Withdraw(hdr(sender), "no_fix")))
    for sender, pos in zip((3, 4), fake, strict=True):
        node.handle(rx(12.0, commit(sender, pos=pos)))
    assert phase(node) is Phase.REVEAL
    actions: list[ev.Action] = []
    for sender, pos in zip((3, 4), fake, strict=True):
        actions += node.handle(rx(13.0, reveal(sender, pos=pos)))
    actions += tick_out(node)
    assert node.solved_with[1] == 4  # T_s of the whole live roster
    assert not of_type(actions, ev.Decided)
    assert [a.reason for a in published(actions, Abstain)] == ["not_enough_support"]


def test_no_decision_holds_retries_then_aborts_after_max_retries() -> None:
    node = make_node()
    actions = run_until_terminal(node)
    abstained = [a for a in actions if isinstance(a, ev.Abstained)]
    assert [(a.step, a.attempt, a.reason) for a in abstained] == [
        (0, attempt, "not_enough_reports") for attempt in range(PARAMS.max_retries + 1)
    ]
    assert [a.header.attempt for a in published(actions, Abstain)] == [0, 1, 2]
    assert [a.header.attempt for a in published(actions, Commit)] == [0, 1, 2]
    assert phase(node) is Phase.ABORTED
    assert of_type(actions, ev.Aborted) == [ev.Aborted(0, "no decision after 3 attempts")]
    assert actions[-1] == ev.FlyTo(LAUNCH, -1)
    assert not of_type(actions, ev.Decided)


# ---- decisions ---------------------------------------------------------------------------------


def test_f_plus_one_matching_decisions_are_adopted() -> None:
    node = make_node()
    assert not node.handle(rx(1.0, decide(1)))  # one decision may be a liar's
    nearby = (Q[0][0] + 1.0, Q[0][1])
    actions = node.handle(rx(1.1, decide(2, nearby)))
    (decided,) = of_type(actions, ev.Decided)
    assert isinstance(decided, ev.Decided) and decided.adopted and decided.step == 0
    assert decided.waypoint_enu_m == pytest.approx((Q[0][0] + 0.5, Q[0][1]))  # the median
    assert decided.reports == () and decided.threshold == 0
    assert node.step == 1 and phase(node) is Phase.FLY


def test_a_batch_that_completes_the_reveals_solves_before_adopting() -> None:
    # Fed one by one, the last reveal makes us solve and make our own decision before
    # the peers' decisions behind it are read. Fed together (one drain of the bus) they
    # must give the same: adopting instead would leave us without a Decide, which a
    # peer that abstained may need in order to adopt.
    node = make_node()
    at = commit_round(node)
    nearby = (Q[0][0] + 1.0, Q[0][1])
    batch = [rx(at, reveal(peer)) for peer in PEERS]
    batch += [rx(at, decide(1)), rx(at, decide(2, nearby))]
    actions = node.handle_all(batch)
    (decided,) = of_type(actions, ev.Decided)
    assert isinstance(decided, ev.Decided) and not decided.adopted
    assert node.left_decision is not None and node.left_decision.decide.header.sender == ME
    assert node.step == 1


def held(node: Node) -> Decide:
    """Our decision for the step we left, which has not gone out yet."""
    assert node.left_decision is not None and not node.left_decision.sent
    return node.left_decision.decide


def decide_step_0(node: Node) -> Decide:
    at = commit_round(node)
    for peer in PEERS:
        node.handle(rx(at, reveal(peer)))
    assert phase(node) is Phase.FLY and node.step == 1
    return held(node)


def test_a_peer_that_abstains_gets_our_held_decision_at_once() -> None:
    node = make_node()
    own = decide_step_0(node)
    # Still flying to step 1's point: a peer's abstention for step 0 asks for it.
    actions = node.handle(rx(20.0, Abstain(hdr(3), "not_enough_reports")))
    assert published(actions, Decide) == [own]
    assert node.left_decision is not None and node.left_decision.sent
    # Once per attempt: the same attempt's other abstainers had the same broadcast.
    assert not published(node.handle(rx(20.1, Abstain(hdr(4), "no_fix"))), Decide)
    # A peer still without a decision in its next attempt gets it again (it may have
    # lost it), and at our next point nothing more goes out.
    again = node.handle(rx(25.0, Abstain(hdr(3, attempt=1), "not_enough_reports")))
    assert published(again, Decide) == [own]
    assert not published(node.handle(ev.Arrived(26.0)), Decide)
    assert not rejected(node, "stale_step")


def test_an_abstention_for_a_step_we_adopted_is_stale() -> None:
    node = make_node()
    node.handle(rx(1.0, decide(1)))
    node.handle(rx(1.1, decide(2)))  # adopted: we have no decision of our own to send
    assert node.step == 1 and node.left_decision is None
    assert not node.handle(rx(1.2, Abstain(hdr(3), "no_fix")))
    assert rejected(node, "stale_step") == 1


def test_a_peer_that_abstained_first_gets_our_decision_when_we_make_it() -> None:
    node = make_node()
    at = commit_round(node)
    node.handle(rx(at, Abstain(hdr(4), "not_enough_reports")))  # it gave up before us
    actions: list[ev.Action] = []
    for peer in PEERS:
        actions += node.handle(rx(at + 0.1, reveal(peer)))
    (own,) = published(actions, Decide)
    assert own.header.sender == ME and node.step == 1
    assert not published(node.handle(ev.Arrived(at + 5)), Decide)  # it went out once


def test_the_final_decision_goes_out_at_once() -> None:
    node = make_node()
    at = commit_round(node)
    for peer in PEERS:
        node.handle(rx(at, reveal(peer)))
    first = held(node)
    measure(node, at + 5)
    for i, peer in enumerate(PEERS):
        node.handle(rx(at + 7 + 0.1 * i, commit(peer, step=1)))
    actions: list[ev.Action] = []
    for peer in PEERS:
        actions += node.handle(rx(at + 9, reveal(peer, step=1)))
    (final,) = published(actions, Decide)
    assert first.header.step == 0 and final.header.step == 1 and phase(node) is Phase.DONE


def test_a_batch_that_completes_the_last_steps_reveals_finishes_once() -> None:
    # The last reveals and peers' decisions in one drain: solving finishes the mission,
    # and the decisions behind them must not make us "adopt" and finish again.
    node = make_node()
    decide_step_0(node)
    at = node.phase_since
    measure(node, at + 5)
    for i, peer in enumerate(PEERS):
        node.handle(rx(at + 7 + 0.1 * i, commit(peer, step=1)))
    batch = [rx(at + 9, reveal(peer, step=1)) for peer in PEERS]
    batch += [rx(at + 9, decide(peer, Q[1], step=1)) for peer in PEERS[:3]]
    actions = node.handle_all(batch)
    assert len(of_type(actions, ev.Finished)) == 1 and phase(node) is Phase.DONE
    (decided,) = of_type(actions, ev.Decided)
    assert isinstance(decided, ev.Decided) and not decided.adopted


def test_a_drone_that_never_reaches_its_next_point_still_sends_its_decision() -> None:
    node = make_node()
    own = decide_step_0(node)
    actions = node.handle(ev.Tick(node.phase_since + PARAMS.fly_timeout_s))
    assert [w.reason for w in published(actions, Withdraw)] == ["unreachable"]
    assert published(actions, Decide) == [own]


def test_adopting_the_next_step_in_flight_sends_the_held_decision_first() -> None:
    node = make_node()
    own = decide_step_0(node)
    q1 = (Q[1][0] + 0.5, Q[1][1])
    node.handle(rx(20.0, decide(1, Q[1], step=1)))
    actions = node.handle(rx(20.1, decide(2, q1, step=1)))  # adopted while flying
    assert published(actions, Decide) == [own] and phase(node) is Phase.DONE


def test_rival_decisions_are_not_adopted() -> None:
    node = make_node()
    node.handle(rx(1.0, decide(1)))
    assert not of_type(node.handle(rx(1.1, decide(2, FAR))), ev.Decided)
    assert node.step == 0


def test_decisions_from_an_excluded_drone_do_not_count() -> None:
    node = make_node()
    node.handle(rx(1.0, commit(1)))
    node.handle(rx(1.1, commit(1, pos=FAR)))  # equivocation: drone 1 is out
    node.handle(rx(1.2, decide(2)))
    assert node.handle(rx(1.3, decide(1))) == []
    assert rejected(node, "excluded_sender") == 1 and node.step == 0


# ---- evidence ----------------------------------------------------------------------------------


def test_two_different_envelopes_for_one_slot_prove_equivocation() -> None:
    node = make_node()
    measure(node, 1.0)
    first, second = commit(3), commit(3, pos=FAR)
    node.handle(rx(2.0, first))
    actions = node.handle(rx(2.1, second))
    (proof,) = published(actions, Evidence)
    assert proof.accused == DroneId(3) and proof.envelopes == (envelope(first), envelope(second))
    assert ev.Excluded(DroneId(3), "equivocation") in actions
    decoder = Decoder(MISSION, 2, [s.public_hex for s in SIGNERS], commit_reveal=True)
    assert verify_equivocation(proof, decoder)
    assert node.round.commits[DroneId(3)] == first.digest  # the second never got in
    node.handle(rx(2.2, reveal(3)))
    assert rejected(node, "excluded_sender") == 1


def test_a_relayed_copy_that_differs_proves_equivocation_too() -> None:
    node = make_node()
    node.handle(rx(1.0, commit(2)))
    actions = node.handle(rx(1.5, commit(2, pos=FAR), relayed=True))
    assert ev.Excluded(DroneId(2), "equivocation") in actions
    assert len(published(actions, Evidence)) == 1


def test_the_same_envelope_twice_is_a_duplicate_not_equivocation() -> None:
    node = make_node()
    measure(node, 1.0)
    message = commit(3)
    node.handle(rx(2.0, message))
    actions = node.handle(rx(2.1, message))
    assert actions == [] and rejected(node, "duplicate") == 1
    assert not node.excluded


def test_a_relayed_copy_first_still_lets_the_direct_delivery_in() -> None:
    node = make_node()
    measure(node, 1.0)
    node.handle(rx(2.0, commit(3), relayed=True))
    assert DroneId(3) not in node.round.commits  # relayed copies are evidence, not input
    node.handle(rx(2.1, commit(3)))
    assert DroneId(3) in node.round.commits and rejected(node, "duplicate") == 0


def test_a_decision_that_saw_another_reveal_makes_us_relay_ours_once() -> None:
    node = make_node()
    at = commit_round(node)
    ours = reveal(2)
    node.handle(rx(at, ours))
    ours_digest = envelope_digest(envelope(ours))
    theirs = envelope_digest(envelope(reveal(2, pos=FAR)))
    # Three rival waypoints, so that nothing is adopted and every decision is checked.
    agreeing = replace(decide(3, FAR2), seen=pack_seen([(DroneId(2), ours_digest)]))
    assert not published(node.handle(rx(at + 0.1, agreeing)), Evidence)
    conflicting = replace(decide(1, Q[0]), seen=pack_seen([(DroneId(2), theirs)]))
    (notice,) = published(node.handle(rx(at + 0.2, conflicting)), Evidence)
    assert notice.accused == DroneId(2) and notice.envelopes == (envelope(ours),)
    again = replace(decide(4, FAR), seen=pack_seen([(DroneId(2), theirs)]))
    assert not published(node.handle(rx(at + 0.3, again)), Evidence)
    assert not node.excluded and node.step == 0  # a notice is not a proof


def test_decisions_for_the_step_we_left_are_still_checked_for_equivocation() -> None:
    node = make_node()
    at = commit_round(node)
    ours = reveal(2)
    for peer in PEERS:
        node.handle(rx(at, ours if peer == 2 else reveal(peer)))
    assert node.step == 1  # decided and flying on
    theirs = envelope_digest(envelope(reveal(2, pos=FAR)))
    conflicting = replace(decide(1), seen=pack_seen([(DroneId(2), theirs)]))
    (notice,) = published(node.handle(rx(at + 0.2, conflicting)), Evidence)
    assert notice.accused == DroneId(2) and notice.envelopes == (envelope(ours),)
    # Two decisions from one sender for the step left are an equivocation of their own.
    (proof,) = published(node.handle(rx(at + 0.3, decide(1, FAR))), Evidence)
    assert proof.accused == DroneId(1) and DroneId(1) in node.excluded


# ---- steps and attempts ------------------------------------------------------------------------


def test_stale_and_future_steps_are_rejected_and_the_next_step_is_the_shells_to_hold() -> None:
    node = make_node()
    node.handle(rx(1.0, commit(3, step=2, pos=FAR)))
    assert rejected(node, "future_step") == 1
    # One step ahead belongs to the shell's intake (swarmd.intake holds it): fed to
    # the node, it is our own bug.
    with pytest.raises(UnplacedMessageError):
        node.handle(rx(1.1, commit(4, step=1)))
    node.handle(rx(1.2, decide(1)))
    node.handle(rx(1.3, decide(2)))  # adopt: on to step 1
    assert node.step == 1
    node.handle(rx(2.0, commit(3, step=0)))
    assert rejected(node, "stale_step") == 1


def test_older_attempts_are_stale_but_their_decisions_still_count() -> None:
    node = make_node()
    run_until_hold(node)
    node.handle(ev.Tick(node.phase_since + PARAMS.retry_hold_s))
    assert node.attempt == 1
    node.handle(rx(100.0, commit(3, attempt=0)))
    assert rejected(node, "stale_step") == 1
    node.handle(rx(100.1, decide(1, attempt=0)))
    actions = node.handle(rx(100.2, decide(2, attempt=0)))
    assert of_type(actions, ev.Decided)


def test_a_later_attempt_is_the_shells_to_hold() -> None:
    node = make_node()
    with pytest.raises(UnplacedMessageError):
        node.handle(rx(1.0, commit(3, attempt=1)))
    assert DroneId(3) not in node.round.commits


def run_until_hold(node: Node) -> None:
    for _ in range(20):
        if node.phase is Phase.HOLD:
            return
        if node.phase is Phase.FLY:
            measure(node, 1.0)
            continue
        deadline = node.next_deadline()
        assert deadline is not None
        node.handle(ev.Tick(deadline))
    raise AssertionError(f"never held; in {node.phase}")


# ---- rejections --------------------------------------------------------------------------------


def test_codec_rejections_and_our_own_loopback_are_counted_apart() -> None:
    node = make_node()
    node.handle(ev.Rejected(1.0, Reason.BAD_SIGNATURE))
    node.handle(ev.Rejected(1.1, Reason.BAD_SIGNATURE))
    node.handle(ev.Rejected(1.2, Reason.OVERSIZED))
    node.handle(rx(1.3, commit(ME)))  # our own publication coming back: ignored silently
    assert dict(node.rejections) == {"bad_signature": 2, "oversized": 1}  # counted as strings
    assert ME not in node.round.commits


def test_no_honest_input_is_ever_rejected_in_a_clean_step() -> None:
    node = make_node()
    at = commit_round(node)
    for peer in PEERS:
        node.handle(rx(at, reveal(peer)))
    assert node.step == 1  # decided on the last reveal
    for peer in PEERS:  # the peers' decisions for the step we left are checked, not refused
        node.handle(rx(at + 1, decide(peer)))
    assert sum(node.rejections.values()) == 0
    assert not node.excluded and not node.strikes
