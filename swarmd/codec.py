"""The wire format: every `Message` as a signed, versioned, size-capped msgpack envelope.

Theory of operation
-------------------
An envelope is one msgpack array::

    [version, mission_id, step, attempt, phase, sender, body, signature]

`signature` is the sender's Ed25519 signature over the msgpack encoding of the first seven
items, so it binds mission, step, attempt, phase, sender and body together: a message cannot
be replayed into another mission, step, attempt or phase, nor re-attributed. `body` is a map
with short fixed keys per phase (`codec_fields.SCHEMAS`); floats are float64, ids are ints,
bytes are bin.

`Decoder.decode` is strict and runs the cheap checks before the costly one, and looks at the
body only once the signature holds:

1. the raw length against the cap, before msgpack sees a byte;
2. msgpack with tight limits and no ext types;
3. the header: version first (so a later version may change everything after it), mission,
   counters, phase, roster membership, signature length;
4. canonical form: the bytes must be exactly what `encode` writes for these items. One
   message then has exactly one byte string, so a relay cannot re-encode an envelope into a
   different one (which would change its `envelope_digest` in `Decide.seen`), and two
   distinct valid envelopes are two distinct statements signed by the sender;
5. the signature, against the claimed sender's manifest key;
6. the body, against the phase's schema and the mission's dimension and roster.

Until step 5 passes the sender id is only a claim that anyone can forge, so rejections up to
there carry `sender=None`: blaming the claimed id would let an outsider get honest drones
struck. From step 6 on the sender has signed the bad body itself.

The codec knows no "current step": the protocol core rejects stale and future steps.

Frames: live traffic is authenticated by MACs, not signatures
--------------------------------------------------------------
On the bus every envelope travels as a *frame*: the envelope followed by one MAC_BYTES
tag per roster member, in drone-id order (`swarmd.crypto.PairwiseMacs`; PBFT's
authenticators). `Decoder.decode_frame` runs steps 1-4 above on the envelope, then
checks the one tag meant for us instead of the signature (about 2 µs against 60), then
step 6. The signature is still in every envelope and is verified (`decode`) wherever an
envelope must convince a third party: the envelopes quoted inside an Evidence, and our
own quotes before we publish them. A frame with a good tag and a bad signature can only
come from its sender (the key is shared by sender and receiver alone), so accepting it
lets a liar do nothing it could not do by signing its lie.

Size caps: `MAX_ENVELOPE_BYTES` = 8704 for any envelope, checked before msgpack sees a byte,
and `MAX_MESSAGE_BYTES` = 4096 for any envelope but an Evidence, checked as soon as the phase
is known. The largest non-evidence message, a 3-D Decide for `MAX_DRONES` = 256 drones (every
id an inlier or outlier and in `seen`, a 64-byte mission id, counters at their maximum), is
2,751 bytes; an Evidence carrying two 4096-byte envelopes is 8,352 bytes (both asserted in the
tests). Keeping every other message under the inner cap means that anything a drone can get
accepted can also be quoted back as evidence against it.
"""

from __future__ import annotations

from collections.abc import Sequence
from operator import index
from typing import NamedTuple, cast

import msgpack

from swarmd.codec_fields import (
    LOCAL_RULES,
    MAX_COORD_M,
    MAX_COUNTER,
    MAX_DRONES,
    MAX_MESSAGE_BYTES,
    MAX_TEXT_BYTES,
    SCHEMAS,
    Body,
    Reason,
    Reject,
    Rules,
    reject,
    text,
    wire_body,
)
from swarmd.core.messages import (
    NONCE_BYTES,
    Ask,
    DroneId,
    Evidence,
    Header,
    Message,
    MessageKind,
    kind_of,
)
from swarmd.crypto import MAC_BYTES, SIGNATURE_BYTES, PairwiseMacs, Signer, Verifier
from swarmd.errors import MissionError, PeerMisbehaved
from swarmd.mission import Manifest

VERSION = 1
MAX_ENVELOPE_BYTES = 2 * MAX_MESSAGE_BYTES + 512  # an Evidence quoting two full envelopes


# --- envelopes -----------------------------------------------------------------------------


class _Envelope(NamedTuple):
    header: Header
    phase: MessageKind
    body: Body
    signature: bytes


def _pack(items: list[object]) -> bytes:
    # use_bin_type: bytes as bin, str as str. Floats are always float64 (the default).
    packed: bytes = msgpack.packb(items, use_bin_type=True)
    return packed


