"""`Round`: its refusals, and `seen_differently`'s one-comparison fast path against the
definition."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from swarmd.core.messages import (
    DroneId,
    Header,
    Reveal,
    commitment_digest,
    envelope_digest,
    pack_seen,
)
from swarmd.core.reasons import Reason
from swarmd.core.round import Round

ME = DroneId(0)


def round_with(reveals: list[int]) -> Round:
    r = Round(0, 0, 0.0)
    for d in reveals:
        envelope = b"" if d == ME else b"envelope of %d" % d  # our own is the shell's
        r.reveals[DroneId(d)] = ((float(d), 0.0, 0.0), envelope)
    return r


def definition(r: Round, seen: list[tuple[DroneId, bytes]]) -> list[DroneId]:
    """Every drone but us that `seen` lists with a digest other than ours."""
    return sorted(
        {d for d, digest in seen if d != ME and d in r.reveals and r.reveal_digest(d) != digest}
    )


def honest_seen(r: Round, decider: DroneId) -> list[tuple[DroneId, bytes]]:
    """What an honest decider that used our reveals lists (our entry as we sent it)."""
    pairs = []
    for d in sorted(r.reveals):
        if d == decider:
            continue
        digest = envelope_digest(b"what we sent") if d == ME else r.reveal_digest(d)
        assert digest is not None
        pairs.append((d, digest))
    return pairs


def test_an_honest_decision_over_our_reveals_differs_nowhere() -> None:
    r = round_with(list(range(8)))
    for decider in map(DroneId, range(1, 8)):
        assert r.seen_differently(pack_seen(honest_seen(r, decider)), decider, ME) == []


def test_a_changed_digest_is_named_even_for_the_decider_itself() -> None:
    r = round_with(list(range(8)))
    seen = honest_seen(r, DroneId(3))
    seen[4] = (seen[4][0], b"\x00" * 8)
    changed = seen[4][0]
    assert r.seen_differently(pack_seen(seen), DroneId(3), ME) == [changed]
    own = sorted([*seen, (DroneId(3), b"\x01" * 8)])
    assert r.seen_differently(pack_seen(own), DroneId(3), ME) == [DroneId(3), changed]


@given(
    held=st.sets(st.integers(0, 20), min_size=1),
    listed=st.lists(
        st.tuples(st.integers(0, 24), st.booleans()), unique_by=lambda e: e[0], max_size=25
    ),
    decider=st.integers(1, 24),
    cached_first=st.booleans(),
)
def test_the_fast_path_agrees_with_the_definition(
    held: set[int], listed: list[tuple[int, bool]], decider: int, cached_first: bool
) -> None:
    r = round_with(sorted(held | {ME}))
    if cached_first:  # a reference built before the last reveal came in must not linger
        r.seen_differently(b"", DroneId(decider), ME)
        r.reveals[DroneId(21)] = ((0.0, 0.0, 0.0), b"late")
    seen = []
    for d, keep in listed:
        digest = r.reveal_digest(DroneId(d)) if keep else None
        seen.append((DroneId(d), digest or envelope_digest(b"other %d" % d)))
    got = r.seen_differently(pack_seen(seen), DroneId(decider), ME)
    assert got == definition(r, seen)


def refused(got: Reason | None, documented: str) -> bool:
    """A refusal is a Reason whose string (in logs, summaries, docs) is `documented`."""
    return isinstance(got, Reason) and got == documented


def test_each_refusal_is_a_reason_with_its_documented_string() -> None:
    r = Round(0, 0, 0.0)
    h = Header("m", 0, 0, DroneId(1))
    pos, nonce = (1.0, 2.0, 3.0), b"\x01" * 16
    assert refused(r.add_reveal(Reveal(h, pos, nonce), b"e", True), "uncommitted_reveal")
    assert r.add_commit(DroneId(1), commitment_digest(h, pos, nonce)) is None
    wrong = Reveal(h, (9.0, 9.0, 9.0), nonce)
    assert refused(r.add_reveal(wrong, b"e", True), "reveal_mismatch")
    assert r.add_reveal(Reveal(h, pos, nonce), b"e", True) is None
    r.freeze(1.0)
    assert refused(r.add_commit(DroneId(2), b"\x00" * 32), "late_commit")
    plain = Round(0, 0, 0.0, frozen_at=1.0)
    assert refused(plain.add_reveal(Reveal(h, pos, b""), b"e", False), "late_reveal")
