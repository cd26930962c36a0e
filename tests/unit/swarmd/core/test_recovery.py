"""Recovery of lost messages (swarmd.core.recovery), driven by hand like test_node.

The mission is test_node's: five drones in 2-D, f = 1, so a lost commitment needs
f + 1 = 2 revealers to vouch for it. We are drone 0.
"""

from __future__ import annotations

import math

import pytest

from swarmd.codec import Decoder, encode, verify_equivocation
from swarmd.core import events as ev
from swarmd.core import recovery
from swarmd.core.evidence import note
from swarmd.core.messages import (
    Abstain,
    Ask,
    DroneId,
    Evidence,
    Reveal,
    Withdraw,
    bitmap_ids,
    commitment_digest,
    frozen_set_digest,
    id_bitmap,
)
from swarmd.core.node import Node, Phase
from swarmd.errors import PeerMisbehaved
from tests.unit.swarmd.core.test_node import (
    ME,
    MISSION,
    PARAMS,
    PEERS,
    SIGNERS,
    N,
    commit,
    decide,
    envelope,
    hdr,
    make_node,
    measure,
    nonce,
    phase,
    point,
    published,
    reach,
    reach_decide,
    rejected,
    reveal,
    rx,
    tick_out,
)

LOST = DroneId(4)  # the peer whose commitment we lose
DECODER = Decoder(MISSION, 2, [s.public_hex for s in SIGNERS], commit_reveal=True)


def committed_without(node: Node, lost: DroneId, now: float = 10.0) -> float:
    """Measure and commit; every peer but `lost` commits to us. Returns the time."""
    measure(node, now)
    for i, peer in enumerate(PEERS):
        if peer != lost:
            node.handle(rx(now + 2 + 0.1 * i, commit(peer)))
    assert phase(node) is Phase.COMMIT  # still waiting for `lost`
    return now + 3


def full_set(node: Node) -> dict[DroneId, bytes]:
    """Every drone's commitment, ours included: what an honest peer froze."""
    everyone = {peer: commit(peer).digest for peer in PEERS}
    return {ME: node.round.commits[ME], **everyone}


def vouching_reveal(sender: int, frozen: dict[DroneId, bytes]) -> Reveal:
    plain = reveal(sender)
    return Reveal(plain.header, plain.pos_enu_m, plain.nonce, *summary(frozen))


def summary(frozen: dict[DroneId, bytes]) -> tuple[bytes, bytes]:
    return id_bitmap(frozen), frozen_set_digest(frozen)


# ---- commitments recovered by vouching -------------------------------------------------


def test_a_lost_commitment_is_recovered_once_f_plus_one_revealers_vouch_for_it() -> None:
    node = make_node()
    at = committed_without(node, LOST)
    frozen = full_set(node)
    node.handle(rx(at, vouching_reveal(1, frozen)))  # freezes us without drone 4
    node.handle(rx(at + 0.1, reveal(LOST)))
    assert LOST not in node.round.reveals  # one voucher: could be a liar
    assert rejected(node, "uncommitted_reveal") == 1
    node.handle(rx(at + 0.2, vouching_reveal(2, frozen)))
    assert LOST in node.round.reveals and node.round.vouched[LOST] == frozen[LOST]
    assert node.recovery["commits_vouched"] == 1


def test_vouchers_that_arrive_first_are_counted_when_the_reveal_comes() -> None:
    node = make_node()
    at = committed_without(node, LOST)
    frozen = full_set(node)
    node.handle_all([rx(at, vouching_reveal(1, frozen)), rx(at, vouching_reveal(2, frozen))])
    assert LOST not in node.round.reveals
    node.handle(rx(at + 0.5, reveal(LOST)))
    assert LOST in node.round.reveals


def test_a_voucher_for_another_commitment_does_not_count() -> None:
    node = make_node()
    at = committed_without(node, LOST)
    frozen = full_set(node)
    other = {**frozen, LOST: commit(LOST, pos=(1.0, 2.0)).digest}  # not what 4 reveals
    node.handle(rx(at, vouching_reveal(1, frozen)))
    node.handle(rx(at, vouching_reveal(2, other)))
    node.handle(rx(at + 0.1, reveal(LOST)))
    assert LOST not in node.round.reveals


def test_a_reveal_that_breaks_the_vouched_commitment_is_never_accepted() -> None:
    node = make_node()
    at = committed_without(node, LOST)
    frozen = full_set(node)
    node.handle_all([rx(at, vouching_reveal(1, frozen)), rx(at, vouching_reveal(2, frozen))])
    node.handle(rx(at + 0.1, reveal(LOST, pos=(1.0, 2.0))))  # not what it committed to
    assert LOST not in node.round.reveals and LOST not in node.round.vouched


