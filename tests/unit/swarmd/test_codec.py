"""The wire codec: every message round-trips; encode and Decoder refuse what cannot be carried."""

from __future__ import annotations

import json
import runpy
from dataclasses import replace
from pathlib import Path
from typing import cast

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmd.codec import (
    MAX_COORD_M,
    MAX_COUNTER,
    MAX_DRONES,
    MAX_ENVELOPE_BYTES,
    MAX_MESSAGE_BYTES,
    Decoder,
    Reason,
    encode,
    verify_equivocation,
)
from swarmd.core.messages import (
    Commit,
    Decide,
    DroneId,
    Evidence,
    Header,
    Message,
    Reveal,
    Withdraw,
    pack_seen,
)
from swarmd.errors import MissionError
from swarmd.mission import MANIFEST_FORMAT, Manifest, Origin, StepPublic, Timing
from tests.unit.swarmd.codec_cases import (
    ACCUSED,
    KINDS,
    MISSION,
    OUTSIDER,
    SIGNERS,
    N,
    decoder,
    header,
    rejection,
    reveal,
    sample,
)

# --- round trips --------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kind", KINDS)
def test_every_message_round_trips(kind: str, dim: int) -> None:
    message = sample(kind, dim)
    raw = encode(message, SIGNERS[1])
    assert decoder(dim).decode(raw) == message
    assert encode(message, SIGNERS[1]) == raw  # deterministic: a resend is the same bytes


def test_decoded_fields_have_their_wire_types() -> None:
    decide = decoder().decode(encode(sample("decide"), SIGNERS[1]))
    assert isinstance(decide, Decide)
    assert all(type(x) is float for x in decide.waypoint_enu_m)
    assert all(type(i) is int for i in decide.inliers + decide.outliers)
    assert type(decide.seen) is bytes


def test_plain_mode_reveal_has_an_empty_nonce() -> None:
    plain = replace(reveal(), nonce=b"")
    assert decoder(commit_reveal=False).decode(encode(plain, SIGNERS[1])) == plain
    assert rejection(encode(plain, SIGNERS[1])).reason == Reason.BAD_FIELD
    assert (
        rejection(encode(reveal(), SIGNERS[1]), decoder(commit_reveal=False)).reason == "bad_field"
    )


def test_numpy_scalars_encode_as_plain_numbers() -> None:
    h = Header(MISSION, cast(int, np.int64(4)), 0, cast(DroneId, np.int64(1)))
    message = Reveal(h, tuple(np.array([1.5, 2.0, 3.0])), bytearray(16))  # type: ignore[arg-type]
    assert decoder().decode(encode(message, SIGNERS[1])) == message


def test_extreme_but_legal_values_round_trip() -> None:
    edge = Reveal(header(N - 1, MAX_COUNTER, MAX_COUNTER), (MAX_COORD_M, -MAX_COORD_M, -0.0), b"")
    raw = encode(replace(edge, nonce=bytes(16)), SIGNERS[N - 1])
    assert decoder().decode(raw) == replace(edge, nonce=bytes(16))
    empty = Decide(header(), (0.0, 0.0, 0.0), (), (), b"")
    assert decoder().decode(encode(empty, SIGNERS[1])) == empty


def _largest_decide(signer_id: int = MAX_DRONES - 1) -> tuple[Decide, bytes]:
    ids = [DroneId(i) for i in range(MAX_DRONES)]
    h = Header("m" * 64, MAX_COUNTER, MAX_COUNTER, DroneId(signer_id))
    seen = pack_seen((i, b"\xff" * 8) for i in ids)
    decide = Decide(h, (-MAX_COORD_M,) * 3, tuple(ids[:128]), tuple(ids[128:]), seen)
    return decide, encode(decide, SIGNERS[signer_id])


def test_size_caps_fit_a_256_drone_decide_and_evidence_of_two() -> None:
    keys = [s.public_hex for s in SIGNERS]
    big = Decoder("m" * 64, 3, keys, commit_reveal=True)
    decide, raw = _largest_decide()
    assert len(raw) == 2751 <= MAX_MESSAGE_BYTES
    assert big.decode(raw) == decide
    twin = encode(replace(decide, inliers=decide.inliers[1:]), SIGNERS[MAX_DRONES - 1])
    evidence = Evidence(
        replace(decide.header, sender=DroneId(0)), decide.header.sender, (raw, twin)
    )
    assert len(encode(evidence, SIGNERS[0])) <= MAX_ENVELOPE_BYTES
    assert verify_equivocation(evidence, big)
    full = replace(evidence, envelopes=(b"a" * MAX_MESSAGE_BYTES, b"b" * MAX_MESSAGE_BYTES))
    full_raw = encode(full, SIGNERS[0])
    assert len(full_raw) == 8352 <= MAX_ENVELOPE_BYTES
    assert big.decode(full_raw) == full


