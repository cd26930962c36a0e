"""Equivocation proofs and conflict notices: acceptance and every way to refuse one."""

from __future__ import annotations

from dataclasses import replace

import pytest

from swarmd.codec import (
    Reason,
    encode,
    open_notice,
    open_proof,
    verify_equivocation,
)
from swarmd.core.messages import (
    Commit,
    Evidence,
    Message,
)
from swarmd.errors import PeerMisbehaved
from tests.unit.swarmd.codec_cases import (
    CONFLICTS,
    SIGNERS,
    VALID,
    decoder,
    header,
    items_of,
    quote,
    reveal,
    sign_items,
)

# --- evidence -----------------------------------------------------------------------------


@pytest.mark.parametrize("first, second", CONFLICTS)
def test_an_equivocation_proof_holds(first: Message, second: Message) -> None:
    wire = decoder().decode(encode(quote(first, second), SIGNERS[1]))
    assert isinstance(wire, Evidence)
    assert verify_equivocation(wire, decoder())
    assert open_proof(wire, decoder()) == (first, second)


def _refused_proofs() -> list[tuple[Evidence, Reason]]:
    mine = reveal(sender=3)
    good = encode(mine, SIGNERS[3])
    forged = sign_items(items_of(reveal(sender=3, x=13.0)), SIGNERS[4])
    foreign = items_of(reveal(sender=3, x=13.0))
    foreign[1] = "another-mission"
    notices = (quote(mine), quote(mine, reveal(sender=3, x=1.0)))
    nested_by_accused = [replace(e, header=header(3)) for e in notices]
    return [
        (replace(quote(mine), envelopes=(good, b"\xc1")), Reason.EVIDENCE_INVALID),
        (replace(quote(mine), envelopes=(good, forged)), Reason.EVIDENCE_INVALID),
        (
            replace(quote(mine), envelopes=(good, sign_items(foreign, SIGNERS[3]))),
            Reason.EVIDENCE_INVALID,
        ),
        (quote(reveal(sender=2), reveal(sender=2, x=1.0)), Reason.EVIDENCE_NOT_ACCUSED),
        (quote(mine, reveal(sender=2, x=1.0)), Reason.EVIDENCE_NOT_ACCUSED),
        (quote(mine, reveal(sender=3, x=1.0, step=5)), Reason.EVIDENCE_NOT_CONFLICT),
        (quote(mine, replace(mine, header=header(3, attempt=1))), Reason.EVIDENCE_NOT_CONFLICT),
        (quote(mine, Commit(header(3), bytes(32))), Reason.EVIDENCE_NOT_CONFLICT),
        (quote(mine, mine), Reason.EVIDENCE_NOT_CONFLICT),
        # Two different Evidence messages by the accused for one slot: a conflict in every
        # way but one, and an honest drone may publish several Evidence per step.
        (quote(*nested_by_accused), Reason.EVIDENCE_NESTED),
    ]


@pytest.mark.parametrize("evidence, reason", _refused_proofs())
def test_a_false_proof_is_refused(evidence: Evidence, reason: Reason) -> None:
    assert not verify_equivocation(evidence, decoder())
    with pytest.raises(PeerMisbehaved) as caught:
        open_proof(evidence, decoder())
    # Blame goes to whoever published the evidence, never to the drone it accuses.
    assert (caught.value.sender, caught.value.reason) == (1, reason)


def test_a_notice_is_not_a_proof() -> None:
    notice = quote(reveal(sender=3))
    assert not verify_equivocation(notice, decoder())
    with pytest.raises(ValueError, match="two envelopes"):
        open_proof(notice, decoder())


def test_a_conflict_notice_opens_to_the_accused_message() -> None:
    wire = decoder().decode(encode(quote(reveal(sender=3)), SIGNERS[1]))
    assert isinstance(wire, Evidence)
    assert open_notice(wire, decoder()) == reveal(sender=3)


@pytest.mark.parametrize(
    "evidence, reason",
    [
        (replace(quote(reveal(sender=3)), envelopes=(VALID[:-1],)), Reason.EVIDENCE_INVALID),
        (quote(reveal(sender=2)), Reason.EVIDENCE_NOT_ACCUSED),
        (quote(replace(quote(reveal(sender=3)), header=header(3))), Reason.EVIDENCE_NESTED),
    ],
)
def test_a_bad_conflict_notice_is_refused(evidence: Evidence, reason: Reason) -> None:
    with pytest.raises(PeerMisbehaved) as caught:
        open_notice(evidence, decoder())
    assert (caught.value.sender, caught.value.reason) == (1, reason)


def test_open_notice_wants_one_envelope() -> None:
    with pytest.raises(ValueError, match="one envelope"):
        open_notice(quote(reveal(sender=3), reveal(sender=3, x=1.0)), decoder())
