"""Fuzzing: bytes off the network only ever give a Message or PeerMisbehaved."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from swarmd.codec import (
    Reason,
    encode,
    open_proof,
    verify_equivocation,
)
from swarmd.codec_fields import SCHEMAS
from swarmd.core.messages import (
    DroneId,
    Evidence,
    Message,
    MessageKind,
)
from swarmd.errors import PeerMisbehaved
from tests.unit.swarmd.codec_cases import (
    CONFLICTS,
    KINDS,
    MISSION,
    OUTSIDER,
    SIGNERS,
    N,
    decoder,
    header,
    sample,
    sign_items,
)

# --- fuzzing: bytes off the network only ever give a Message or PeerMisbehaved -------------

DECODER = decoder()
ENVELOPES = [encode(sample(kind), SIGNERS[1]) for kind in KINDS]
REASONS = set(Reason)


def decode_or_reject(raw: bytes) -> Message | None:
    try:
        message = DECODER.decode(raw)
    except PeerMisbehaved as err:
        assert err.reason in REASONS
        return None
    # Canonical: whatever is accepted is exactly what the sender's own encoder writes.
    assert encode(message, SIGNERS[message.header.sender]) == raw
    return message


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=1000))
def test_fuzz_arbitrary_bytes(raw: bytes) -> None:
    decode_or_reject(raw)


edits = st.lists(
    st.tuples(
        st.sampled_from(["flip", "set", "insert", "delete", "cut"]),
        st.integers(0, 2**20),
        st.integers(0, 255),
    ),
    min_size=1,
    max_size=4,
)


def _edit(raw: bytes, changes: list[tuple[str, int, int]]) -> bytes:
    buf = bytearray(raw)
    for op, where, byte in changes:
        i = where % (len(buf) + 1)
        if op == "insert":
            buf.insert(i, byte)
        elif op == "cut":
            del buf[i:]
        elif i < len(buf):
            if op == "delete":
                del buf[i]
            else:
                buf[i] = buf[i] ^ (1 << byte % 8) if op == "flip" else byte
    return bytes(buf)


@settings(max_examples=500, deadline=None)
@given(st.sampled_from(ENVELOPES), edits)
def test_fuzz_mutated_valid_envelopes(raw: bytes, changes: list[tuple[str, int, int]]) -> None:
    decode_or_reject(_edit(raw, changes))


wire_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)
    | st.floats()
    | st.text(max_size=8)
    | st.binary(max_size=40),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=2), inner, max_size=3)
    ),
    max_leaves=12,
)
ids = (
    st.lists(st.integers(0, N - 1), unique=True, max_size=N).map(bytes)
    | st.binary(max_size=N + 2)
    | st.lists(st.integers(-1, N))
)
vectors = st.lists(st.floats(-1e7, 1e7, allow_nan=False), min_size=3, max_size=3) | st.lists(
    st.floats() | st.integers(-2, 2), min_size=2, max_size=4
)
digests = st.binary(min_size=8, max_size=8) | st.binary(min_size=7, max_size=9)
plausible: dict[str, st.SearchStrategy[object]] = {
    "h": st.binary(min_size=32, max_size=32) | st.binary(min_size=31, max_size=33),
    "p": vectors,
    "n": st.binary(min_size=16, max_size=16) | st.sampled_from([b"", bytes(15)]),
    "r": st.text(max_size=20) | st.text(min_size=60, max_size=70),
    "q": vectors,
    "i": ids,
    "o": ids,
    "s": st.lists(st.tuples(st.integers(0, N), digests), max_size=8).map(
        lambda entries: b"".join(bytes([i]) + d for i, d in entries)
    )
    | st.binary(max_size=40),
    "a": st.integers(0, N - 1) | st.integers(-1, N) | st.booleans(),
    "e": st.lists(st.sampled_from(ENVELOPES) | st.binary(max_size=20), max_size=3),
    "c": st.binary(max_size=2),  # a Reveal's commit-set bitmap
    "x": st.sampled_from([b"", bytes(16)]) | st.binary(max_size=20),  # and its digest
    "d": ids,  # an Ask's decisions asked for
}
bodies = st.lists(st.sampled_from([*plausible, "x"]), unique=True, max_size=5).flatmap(
    lambda keys: st.fixed_dictionaries(
        {k: plausible.get(k, wire_values) | wire_values for k in keys}
    )
)


def shaped_body(phase: int) -> st.SearchStrategy[object]:
    """Bodies with exactly the phase's keys, so the checks behind the key check get fuzzed."""
    keys = SCHEMAS[MessageKind(phase)].keys if phase in set(MessageKind) else ()
    return st.fixed_dictionaries({k: plausible[k] for k in keys})


@settings(max_examples=1000, deadline=None)
@given(st.integers(0, 7), st.integers(-1, N), st.data())
def test_fuzz_validly_signed_garbage(phase: int, sender: int, data: st.DataObject) -> None:
    # Signed with the sender's real key, so the checks after the signature get fuzzed too.
    body = data.draw(shaped_body(phase) | bodies | wire_values)
    signer = SIGNERS[sender] if 0 <= sender < N else OUTSIDER
    decode_or_reject(sign_items([1, MISSION, 4, 0, phase, sender, body], signer))


PROOF_PARTS = [encode(m, SIGNERS[m.header.sender]) for pair in CONFLICTS for m in pair]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(PROOF_PARTS), min_size=2, max_size=2), edits, st.integers(0, N - 1))
def test_fuzz_evidence_helpers(
    parts: list[bytes], changes: list[tuple[str, int, int]], accused: int
) -> None:
    evidence = Evidence(header(), DroneId(accused), (parts[0], _edit(parts[1], changes)))
    holds = verify_equivocation(evidence, DECODER)
    try:
        open_proof(evidence, DECODER)
    except PeerMisbehaved as err:
        assert err.reason in REASONS and not holds
    else:
        assert holds