def test_an_excluded_voucher_does_not_count() -> None:
    node = make_node()
    at = committed_without(node, LOST)
    frozen = full_set(node)
    node.excluded.add(DroneId(2))
    node.handle_all([rx(at, vouching_reveal(1, frozen)), rx(at, vouching_reveal(2, frozen))])
    node.handle(rx(at + 0.1, reveal(LOST)))
    assert LOST not in node.round.reveals


def test_our_reveal_says_which_commit_set_we_froze() -> None:
    node = make_node()
    at = committed_without(node, LOST)
    node.handle(rx(at, reveal(1)))  # freezes without 4
    actions = node.handle(ev.Tick(at + PARAMS.reveal_delay_s))
    (ours,) = published(actions, Reveal)
    held = dict(node.round.commits)
    assert bitmap_ids(ours.frozen) == sorted(held) and LOST not in held
    assert ours.frozen_digest == frozen_set_digest(held)


# ---- asking again for reveals and decisions ----------------------------------------------


def revealing_without(node: Node, lost: DroneId) -> float:
    """Every commitment in, our reveal out, every peer's reveal but `lost`'s."""
    measure(node, 10.0)
    node.handle_all([rx(12.0, commit(peer)) for peer in PEERS])  # COMMITS_IN at 12
    node.handle(ev.Tick(12.0 + PARAMS.reveal_delay_s))
    node.handle_all([rx(LAST_NEWS, reveal(peer)) for peer in PEERS if peer != lost])
    assert phase(node) is Phase.REVEAL
    return 12.0 + PARAMS.reveal_delay_s


LAST_NEWS = 12.5  # when `revealing_without`'s reveals come in


def test_a_missing_reveal_is_asked_for_at_most_max_asks_times() -> None:
    node = make_node()
    revealed_at = revealing_without(node, LOST)
    gap = recovery.ASK_SHARE * PARAMS.reveal_timeout_s
    asks: list[Ask] = []
    due = max(revealed_at, LAST_NEWS) + gap  # a gap after the phase's start and the news
    for _ in range(recovery.MAX_ASKS):
        assert node.next_deadline() == due
        asks += published(node.handle(ev.Tick(due)), Ask)
        due += gap  # and after our last ask
    assert [(a.reveals, a.decides) for a in asks] == [((LOST,), ())] * recovery.MAX_ASKS
    assert node.next_deadline() == 12.0 + PARAMS.reveal_timeout_s  # no fourth ask
    tick_out(node)
    assert phase(node) is not Phase.REVEAL


def test_nothing_is_asked_while_the_attempt_still_has_news() -> None:
    node = make_node()
    measure(node, 10.0)
    node.handle_all([rx(12.0, commit(peer)) for peer in PEERS])
    node.handle(ev.Tick(12.0 + PARAMS.reveal_delay_s))
    gap = recovery.ASK_SHARE * PARAMS.reveal_timeout_s
    late = 12.2 + gap / 2
    for peer in PEERS[:-1]:  # a slow fan-in: one reveal every half gap
        actions = node.handle(rx(late, reveal(peer)))
        assert not published(actions, Ask) and node.next_deadline() == late + gap
        late += gap / 2
    (ask,) = published(node.handle(ev.Tick(late - gap / 2 + gap)), Ask)
    assert ask.reveals == (PEERS[-1],)


def test_the_answer_to_an_ask_completes_the_round() -> None:
    node = make_node()
    revealing_without(node, LOST)
    asked_at = LAST_NEWS + recovery.ASK_SHARE * PARAMS.reveal_timeout_s
    node.handle(ev.Tick(asked_at))
    node.handle(rx(asked_at + 0.1, reveal(LOST)))  # sent again by drone 4
    assert node.step == 1 and node.left_round is not None
    assert LOST in node.left_round.reveals


def test_nothing_is_asked_when_nothing_is_missing() -> None:
    node = make_node()
    measure(node, 10.0)
    node.handle_all([rx(12.0, commit(peer)) for peer in PEERS])
    actions = node.handle(ev.Tick(12.0 + PARAMS.reveal_delay_s))
    actions += node.handle_all([rx(12.5, reveal(peer)) for peer in PEERS])
    assert not published(actions, Ask) and node.phase is not Phase.REVEAL


