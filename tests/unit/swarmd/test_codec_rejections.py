"""The decoder's rejections: one test per field and per reason.

Before the signature holds, nothing is attributed (`sender is None`); after, the sender is.
"""

from __future__ import annotations

from typing import cast

import msgpack
import pytest

from swarmd.codec import (
    MAX_COUNTER,
    MAX_ENVELOPE_BYTES,
    MAX_MESSAGE_BYTES,
    Reason,
)
from tests.unit.swarmd.codec_cases import (
    MISSION,
    OUTSIDER,
    SIGNERS,
    STEP_AT,
    VALID,
    N,
    decoder,
    items_of,
    rejection,
    reveal,
    sample,
    sign_items,
)

# --- rejections before the signature is checked: never attributed -------------------------


def test_cap_is_checked_before_unpacking() -> None:
    assert rejection(b"\xc1" * (MAX_ENVELOPE_BYTES + 1)).reason == Reason.OVERSIZED
    assert rejection(b"\xc1" * MAX_ENVELOPE_BYTES).reason == Reason.MALFORMED


def test_a_non_evidence_envelope_over_the_inner_cap_is_oversized() -> None:
    items = items_of(sample("commit"))
    items[6] = {"h": bytes(MAX_MESSAGE_BYTES)}
    assert rejection(sign_items(items)).reason == Reason.OVERSIZED