def _refuse_ext(code: int, data: bytes) -> object:
    raise ValueError("ext types are not part of the format")


def _unpack(raw: bytes) -> object:
    if len(raw) > MAX_ENVELOPE_BYTES:
        reject(Reason.OVERSIZED)
    try:
        return msgpack.unpackb(
            raw,
            raw=False,
            strict_map_key=True,
            use_list=True,
            max_str_len=MAX_TEXT_BYTES,
            max_bin_len=MAX_MESSAGE_BYTES,
            max_array_len=MAX_DRONES,
            max_map_len=8,
            max_ext_len=0,  # this alone lets a zero-length ext through, hence the hook
            ext_hook=_refuse_ext,
        )
    except Exception:
        # msgpack signals hostile input with many types (ValueError, TypeError, StackError,
        # ExtraData, UnicodeDecodeError, ...). To a receiver they all mean one thing.
        raise Reject(Reason.MALFORMED) from None


def _parse_header(  # noqa: PLR0912 - one branch per check, written out (see below)
    items: object, mission_id: str | None, roster: int
) -> _Envelope:
    """The envelope's header fields, checked; `mission_id=None` skips the mission check.

    Every frame on the bus comes through here (a hundred per drone and phase at
    n = 100), so the checks are written out in line, in the order and with the reasons
    of `int_in`, `blob` and `text`: a call costs as much as the check it makes."""
    if type(items) is not list or not items:
        reject(Reason.MALFORMED)
    if type(items[0]) is not int or items[0] != VERSION:
        reject(Reason.BAD_VERSION)
    if len(items) != 8:
        reject(Reason.MALFORMED)
    _, mission, step, attempt, phase, sender, body, signature = items
    # Our own mission id was checked once, in Decoder(): equal to it, it needs no more.
    if type(mission) is not str or mission != mission_id:  # None: never equal
        mission = text(mission)
        if mission_id is not None:
            reject(Reason.WRONG_MISSION)
    if type(step) is not int:
        reject(Reason.WRONG_TYPE)
    if not 0 <= step <= MAX_COUNTER:
        reject(Reason.BAD_FIELD)
    if type(attempt) is not int:
        reject(Reason.WRONG_TYPE)
    if not 0 <= attempt <= MAX_COUNTER:
        reject(Reason.BAD_FIELD)
    if type(sender) is not int:
        reject(Reason.WRONG_TYPE)
    if not 0 <= sender < roster:
        reject(Reason.UNKNOWN_SENDER)
    if type(body) is not dict:
        reject(Reason.WRONG_TYPE)
    if type(phase) is not int:
        reject(Reason.WRONG_TYPE)
    kind = _PHASES.get(phase)
    if kind is None:
        reject(Reason.UNKNOWN_PHASE)
    if type(signature) is not bytes:
        reject(Reason.WRONG_TYPE)
    if len(signature) != SIGNATURE_BYTES:
        reject(Reason.BAD_FIELD)
    return _Envelope(Header(mission, step, attempt, DroneId(sender)), kind, body, signature)


_PHASES = {int(p): p for p in MessageKind}


def _parse_body(envelope: _Envelope, rules: Rules) -> Message:
    schema = SCHEMAS[envelope.phase]
    if tuple(envelope.body) != schema.keys:
        reject(Reason.BAD_KEYS)
    return schema.build(envelope.header, envelope.body, rules)


def _check_size(size: int, phase: MessageKind) -> None:
    if size > (MAX_ENVELOPE_BYTES if phase is MessageKind.EVIDENCE else MAX_MESSAGE_BYTES):
        reject(Reason.OVERSIZED)


def encode(message: Message, signer: Signer) -> bytes:
    """The signed envelope of `message`; `signer` must hold the key of `message`'s sender.

    Raises ValueError (our bug, not a peer's) if the message is one no decoder would
    accept for any mission: out-of-range counters or ids, non-finite or out-of-range
    coordinates, wrong byte lengths, duplicate ids, text too long, or oversized.
    Encoding is deterministic, so re-encoding a message gives the same bytes.
    """
    h, phase = message.header, kind_of(message)
    # operator.index, not int(): numpy integers pass, a float step is our bug and raises.
    items: list[object] = [VERSION, h.mission_id, index(h.step), index(h.attempt), int(phase)]
    items += [index(h.sender), wire_body(message)]
    signature = signer.sign(_pack(items))
    envelope = _pack([*items, signature])
    try:
        _parse_body(_parse_header([*items, signature], None, MAX_DRONES), LOCAL_RULES)
        _check_size(len(envelope), phase)
    except Reject as err:
        raise ValueError(f"cannot encode {type(message).__name__}: {err.reason}") from None
    return envelope