def test_an_abstainer_asks_for_the_decisions_it_lacks() -> None:
    node = reach(Phase.DECIDE)
    node.handle(rx(node.phase_since + 0.1, Abstain(hdr(3), "ambiguous")))
    node.handle(rx(node.phase_since + 0.1, decide(1)))
    due = node.next_deadline()
    assert due == node.phase_since + 0.1 + recovery.ASK_SHARE * PARAMS.decide_timeout_s
    (ask,) = published(node.handle(ev.Tick(due)), Ask)
    assert ask.decides == (2, 4) and ask.reveals == ()


def test_an_ask_does_not_move_the_decide_deadline() -> None:
    node = reach(Phase.DECIDE)
    since = node.phase_since
    while phase(node) is Phase.DECIDE:
        node.handle(ev.Tick(node.next_deadline() or math.inf))
    assert node.phase is Phase.HOLD and node.phase_since == since + PARAMS.decide_timeout_s


# ---- answering -----------------------------------------------------------------------------


def ask_from(sender: int, *, reveals: tuple[int, ...] = (), decides: tuple[int, ...] = ()) -> Ask:
    ids = tuple(DroneId(d) for d in reveals), tuple(DroneId(d) for d in decides)
    return Ask(hdr(sender), *ids)


def test_a_drone_sends_its_reveal_again_byte_identical_and_rate_limited() -> None:
    node = make_node()
    measure(node, 10.0)
    node.handle_all([rx(12.0, commit(peer)) for peer in PEERS])
    (first,) = published(node.handle(ev.Tick(12.0 + PARAMS.reveal_delay_s)), Reveal)
    gap = recovery.RESEND_GAP_S
    again = published(node.handle(rx(13.0, ask_from(1, reveals=(0,)))), Reveal)
    assert again == [first]
    assert encode(again[0], SIGNERS[ME]) == encode(first, SIGNERS[ME])  # a duplicate
    assert not published(node.handle(rx(13.0 + gap / 2, ask_from(2, reveals=(0,)))), Reveal)
    for k in range(1, recovery.ASKS_PER_ATTEMPT):
        node.handle(rx(13.0 + k * gap * 2, ask_from(1, reveals=(0,))))
    beyond = rx(20.0, ask_from(1, reveals=(0,)))  # one ask more than an honest drone makes
    assert not published(node.handle(beyond), Reveal)
    assert not published(node.handle(rx(21.0, ask_from(3, reveals=(2,)))), Reveal)  # not us


def test_a_drone_that_moved_on_sends_its_decision_for_the_step_left() -> None:
    node = make_node()
    measure(node, 10.0)
    node.handle_all([rx(12.0, commit(peer)) for peer in PEERS])
    node.handle(ev.Tick(12.0 + PARAMS.reveal_delay_s))
    node.handle_all([rx(13.0, reveal(peer)) for peer in PEERS])
    assert node.step == 1 and node.left_decision is not None
    (sent,) = published(node.handle(rx(14.0, ask_from(1, decides=(0,)))), type(decide(1)))
    assert sent == node.left_decision.decide


def test_a_finished_drone_still_answers_for_the_final_step() -> None:
    node = make_node(directions=PARAMS.directions[:1], m_stars=(2,))
    measure(node, 10.0)
    node.handle_all([rx(12.0, commit(peer)) for peer in PEERS])
    node.handle(ev.Tick(12.0 + PARAMS.reveal_delay_s))
    node.handle_all([rx(13.0, reveal(peer)) for peer in PEERS])
    assert node.phase is Phase.DONE and node.left_decision is not None
    decided = node.left_decision.decide
    assert published(node.handle(rx(20.0, ask_from(2, decides=(0,)))), type(decided)) == [decided]
    assert published(node.handle(rx(21.0, Abstain(hdr(3, attempt=1), "x"))), type(decided))
    node.handle(rx(22.0, decide(4)))
    assert DroneId(4) in node.decisions  # the shell stops lingering once all decided


# ---- relays: third drones quote their copy ------------------------------------------------


def revealed_round(node: Node) -> float:
    """Measure, take every commitment and every peer's reveal; we stay in the step
    (drone 4's reveal never comes). Returns the time."""
    measure(node, 10.0)
    node.handle_all([rx(12.0, commit(peer)) for peer in PEERS])
    node.handle(ev.Tick(12.0 + PARAMS.reveal_delay_s))
    node.handle_all([rx(13.0, reveal(peer)) for peer in PEERS if peer != LOST])
    assert phase(node) is Phase.REVEAL
    return 13.0


