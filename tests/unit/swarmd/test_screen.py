"""The screen on the bus's reader threads: by key, size and our MAC tag alone."""

from __future__ import annotations

import pytest

from swarmd.core.messages import DroneId, MessageKind
from swarmd.core.reasons import Reason
from swarmd.crypto import MAC_BYTES, PairwiseMacs, Signer
from swarmd.screen import OTHER, RF, Screen
from swarmd.transport import keys
from tests.unit.swarmd.test_intake import ME, PEER, commit, decide, mission, planned, sample


def make_screen() -> Screen:
    p = planned()
    signer = Signer.from_hex(p.clues[ME].private_key)
    return Screen(mission(), PairwiseMacs(signer, p.manifest.drone_keys, ME, mission()))


def test_a_peers_frame_goes_to_its_senders_queue() -> None:
    screen = make_screen()
    assert screen.screen(*sample(commit(1))) == str(int(PEER))
    assert screen.screen(*sample(decide(0, DroneId(3)))) == "3"


def test_rf_and_other_keys_share_one_queue_each() -> None:
    screen = make_screen()
    assert screen.screen(keys.gnss_emitter(mission(), "jam-1"), b"x") == RF
    assert screen.screen(keys.gnss_emitter(mission(), "jam-2"), b"y") == RF
    assert screen.screen(keys.adversary(mission(), "coalition"), b"z") == OTHER
    assert screen.screen(keys.gnss_emitter(mission(), "big"), bytes(20_000)) == Reason.OVERSIZED


@pytest.mark.parametrize(
    ("tail", "reason"),
    [
        ("0/commit/9", Reason.UNKNOWN_SENDER),  # the roster is 0..4
        ("0/commit/99999999", Reason.UNKNOWN_SENDER),
        ("0/commit/999999999999", Reason.MALFORMED),
        ("²/commit/1", Reason.MALFORMED),  # isdigit, but int() refuses it
        ("9" * 5000 + "/commit/1", Reason.MALFORMED),
        ("0/commit/-1", Reason.MALFORMED),
        ("0/commit/١", Reason.MALFORMED),  # a decimal digit, not an ASCII one
        ("0/gossip/1", Reason.UNKNOWN_PHASE),
        ("x/commit/1", Reason.MALFORMED),
        ("0/commit/1/extra", Reason.MALFORMED),
        ("0/commit", Reason.MALFORMED),
    ],
)
def test_a_key_that_names_no_roster_member_is_refused_before_anything(
    tail: str, reason: Reason
) -> None:
    _, frame = sample(commit(0))
    key = keys.all_messages(mission()).removesuffix("**") + tail
    assert make_screen().screen(key, frame) == reason


def test_a_frame_without_the_claimed_senders_tag_for_us_is_a_bad_mac() -> None:
    screen = make_screen()
    key, frame = sample(commit(1))
    tags = MAC_BYTES * screen.roster
    ours = bytearray(frame)
    ours[len(frame) - tags + MAC_BYTES * ME] ^= 1
    assert screen.screen(key, bytes(ours)) == Reason.BAD_MAC
    # Another drone's tag broken: ours still holds.
    theirs = bytearray(frame)
    theirs[-1] ^= 1
    assert screen.screen(key, bytes(theirs)) == str(int(PEER))
    # Filed under another roster member's key: its tag for us is not this one.
    other = keys.message(mission(), 1, MessageKind.COMMIT, DroneId(2))
    assert screen.screen(other, frame) == Reason.BAD_MAC


@pytest.mark.parametrize("payload", [b"", b"\xc1", bytes(40), bytes(5000), b"\x00" * 41])
def test_garbage_on_a_roster_key_is_refused_by_size_or_tag(payload: bytes) -> None:
    key = keys.message(mission(), 0, MessageKind.DECIDE, PEER)
    assert make_screen().screen(key, payload) in (Reason.MALFORMED, Reason.BAD_MAC)


def test_a_frame_larger_than_any_real_one_is_oversized() -> None:
    screen = make_screen()
    key = keys.message(mission(), 0, MessageKind.EVIDENCE, PEER)
    assert screen.screen(key, bytes(screen.max_frame_bytes + 1)) == Reason.OVERSIZED


def test_keys_that_int_would_refuse_are_no_protocol_or_token_keys() -> None:
    prefix = keys.all_messages(mission()).removesuffix("**")
    for step in ("²", "9" * 5000, "١"):
        assert keys.step_and_phase(mission(), f"{prefix}{step}/commit/1") is None
        assert keys.drone_of_alive_key(f"geoswarm/m/alive/{step}") is None
    assert keys.step_and_phase(mission(), f"{prefix}12/commit/1") == (12, "commit")