def frame(envelope: bytes, macs: PairwiseMacs) -> bytes:
    """`envelope` as it goes on the bus: followed by its tag for every drone."""
    return envelope + macs.tags(envelope)


def unframe(frame: bytes, roster: int) -> bytes:
    """The envelope inside a bus frame, unauthenticated (for observers with no MAC key;
    `Decoder.decode` then verifies its signature). Raises ValueError if too short."""
    envelope = _envelope_of(frame, roster)
    if envelope is None:
        raise ValueError(f"a frame for {roster} drones is longer than {MAC_BYTES * roster} bytes")
    return envelope


def _envelope_of(frame: bytes, roster: int) -> bytes | None:
    """`frame` without its `roster` tags; None if it is no longer than the tags."""
    tags_len = MAC_BYTES * roster
    return frame[:-tags_len] if len(frame) > tags_len else None


class Decoder:
    """Strict decoding and verification of envelopes for one mission.

    Built from the mission id, its dimension, the drones' public keys (hex, indexed by
    drone id; their Verifiers are built once here) and whether commit-reveal is on
    (which fixes the Reveal nonce length: NONCE_BYTES, or empty in plain mode).
    """

    def __init__(
        self, mission_id: str, dim: int, drone_keys: Sequence[str], *, commit_reveal: bool
    ) -> None:
        _check_mission(mission_id, dim, len(drone_keys))
        self.mission_id = mission_id
        self.dim = dim
        self._verifiers = tuple(Verifier.from_hex(key) for key in drone_keys)
        nonce = NONCE_BYTES if commit_reveal else 0
        self._rules = Rules(dims=(dim,), roster=len(drone_keys), nonce_sizes=(nonce,))
        # `_pack`'s settings, built once: `packb` makes a Packer per call. Not shared
        # between threads, like the Decoder itself.
        self._packer = msgpack.Packer(use_bin_type=True)

    @classmethod
    def from_manifest(cls, manifest: Manifest) -> Decoder:
        """The decoder for `manifest`'s mission."""
        return cls(
            manifest.mission_id,
            manifest.dim,
            manifest.drone_keys,
            commit_reveal=manifest.commit_reveal,
        )

    @property
    def roster(self) -> int:
        """Number of drones in the manifest; valid ids are 0 .. roster - 1."""
        return self._rules.roster

    def decode(self, raw: bytes) -> Message:
        """The verified message in `raw`.

        Raises PeerMisbehaved(sender, reason) and nothing else, whatever the bytes;
        `sender` is None unless the signature verified (see the module docstring).
        """
        try:
            envelope = self._authenticate(raw)
        except Reject as err:
            raise PeerMisbehaved(None, err.reason) from None
        try:
            return _parse_body(envelope, self._rules)
        except Reject as err:
            raise PeerMisbehaved(envelope.header.sender, err.reason) from None

    def decode_frame(self, frame: bytes, macs: PairwiseMacs) -> tuple[Message, bytes]:
        """The message in a bus frame and its envelope, authenticated by our tag.

        Raises PeerMisbehaved(sender, reason) and nothing else, whatever the bytes;
        `sender` is None unless our tag verified. The signature is not checked here
        (see "Frames" in the module docstring)."""
        try:
            raw = _envelope_of(frame, self._rules.roster)
            if macs.roster != self._rules.roster or raw is None:
                reject(Reason.MALFORMED)
            envelope, _ = self._parse(raw)
            start = len(raw) + MAC_BYTES * macs.me
            if not macs.check(raw, envelope.header.sender, frame[start : start + MAC_BYTES]):
                reject(Reason.BAD_MAC)
        except Reject as err:
            raise PeerMisbehaved(None, err.reason) from None
        try:
            return _parse_body(envelope, self._rules), raw
        except Reject as err:
            raise PeerMisbehaved(envelope.header.sender, err.reason) from None

    def _authenticate(self, raw: bytes) -> _Envelope:
        envelope, items = self._parse(raw)
        verifier = self._verifiers[envelope.header.sender]
        if not verifier.verify(envelope.signature, _pack(items[:7])):
            reject(Reason.BAD_SIGNATURE)
        return envelope

    def _parse(self, raw: bytes) -> tuple[_Envelope, list[object]]:
        """Steps 1-4: cap, msgpack, header, canonical form."""
        items = _unpack(raw)
        envelope = _parse_header(items, self.mission_id, self._rules.roster)
        _check_size(len(raw), envelope.phase)
        # Canonical: raw is byte for byte what `encode` would write for these items.
        if self._packer.pack(items) != raw:
            reject(Reason.NON_CANONICAL)
        return envelope, cast(list[object], items)