finite = st.floats(-MAX_COORD_M, MAX_COORD_M, allow_nan=False)


@given(st.lists(finite, min_size=2, max_size=3), st.integers(0, MAX_COUNTER), st.data())
def test_any_legal_reveal_and_decide_round_trip(
    pos: list[float], step: int, data: st.DataObject
) -> None:
    dim = len(pos)
    message = Reveal(header(2, step), tuple(pos), bytes(16))
    assert decoder(dim).decode(encode(message, SIGNERS[2])) == message
    ids = data.draw(st.permutations(range(N)))
    cut = data.draw(st.integers(0, N))
    seen = pack_seen((DroneId(i), data.draw(st.binary(min_size=8, max_size=8))) for i in ids[:cut])
    inliers, outliers = tuple(map(DroneId, ids[:cut])), tuple(map(DroneId, ids[cut:]))
    decide = Decide(header(2, step), tuple(pos), inliers, outliers, seen)
    assert decoder(dim).decode(encode(decide, SIGNERS[2])) == decide


def test_decoder_from_manifest() -> None:
    manifest = Manifest(
        MANIFEST_FORMAT, MISSION, N, 2, (0.0, 0.0), Origin(0.0, 0.0, 0.0), 2.0, 6.0, 1.0, 2,
        "fixed", 1, 4, 0, False, Timing(), (StepPublic((1.0, 0.0), 2),),
        tuple(s.public_hex for s in SIGNERS[:N]), OUTSIDER.public_hex,
    )  # fmt: skip
    dec = Decoder.from_manifest(manifest)
    assert (dec.mission_id, dec.dim, dec.roster) == (MISSION, 2, N)
    plain = Reveal(header(), (1.0, 2.0), b"")
    assert dec.decode(encode(plain, SIGNERS[1])) == plain


@pytest.mark.parametrize(
    "mission, dim, n",
    [("m" * 65, 3, N), ("bad\nid", 3, N), (MISSION, 4, N), (MISSION, 3, 0), (MISSION, 3, 257)],
)
def test_decoder_refuses_a_mission_the_format_cannot_carry(mission: str, dim: int, n: int) -> None:
    keys = [s.public_hex for s in [*SIGNERS, OUTSIDER][:n]]
    with pytest.raises(MissionError):
        Decoder(mission, dim, keys, commit_reveal=True)


@pytest.mark.parametrize(
    "message",
    [
        replace(reveal(), pos_enu_m=(float("nan"), 0.0, 0.0)),
        replace(reveal(), pos_enu_m=(2 * MAX_COORD_M, 0.0)),
        replace(reveal(), nonce=bytes(5)),
        Commit(header(), bytes(31)),
        Commit(header(step=-1), bytes(32)),
        Commit(header(sender=MAX_DRONES), bytes(32)),
        Commit(Header("m" * 65, 0, 0, DroneId(0)), bytes(32)),
        Withdraw(header(), "x" * 65),
        Decide(header(), (0.0, 0.0), (DroneId(1), DroneId(1)), (), b""),
        Evidence(header(), ACCUSED, ()),
    ],
)
def test_encode_refuses_what_no_decoder_accepts(message: Message) -> None:
    with pytest.raises(ValueError, match="cannot encode"):
        encode(message, SIGNERS[1])


def test_benchmark_prints_its_figures(capsys: pytest.CaptureFixture[str]) -> None:
    # Loaded by path: `benchmarks/` need not be a package for the script to be checked.
    script = Path(__file__).resolve().parents[3] / "benchmarks" / "codec.py"
    assert runpy.run_path(str(script))["main"](["--drones", "11", "--repeat", "1"]) == 0
    figures = json.loads(capsys.readouterr().out)["messages"]
    assert set(figures) == {"reveal", "decide"}
    assert all(f["bytes"] > 0 and f["decode_verify_us"] > 0 for f in figures.values())


def test_encode_refuses_a_float_where_an_int_belongs() -> None:
    with pytest.raises(TypeError):
        encode(Commit(Header(MISSION, 4.0, 0, DroneId(1)), bytes(32)), SIGNERS[1])  # type: ignore[arg-type]
