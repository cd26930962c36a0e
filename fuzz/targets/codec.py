"""The frame decoder (`swarmd.codec`): envelopes, MAC frames and the Evidence they quote.

The first byte of an input picks how the rest reaches the decoder:

- 0: `Decoder.decode` of the bytes as an envelope (signature checked; what a
  quoted envelope goes through);
- 1: `Decoder.decode_frame` of the bytes as a bus frame (what an outsider's bytes
  on a protocol key go through);
- 2: the next byte names a drone, and the rest is an envelope that the harness
  tags with that drone's MACs before `decode_frame`, so mutated headers and bodies
  get past the tag to the schema checks (an insider's frames);
- 3: `unframe` (an observer's path), then `decode`.

A decoded Evidence is then opened as a drone does: every quoted envelope decoded
(`swarmd.intake`), and `open_notice` / `open_proof` / `verify_equivocation`. The only
errors allowed are `PeerMisbehaved` (a codec rejection reason) and, from `unframe`,
its documented ValueError. Beyond crashes the harness asserts what the codec's
docstring promises: an accepted envelope is canonical, so re-encoding its message
gives back its bytes (all of them when its signature verified, all but the signature
when only the tag did).
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from fuzz.common import (
    DRONES,
    MISSION_ID,
    PARSED,
    FuzzMission,
    Harness,
    expect,
    plan_fixed_mission,
)
from swarmd import codec
from swarmd.codec import Decoder
from swarmd.core.messages import (
    FROZEN_DIGEST_BYTES,
    Abstain,
    Ask,
    Commit,
    Decide,
    DroneId,
    Evidence,
    Header,
    Message,
    Reveal,
    Withdraw,
    id_bitmap,
    pack_seen,
)
from swarmd.crypto import SIGNATURE_BYTES, PairwiseMacs, Signer
from swarmd.errors import PeerMisbehaved

RECEIVER = 0
ACCUSED = 3


class _Codec:
    def __init__(self, mission: FuzzMission) -> None:
        m = mission.manifest
        self.signers = mission.signers
        self.decoder = Decoder.from_manifest(m)
        self.macs = [
            PairwiseMacs(s, m.drone_keys, i, m.mission_id) for i, s in enumerate(self.signers)
        ]

    def one_input(self, data: bytes) -> str:
        if not data:
            return "empty"
        mode, rest = data[0] % 4, data[1:]
        try:
            if mode == 0:
                message, envelope, exact = self.decoder.decode(rest), rest, True
            elif mode == 1:
                message, envelope = self.decoder.decode_frame(rest, self.macs[RECEIVER])
                exact = False
            elif mode == 2:
                message, envelope, exact = self._insider(rest), rest[1:], False
            else:
                try:
                    envelope = codec.unframe(rest, self.decoder.roster)
                except ValueError:
                    return "too_short"
                message, exact = self.decoder.decode(envelope), True
        except PeerMisbehaved as err:
            return str(err.reason)
        self._check_canonical(message, envelope, exact=exact)
        if isinstance(message, Evidence):
            self._open(message)
        return PARSED

    def _insider(self, rest: bytes) -> Message:
        if not rest:
            raise PeerMisbehaved(None, codec.Reason.MALFORMED)
        sender, envelope = rest[0] % DRONES, rest[1:]
        frame = codec.frame(envelope, self.macs[sender])
        message, _ = self.decoder.decode_frame(frame, self.macs[RECEIVER])
        return message

    def _check_canonical(self, message: Message, envelope: bytes, *, exact: bool) -> None:
        again = codec.encode(message, self.signers[message.header.sender])
        same = (
            again == envelope if exact else again[:-SIGNATURE_BYTES] == envelope[:-SIGNATURE_BYTES]
        )
        expect(same, f"accepted a non-canonical envelope: {envelope.hex()} != {again.hex()}")

    def _open(self, evidence: Evidence) -> None:
        for inner in evidence.envelopes:
            with contextlib.suppress(PeerMisbehaved):
                self.decoder.decode(inner)
        opener = {1: codec.open_notice, 2: codec.open_proof}.get(len(evidence.envelopes))
        if opener is not None:
            with contextlib.suppress(PeerMisbehaved):
                opener(evidence, self.decoder)
        codec.verify_equivocation(evidence, self.decoder)


def sample_messages(dim: int, sender: int = 1) -> list[Message]:
    """One real message of every kind, as a drone of the fuzz mission would send it."""
    h = Header(MISSION_ID, 1, 0, DroneId(sender))
    ids = [DroneId(i) for i in range(DRONES)]
    pos = (12.5, -3.25, 100.0)[:dim]
    return [
        Commit(h, bytes(range(32))),
        Reveal(h, pos, bytes(range(16))),
        Withdraw(h, "no GNSS fix"),
        Decide(h, pos, tuple(ids[:4]), (ids[4],), pack_seen((i, bytes([i]) * 8) for i in ids[:4])),
        Abstain(h, "ambiguous: two spheres reach T"),
        Reveal(h, pos, bytes(16), id_bitmap(ids[:4]), bytes(range(FROZEN_DIGEST_BYTES))),
        Ask(h, (ids[2], ids[3]), (ids[4],)),
    ]


def _evidence(signers: tuple[Signer, ...], dim: int) -> list[Message]:
    accused = DroneId(ACCUSED)
    h = Header(MISSION_ID, 1, 0, accused)
    first = codec.encode(Reveal(h, (1.0, 2.0, 3.0)[:dim], bytes(16)), signers[ACCUSED])
    second = codec.encode(Reveal(h, (1.5, 2.0, 3.0)[:dim], bytes(16)), signers[ACCUSED])
    by = Header(MISSION_ID, 1, 0, DroneId(1))
    return [Evidence(by, accused, (first,)), Evidence(by, accused, (first, second))]


def seeds(mission: FuzzMission) -> tuple[bytes, ...]:
    signers, dim = mission.signers, mission.manifest.dim
    messages = [*sample_messages(dim), *_evidence(signers, dim)]
    out: list[bytes] = []
    for message in messages:
        sender = message.header.sender
        envelope = codec.encode(message, signers[sender])
        frame = codec.frame(
            envelope, PairwiseMacs(signers[sender], mission.manifest.drone_keys, sender, MISSION_ID)
        )
        out += [b"\x00" + envelope, b"\x01" + frame, b"\x02" + bytes([sender]) + envelope]
        out.append(b"\x03" + frame)
    return tuple(out)


def build(workdir: Path, target: str = "codec") -> Harness:
    mission = plan_fixed_mission(workdir / "mission")
    return Harness(_Codec(mission).one_input, seeds(mission))