def relayed_by(relayer: DroneId, nths: tuple[int, ...]) -> tuple[DroneId, DroneId]:
    """(asker, owner of a reveal we hold) such that `relayer` is drawn for each of the
    asker's `nths` asks about it."""
    for asker in PEERS:
        for owner in PEERS:
            if len({asker, owner, relayer, LOST}) < 4:
                continue
            drawn = [recovery.relayers(PARAMS.roster, hdr(asker), owner, n) for n in nths]
            if all(relayer in chosen for chosen in drawn):
                return asker, owner
    raise AssertionError(f"drone {relayer} is drawn for no such asks")


def test_relayers_are_the_same_everywhere_never_the_asker_or_owner_and_drawn_per_ask() -> None:
    ask = hdr(1)
    draws = [recovery.relayers(PARAMS.roster, ask, DroneId(2), nth) for nth in range(6)]
    assert all(len(d) == recovery.RELAYS_PER_ASK for d in draws)
    assert all(DroneId(1) not in d and DroneId(2) not in d for d in draws)
    assert draws[0] == recovery.relayers(PARAMS.roster, hdr(1), DroneId(2), 0)
    assert len({tuple(d) for d in draws}) > 1  # a silent relayer is not drawn for good


def test_a_drawn_relayer_quotes_its_signed_copy_of_the_reveal_asked_for() -> None:
    node = make_node()
    at = revealed_round(node)
    asker, owner = relayed_by(ME, nths=(1, 2))
    first = node.handle(rx(at + 1, ask_from(asker, reveals=(owner,))))
    assert not published(first, Evidence)  # a first ask is for the owner alone
    actions = node.handle(rx(at + 2, ask_from(asker, reveals=(owner,))))
    (quoted,) = published(actions, Evidence)
    assert quoted.accused == owner and quoted.envelopes == (envelope(reveal(owner)),)
    assert quoted.header.step == 0 and quoted.header.attempt == 0
    assert node.recovery["copies_relayed"] == 1
    again = node.handle(rx(at + 2 + recovery.RESEND_GAP_S / 2, ask_from(asker, reveals=(owner,))))
    assert not published(again, Evidence)  # that copy went out a moment ago


def test_a_drone_relays_exactly_the_asks_it_is_drawn_for() -> None:
    node = make_node()
    at = revealed_round(node)
    owner, asker = DroneId(2), DroneId(3)
    drawn = []
    for nth in range(recovery.ASKS_PER_ATTEMPT + 1):
        request = rx(at + nth, ask_from(asker, reveals=(owner,)))
        relayed = bool(published(node.handle(request), Evidence))
        chosen = 0 < nth < recovery.ASKS_PER_ATTEMPT and ME in recovery.relayers(
            PARAMS.roster, hdr(asker), owner, nth
        )  # never for a first ask: the owner answers that alone
        assert relayed == chosen, nth
        drawn.append(chosen)
    assert any(drawn) and not all(drawn)  # this asker and owner exercise both cases


def test_a_drone_that_moved_on_relays_from_the_step_it_left() -> None:
    node = make_node()
    at = revealed_round(node)
    node.handle(rx(at + 0.5, reveal(LOST)))
    assert node.step == 1
    asker, owner = relayed_by(ME, nths=(1,))
    node.handle(rx(at + 1, ask_from(asker, reveals=(owner,))))
    (quoted,) = published(node.handle(rx(at + 2, ask_from(asker, reveals=(owner,)))), Evidence)
    assert quoted.header.step == 0 and quoted.envelopes == (envelope(reveal(owner)),)


def test_a_relayed_reveal_of_our_attempt_is_taken_like_a_direct_one() -> None:
    node = make_node()
    at = revealed_round(node)
    relay = Evidence(hdr(1), LOST, (envelope(reveal(LOST)),))
    node.handle_all([rx(at + 1, relay), rx(at + 1, reveal(LOST), relayed=True)])
    assert node.step == 1  # every reveal in: solved and moved on
    assert node.left_round is not None and LOST in node.left_round.reveals


def test_a_relayed_reveal_that_breaks_its_commitment_is_refused_and_struck() -> None:
    node = make_node()
    at = revealed_round(node)
    node.handle(rx(at + 1, reveal(LOST, pos=(1.0, 2.0)), relayed=True))
    assert LOST not in node.round.reveals
    assert rejected(node, "reveal_mismatch") == 1 and node.strikes[LOST] == 1


def test_a_relayed_reveal_of_another_attempt_is_only_evidence() -> None:
    node = make_node()
    at = revealed_round(node)
    node.handle(rx(at + 1, reveal(LOST, attempt=1), relayed=True))
    assert LOST not in node.round.reveals and phase(node) is Phase.REVEAL


