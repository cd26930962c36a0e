"""Bus frames: an envelope plus one MAC tag per drone, checked instead of the signature."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmd.codec import Decoder, encode, frame, unframe
from swarmd.codec_fields import Reason
from swarmd.core.messages import DroneId
from swarmd.crypto import MAC_BYTES, PairwiseMacs
from swarmd.errors import MissionError, PeerMisbehaved
from tests.unit.swarmd.codec_cases import MISSION, OUTSIDER, SIGNERS, N, decoder, reveal

KEYS = [s.public_hex for s in SIGNERS[:N]]
MACS = [PairwiseMacs(SIGNERS[i], KEYS, i, MISSION) for i in range(N)]
SENDER, RECEIVER = 1, 5


def sent(sender: int = SENDER) -> tuple[bytes, bytes]:
    """A Reveal from `sender`: its envelope, and the frame that goes on the bus."""
    envelope = encode(reveal(sender=sender), SIGNERS[sender])
    return envelope, frame(envelope, MACS[sender])


def rejection(dec: Decoder, raw: bytes, receiver: int = RECEIVER) -> PeerMisbehaved:
    with pytest.raises(PeerMisbehaved) as caught:
        dec.decode_frame(raw, MACS[receiver])
    return caught.value


def test_every_receiver_opens_the_frame_to_the_same_envelope() -> None:
    envelope, raw = sent()
    assert len(raw) == len(envelope) + MAC_BYTES * N
    dec = decoder()
    for receiver in range(N):
        message, inner = dec.decode_frame(raw, MACS[receiver])
        assert message == reveal(sender=SENDER) and inner == envelope
    assert unframe(raw, N) == envelope


def test_pairwise_keys_are_symmetric_and_distinct() -> None:
    data = b"some envelope"
    tags = [m.tags(data) for m in MACS]
    for i in range(N):
        for j in range(N):
            mine = tags[i][MAC_BYTES * j : MAC_BYTES * (j + 1)]
            assert MACS[j].check(data, i, mine)  # what i made for j, j accepts as from i
    assert len({tags[0][MAC_BYTES * j : MAC_BYTES * (j + 1)] for j in range(N)}) == N


def test_a_tag_made_for_someone_else_is_refused() -> None:
    _, raw = sent()
    tags = raw[-MAC_BYTES * N :]
    body = raw[: -MAC_BYTES * N]
    theirs = tags[MAC_BYTES * 2 : MAC_BYTES * 3]  # drone 2's tag, copied into our slot
    swapped = bytearray(tags)
    swapped[MAC_BYTES * RECEIVER : MAC_BYTES * (RECEIVER + 1)] = theirs
    err = rejection(decoder(), body + bytes(swapped))
    assert err.reason == Reason.BAD_MAC and err.sender is None


def test_a_valid_envelope_reframed_by_another_drone_is_refused() -> None:
    # Drone 4 replays drone 1's signed envelope under its own tags: a signature alone
    # no longer gets another drone's words in.
    envelope, _ = sent()
    err = rejection(decoder(), frame(envelope, MACS[4]))
    assert err.reason == Reason.BAD_MAC and err.sender is None


def test_an_outsider_cannot_make_tags() -> None:
    envelope, _ = sent()
    outsider = PairwiseMacs(OUTSIDER, KEYS, SENDER, MISSION)  # claims drone 1's slot
    assert rejection(decoder(), frame(envelope, outsider)).reason == Reason.BAD_MAC


def test_tags_are_bound_to_the_mission() -> None:
    envelope, _ = sent()
    other = PairwiseMacs(SIGNERS[SENDER], KEYS, SENDER, MISSION + "-other")
    assert rejection(decoder(), frame(envelope, other)).reason == Reason.BAD_MAC


def test_the_envelope_checks_still_run_before_the_tag() -> None:
    envelope, raw = sent()
    tags = raw[len(envelope) :]
    assert rejection(decoder(), b"\xc1" + tags).reason == Reason.MALFORMED
    assert rejection(decoder(), raw[: MAC_BYTES * N]).reason == Reason.MALFORMED  # too short
    assert rejection(decoder(), b"").reason == Reason.MALFORMED
    with pytest.raises(ValueError, match="longer than"):
        unframe(raw[: MAC_BYTES * N], N)


def test_a_frame_for_another_roster_size_is_refused() -> None:
    _, raw = sent()
    bigger = [s.public_hex for s in SIGNERS[: N + 1]]
    dec = Decoder(MISSION, 3, bigger, commit_reveal=True)
    # Our MAC table is for N drones; this decoder expects N + 1 tags.
    assert rejection(dec, raw).reason == Reason.MALFORMED


@given(st.integers(min_value=0, max_value=10_000), st.integers(min_value=1, max_value=255))
def test_any_flipped_byte_is_refused(position: int, flip: int) -> None:
    _, raw = sent()
    i = position % len(raw)
    mine = range(len(raw) - MAC_BYTES * (N - RECEIVER), len(raw) - MAC_BYTES * (N - RECEIVER - 1))
    if len(raw) - MAC_BYTES * N <= i and i not in mine:
        return  # another drone's tag: not ours to check
    damaged = bytearray(raw)
    damaged[i] ^= flip
    with pytest.raises(PeerMisbehaved):
        decoder().decode_frame(bytes(damaged), MACS[RECEIVER])


def test_a_key_that_is_not_a_curve_point_is_a_mission_error() -> None:
    bad = list(KEYS)
    bad[3] = "00" * 31 + "80"  # not an encoding of any Ed25519 point
    with pytest.raises(MissionError, match="drone 3"):
        PairwiseMacs(SIGNERS[0], bad, 0, MISSION)


def test_the_check_refuses_ids_outside_the_roster() -> None:
    assert not MACS[0].check(b"x", N, bytes(MAC_BYTES))
    assert not MACS[0].check(b"x", -1, bytes(MAC_BYTES))
    assert DroneId(RECEIVER) == MACS[RECEIVER].me