@pytest.mark.parametrize(
    "raw",
    [
        b"", b"\xc1", VALID[:1], VALID[: len(VALID) // 2], VALID[:-1], VALID + b"\x00",
        msgpack.packb({"v": 1}), msgpack.packb(1), msgpack.packb([]),
        msgpack.packb(items_of(reveal())),  # seven items: no signature
        VALID[:-1] + b"\xd4\x01\x00" + VALID[-1:],  # ext type
        sign_items([*items_of(reveal())[:6], {"p": msgpack.ExtType(1, b"")}]),  # ext, signed
        b"\x91" * 2000 + b"\xc0",  # nesting deeper than msgpack's stack
        b"\x98\x01\xa2\xff\xfe" + VALID[STEP_AT:],  # invalid UTF-8
        b"\x98\x01" + msgpack.packb("m" * 65) + VALID[STEP_AT:],  # string over the cap
        VALID[:STEP_AT] + b"\x04\x00\x02\x01\x81\x01\x01" + VALID[-66:],  # int map key
        msgpack.packb([1, *range(300)]),  # array over the cap
        msgpack.packb([1, {str(i): i for i in range(9)}]),  # map over the cap
    ],
)  # fmt: skip
def test_malformed_bytes(raw: bytes) -> None:
    error = rejection(raw)
    assert (error.sender, error.reason) == (None, Reason.MALFORMED)


def test_zero_length_ext_is_malformed() -> None:
    # max_ext_len=0 alone would let this through as ExtType(1, b"").
    assert rejection(b"\x92\x01\xc7\x00\x01").reason == Reason.MALFORMED


HEADER_CASES = [
    (0, 2, Reason.BAD_VERSION), (0, 0, Reason.BAD_VERSION), (0, True, Reason.BAD_VERSION),
    (0, 1.0, Reason.BAD_VERSION), (0, "1", Reason.BAD_VERSION),
    (1, "other-mission", Reason.WRONG_MISSION), (1, MISSION.encode(), Reason.WRONG_TYPE),
    (1, 7, Reason.WRONG_TYPE), (1, "bad\x00id", Reason.BAD_FIELD),
    (2, True, Reason.WRONG_TYPE), (2, 4.0, Reason.WRONG_TYPE), (2, None, Reason.WRONG_TYPE),
    (2, -1, Reason.BAD_FIELD), (2, MAX_COUNTER + 1, Reason.BAD_FIELD),
    (3, False, Reason.WRONG_TYPE), (3, -1, Reason.BAD_FIELD), (3, 2**63, Reason.BAD_FIELD),
    (4, True, Reason.WRONG_TYPE), (4, "reveal", Reason.WRONG_TYPE),
    (4, 0, Reason.UNKNOWN_PHASE), (4, 8, Reason.UNKNOWN_PHASE),
    (5, True, Reason.WRONG_TYPE), (5, 1.0, Reason.WRONG_TYPE), (5, N, Reason.UNKNOWN_SENDER),
    (5, -1, Reason.UNKNOWN_SENDER), (5, 255, Reason.UNKNOWN_SENDER),
    (6, [], Reason.WRONG_TYPE), (6, None, Reason.WRONG_TYPE),
]  # fmt: skip


@pytest.mark.parametrize("index, value, reason", HEADER_CASES)
def test_each_header_field_is_checked(index: int, value: object, reason: Reason) -> None:
    items = items_of(reveal())
    items[index] = value
    error = rejection(sign_items(items))
    assert (error.sender, error.reason) == (None, reason)


def test_version_is_checked_before_the_layout() -> None:
    assert rejection(msgpack.packb([2, "a future layout"])).reason == Reason.BAD_VERSION
    assert rejection(msgpack.packb([1, "too short"])).reason == Reason.MALFORMED


@pytest.mark.parametrize("signature", ["x" * 64, bytes(63), bytes(65)])
def test_signature_field_shape(signature: object) -> None:
    raw = msgpack.packb([*items_of(reveal()), signature], use_bin_type=True)
    assert rejection(raw).reason in (Reason.WRONG_TYPE, Reason.BAD_FIELD)
    assert rejection(raw).sender is None


def _non_canonical() -> list[bytes]:
    items = items_of(reveal())
    wide_step = VALID[:STEP_AT] + b"\xcc\x04" + VALID[STEP_AT + 1 :]
    str8 = b"\x98\x01\xd9" + bytes([len(MISSION)]) + VALID[3:]
    bin16_sig = VALID[:-66] + b"\xc5\x00\x40" + VALID[-64:]
    twice = b"\x81\xa1h\xc4\x20" + bytes(32)
    duplicate_key = VALID[:STEP_AT] + b"\x04\x00\x01\x01" + b"\x82" + twice[1:] * 2 + VALID[-66:]
    return [wide_step, str8, bin16_sig, duplicate_key, sign_items(items, use_single_float=True)]


@pytest.mark.parametrize("raw", _non_canonical())
def test_non_canonical_encodings(raw: bytes) -> None:
    assert msgpack.unpackb(raw)[0] == 1  # valid msgpack, but not what `encode` writes
    error = rejection(raw)
    assert (error.sender, error.reason) == (None, Reason.NON_CANONICAL)


def _forged() -> list[bytes]:
    flipped = VALID[:-1] + bytes([VALID[-1] ^ 1])
    items = items_of(reveal())
    moved = items_of(reveal(step=5))
    other_step = msgpack.packb([*items, sign_items(moved)[-64:]], use_bin_type=True)
    tampered = VALID.replace(msgpack.packb(12.5), msgpack.packb(12.75))
    return [
        flipped,
        sign_items(items, SIGNERS[2]),
        sign_items(items, OUTSIDER),
        other_step,
        tampered,
    ]


@pytest.mark.parametrize("raw", _forged())
def test_forged_or_tampered_signatures(raw: bytes) -> None:
    error = rejection(raw)
    assert (error.sender, error.reason) == (None, Reason.BAD_SIGNATURE)


def test_another_missions_message_is_rejected_even_when_signed() -> None:
    items = items_of(reveal())
    items[1] = "another-mission"
    assert rejection(sign_items(items)).reason == Reason.WRONG_MISSION


def test_a_two_dimensional_decoder_rejects_three_dimensions() -> None:
    assert rejection(VALID, decoder(dim=2)).reason == Reason.WRONG_DIMENSION


# --- rejections after the signature holds: attributed to the sender -----------------------

DROP = object()  # a body change that removes the key
NAN, INF = float("nan"), float("inf")

BODY_CASES = [
    ("commit", {"h": "x" * 32}, Reason.WRONG_TYPE),
    ("commit", {"h": bytes(31)}, Reason.BAD_FIELD),
    ("commit", {"h": bytes(33)}, Reason.BAD_FIELD),
    ("commit", {"h": DROP}, Reason.BAD_KEYS),
    ("commit", {"x": 1}, Reason.BAD_KEYS),
    ("reveal", {"p": [1.0, 2.0, 3.0, 4.0]}, Reason.WRONG_DIMENSION),
    ("reveal", {"p": [1.0, 2.0]}, Reason.WRONG_DIMENSION),
    ("reveal", {"p": []}, Reason.WRONG_DIMENSION),
    ("reveal", {"p": [1.0, 2.0, 3]}, Reason.WRONG_TYPE),
    ("reveal", {"p": [1.0, 2.0, True]}, Reason.WRONG_TYPE),
    ("reveal", {"p": {"e": 1.0}}, Reason.WRONG_TYPE),
    ("reveal", {"p": 1.0}, Reason.WRONG_TYPE),
    ("reveal", {"p": [NAN, 0.0, 0.0]}, Reason.NON_FINITE),
    ("reveal", {"p": [0.0, INF, 0.0]}, Reason.NON_FINITE),
    ("reveal", {"p": [0.0, 0.0, -INF]}, Reason.NON_FINITE),
    ("reveal", {"p": [0.0, 0.0, 1e8]}, Reason.BAD_FIELD),
    ("reveal", {"n": bytes(15)}, Reason.BAD_FIELD),
    ("reveal", {"n": bytes(17)}, Reason.BAD_FIELD),
    ("reveal", {"n": b""}, Reason.BAD_FIELD),
    ("reveal", {"n": "x" * 16}, Reason.WRONG_TYPE),
    ("reveal", {"n": DROP}, Reason.BAD_KEYS),
    ("reveal", {"z": b""}, Reason.BAD_KEYS),
    ("withdraw", {"r": b"no fix"}, Reason.WRONG_TYPE),
    ("withdraw", {"r": 5}, Reason.WRONG_TYPE),
    ("withdraw", {"r": "a\nb"}, Reason.BAD_FIELD),
    ("withdraw", {"r": DROP}, Reason.BAD_KEYS),
    ("abstain", {"r": ["x"]}, Reason.WRONG_TYPE),
    ("abstain", {"r": "\x1b[31m"}, Reason.BAD_FIELD),
    ("decide", {"q": [1.0, 2.0]}, Reason.WRONG_DIMENSION),
    ("decide", {"q": [NAN, 0.0, 0.0]}, Reason.NON_FINITE),
    ("decide", {"q": [None, 0.0, 0.0]}, Reason.WRONG_TYPE),
    ("decide", {"i": 1}, Reason.WRONG_TYPE),
    ("decide", {"i": [1]}, Reason.WRONG_TYPE),  # id lists are bin, one byte per id
    ("decide", {"i": bytes([N])}, Reason.BAD_FIELD),
    ("decide", {"i": bytes([0, 0])}, Reason.BAD_FIELD),
    ("decide", {"o": bytes([6, 6])}, Reason.BAD_FIELD),
    ("decide", {"o": bytes([0])}, Reason.BAD_FIELD),  # also an inlier
    ("decide", {"o": "\x06"}, Reason.WRONG_TYPE),
    ("decide", {"s": [bytes(9)]}, Reason.WRONG_TYPE),
    ("decide", {"s": "x" * 9}, Reason.WRONG_TYPE),
    ("decide", {"s": bytes(10)}, Reason.BAD_FIELD),  # not whole (id, digest) entries
    ("decide", {"s": bytes(17)}, Reason.BAD_FIELD),
    ("decide", {"s": (bytes([1]) + bytes(8)) * 2}, Reason.BAD_FIELD),
    ("decide", {"s": bytes([N]) + bytes(8)}, Reason.BAD_FIELD),
    ("decide", {"s": DROP}, Reason.BAD_KEYS),
    ("evidence", {"a": True}, Reason.WRONG_TYPE),
    ("evidence", {"a": N}, Reason.BAD_FIELD),
    ("evidence", {"e": []}, Reason.BAD_FIELD),
    ("evidence", {"e": [b"a", b"b", b"c"]}, Reason.BAD_FIELD),
    ("evidence", {"e": ["x"]}, Reason.WRONG_TYPE),
    ("evidence", {"e": [b""]}, Reason.BAD_FIELD),
    ("evidence", {"e": [VALID, VALID]}, Reason.BAD_FIELD),
    ("evidence", {"e": VALID}, Reason.WRONG_TYPE),
    ("evidence", {"a": DROP, "e": DROP}, Reason.BAD_KEYS),
]


@pytest.mark.parametrize("kind, changes, reason", BODY_CASES)
def test_each_body_field_is_checked(kind: str, changes: dict[str, object], reason: Reason) -> None:
    items = items_of(sample(kind))
    body = cast(dict[str, object], items[6])
    for key, value in changes.items():
        if value is DROP:
            del body[key]
        else:
            body[key] = value
    error = rejection(sign_items(items))
    assert (error.sender, error.reason) == (1, reason)


def test_body_keys_must_be_in_schema_order() -> None:
    items = items_of(reveal())
    items[6] = dict(reversed(cast(dict[str, object], items[6]).items()))
    assert rejection(sign_items(items)).reason == Reason.BAD_KEYS


def test_a_body_for_another_phase_is_rejected() -> None:
    items = items_of(reveal())
    items[4] = 1  # Commit's phase with Reveal's body
    assert rejection(sign_items(items)).reason == Reason.BAD_KEYS