def test_a_relayed_decision_counts_towards_adopting() -> None:
    node = reach_decide()
    actions = node.handle_all([rx(30.0, decide(1), relayed=True), rx(30.0, decide(2))])
    assert node.step == 1 and published(actions, Withdraw) == []


# ---- adopting before reporting -----------------------------------------------------------


def test_adopting_before_the_freeze_withdraws_so_nobody_waits_for_us() -> None:
    node = reach(Phase.COMMIT)
    actions = node.handle_all([rx(5.0, decide(1)), rx(5.0, decide(2))])
    assert [w.reason for w in published(actions, Withdraw)] == ["adopted"]
    assert node.step == 1


def test_adopting_after_the_freeze_still_reveals_our_report() -> None:
    node = reach(Phase.REVEAL)  # frozen at 3.0, our reveal due at 3.2
    actions = node.handle_all([rx(3.1, decide(1)), rx(3.1, decide(2))])
    (ours,) = published(actions, Reveal)
    assert ours.header.step == 0 and ours.pos_enu_m == point(ME) and node.step == 1


# ---- members not heard from in the step before --------------------------------------------


def test_a_member_silent_for_a_whole_step_is_not_waited_for_at_the_next() -> None:
    node = make_node()
    silent = DroneId(4)
    measure(node, 10.0)
    node.handle_all([rx(12.0, commit(peer)) for peer in PEERS if peer != silent])
    assert phase(node) is Phase.COMMIT  # step 0: 4 is still waited for
    tick_out(node)  # the commit deadline
    node.handle(ev.Tick(node.next_deadline() or math.inf))  # our reveal
    node.handle_all([rx(50.0, reveal(peer)) for peer in PEERS if peer != silent])
    assert node.step == 1 and node.quiet == {silent}
    measure(node, 100.0)
    node.handle_all([rx(102.0, commit(peer, step=1)) for peer in PEERS if peer != silent])
    assert phase(node) is Phase.REVEAL and node.round.frozen_at == 102.0


# ---- the wire ----------------------------------------------------------------------------


def test_asks_and_reveal_summaries_survive_the_codec() -> None:
    decoder = DECODER
    ask = ask_from(1, reveals=(0, 4), decides=(2,))
    assert decoder.decode(envelope(ask)) == ask
    frozen = {DroneId(d): bytes([d]) * 32 for d in range(N)}
    summarised = Reveal(hdr(2), point(2), nonce(2), *summary(frozen))
    assert decoder.decode(envelope(summarised)) == summarised


def test_two_different_asks_in_one_attempt_are_no_equivocation() -> None:
    decoder = DECODER
    first, second = ask_from(1, reveals=(2,)), ask_from(1, reveals=(2, 3))
    records: dict = {}  # type: ignore[type-arg]
    assert note(records, first, envelope(first), as_input=True) is None
    assert note(records, second, envelope(second), as_input=True) is None
    proof = Evidence(hdr(3), DroneId(1), (envelope(first), envelope(second)))
    assert not verify_equivocation(proof, decoder)


def test_a_digest_commits_to_every_entry_of_the_set() -> None:
    frozen = {DroneId(d): commitment_digest(hdr(d), point(d), nonce(d)) for d in range(N)}
    changed = {**frozen, DroneId(3): bytes(32)}
    assert frozen_set_digest(frozen) != frozen_set_digest(changed)
    assert bitmap_ids(id_bitmap(frozen)) == sorted(frozen)


@pytest.mark.parametrize(
    ("frozen", "digest"),
    [
        (b"\x20", bytes(16)),  # drone 5: past the roster of five
        (b"\x01\x00", bytes(16)),  # a trailing zero byte: one set, one encoding
        (b"\x1f", b""),  # a set without its digest
        (b"", bytes(16)),  # a digest without a set
        (b"\x1f", bytes(8)),  # a short digest
    ],
)
def test_a_malformed_summary_is_refused(frozen: bytes, digest: bytes) -> None:
    bad = Reveal(hdr(2), point(2), nonce(2), frozen, digest)
    try:
        raw = envelope(bad)
    except ValueError:
        return  # refused on the way out already (no decoder would take it)
    with pytest.raises(PeerMisbehaved) as refused:
        DECODER.decode(raw)
    assert refused.value.reason == "bad_field"


def test_an_ask_naming_a_drone_outside_the_roster_is_refused() -> None:
    with pytest.raises(PeerMisbehaved) as refused:
        DECODER.decode(envelope(ask_from(1, reveals=(7,))))
    assert refused.value.reason == "bad_field"