def _check_mission(mission_id: str, dim: int, drones: int) -> None:
    try:
        text(mission_id)
    except Reject:
        raise MissionError(
            f"mission id must be printable, at most {MAX_TEXT_BYTES} bytes"
        ) from None
    if dim not in LOCAL_RULES.dims:
        raise MissionError(f"the wire format supports dim 2 or 3, not {dim}")
    if not 1 <= drones <= MAX_DRONES:
        raise MissionError(f"the wire format supports 1 to {MAX_DRONES} drones, not {drones}")


# --- evidence ------------------------------------------------------------------------------


def open_notice(evidence: Evidence, decoder: Decoder) -> Message:
    """The accused's message quoted by a one-envelope Evidence (a conflict notice).

    Raises PeerMisbehaved(evidence sender, reason) unless the envelope decodes and
    verifies and was sent by the accused, and ValueError if the evidence holds two
    envelopes (dispatch on `len(evidence.envelopes)`).
    """
    if len(evidence.envelopes) != 1:
        raise ValueError("a conflict notice carries exactly one envelope")
    return _open(evidence, evidence.envelopes[0], decoder)


def open_proof(evidence: Evidence, decoder: Decoder) -> tuple[Message, Message]:
    """The two conflicting messages of an equivocation proof.

    The proof holds when both envelopes decode and verify, both come from the accused,
    both are for the same (step, attempt, phase), and they are different envelopes.
    Byte difference is the right test: encoding is canonical and Ed25519 signing is
    deterministic, so an honest drone's resend is byte-identical, and only the holder
    of the key can make a second valid envelope. Evidence itself is never the subject
    of a proof, because an honest drone may publish several in one step, and neither
    is an Ask, which a drone repeats with what it still lacks.

    Raises PeerMisbehaved(evidence sender, reason) if the proof does not hold, and
    ValueError unless the evidence holds exactly two envelopes.
    """
    if len(evidence.envelopes) != 2:
        raise ValueError("an equivocation proof carries exactly two envelopes")
    first, second = (_open(evidence, e, decoder) for e in evidence.envelopes)
    same_slot = _slot(first) == _slot(second) and not isinstance(first, Ask)
    if not same_slot or evidence.envelopes[0] == evidence.envelopes[1]:
        raise PeerMisbehaved(evidence.header.sender, Reason.EVIDENCE_NOT_CONFLICT)
    return first, second


def verify_equivocation(evidence: Evidence, decoder: Decoder) -> bool:
    """Whether `evidence` proves that its accused equivocated (see `open_proof`)."""
    if len(evidence.envelopes) != 2:
        return False
    try:
        open_proof(evidence, decoder)
    except PeerMisbehaved:
        return False
    return True


def _open(evidence: Evidence, envelope: bytes, decoder: Decoder) -> Message:
    # Failures are the evidence sender's: it quoted something that does not hold up.
    sender = evidence.header.sender
    try:
        message = decoder.decode(envelope)
    except PeerMisbehaved:
        raise PeerMisbehaved(sender, Reason.EVIDENCE_INVALID) from None
    if message.header.sender != evidence.accused:
        raise PeerMisbehaved(sender, Reason.EVIDENCE_NOT_ACCUSED)
    if isinstance(message, Evidence):
        raise PeerMisbehaved(sender, Reason.EVIDENCE_NESTED)
    return message


def _slot(message: Message) -> tuple[int, int, MessageKind]:
    return message.header.step, message.header.attempt, kind_of(message)


__all__ = [
    "MAX_COORD_M",
    "MAX_COUNTER",
    "MAX_DRONES",
    "MAX_ENVELOPE_BYTES",
    "MAX_MESSAGE_BYTES",
    "MAX_TEXT_BYTES",
    "VERSION",
    "Decoder",
    "Reason",
    "encode",
    "frame",
    "open_notice",
    "open_proof",
    "unframe",
    "verify_equivocation",
]
