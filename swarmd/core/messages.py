"""Every protocol message as a frozen dataclass.

A message is a `Header` (who, which mission, which step and attempt, which phase) and
a body. The wire form and signatures live in `swarmd.codec`; this module is pure data
plus the commitment hash, so the core can reason about messages without bytes.

`attempt` counts retries of one step: a drone that re-measures after a no-decision
sends fresh messages under a new attempt, which is not equivocation.
"""

from __future__ import annotations

import enum
import hashlib
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from typing import NewType

DroneId = NewType("DroneId", int)

NONCE_BYTES = 16
DIGEST_BYTES = 32
SEEN_DIGEST_BYTES = 8
SEEN_ENTRY_BYTES = 1 + SEEN_DIGEST_BYTES  # one `Decide.seen` entry: id byte, digest
FROZEN_DIGEST_BYTES = 16  # `Reveal.frozen_digest`: binds the commit set a revealer froze


class MessageKind(enum.IntEnum):
    """The message kinds, one per protocol phase that publishes."""

    COMMIT = 1
    REVEAL = 2
    WITHDRAW = 3
    DECIDE = 4
    ABSTAIN = 5
    EVIDENCE = 6
    ASK = 7


@dataclass(frozen=True)
class Header:
    mission_id: str
    step: int
    attempt: int
    sender: DroneId


@dataclass(frozen=True)
class Commit:
    """H(position ‖ nonce ‖ header): binds a drone to a position before any is revealed."""

    header: Header
    digest: bytes


@dataclass(frozen=True)
class Reveal:
    """The measured position. Under commit-reveal it must match the sender's Commit.

    It also says which commit set its sender froze: `frozen` is a bitmap of the
    drones whose commitment it held (bit d of byte d // 8), and `frozen_digest` binds
    those commitments (`frozen_set_digest`). A peer that lost one of them can then
    accept the matching reveal, once enough revealers vouch that they froze with it
    (`swarmd.core.vouching`). With commit-reveal off (the paper's plain broadcast)
    the nonce and both fields are empty.
    """

    header: Header
    pos_enu_m: tuple[float, ...]
    nonce: bytes
    frozen: bytes = b""
    frozen_digest: bytes = b""


@dataclass(frozen=True)
class Withdraw:
    """The sender sits out this step (no GNSS fix, could not reach its point, ...)."""

    header: Header
    reason: str


@dataclass(frozen=True)
class Decide:
    """The sender's decision for the step.

    `seen` names, for every position the sender used, the sender of it and the first
    SEEN_DIGEST_BYTES of the digest of the signed envelope it accepted, packed as
    `pack_seen` writes it. Peers compare it with their own copies to expose
    equivocation they could not see directly. It stays packed because most receivers
    only need to see that it equals what they hold, one bytes comparison at n = 100.
    """

    header: Header
    waypoint_enu_m: tuple[float, ...]
    inliers: tuple[DroneId, ...]
    outliers: tuple[DroneId, ...]
    seen: bytes


@dataclass(frozen=True)
class Abstain:
    """The sender reached no decision this attempt; `reason` says why."""

    header: Header
    reason: str


@dataclass(frozen=True)
class Evidence:
    """Signed envelopes from `accused`.

    One envelope is a conflict notice ("this is what I received from them"); two
    different envelopes for the same (step, attempt, phase) are a proof of
    equivocation that any peer can verify on its own.
    """

    header: Header
    accused: DroneId
    envelopes: tuple[bytes, ...]


@dataclass(frozen=True)
class Ask:
    """The sender lost messages of this step and attempt, and asks their senders to
    send them again: the Reveals of `reveals`, the Decides of `decides`. Only what was
    published already is ever sent again, byte-identical (`swarmd.core.recovery`)."""

    header: Header
    reveals: tuple[DroneId, ...]
    decides: tuple[DroneId, ...]


Message = Commit | Reveal | Withdraw | Decide | Abstain | Evidence | Ask

KIND_OF: dict[type[Message], MessageKind] = {
    Commit: MessageKind.COMMIT,
    Reveal: MessageKind.REVEAL,
    Withdraw: MessageKind.WITHDRAW,
    Decide: MessageKind.DECIDE,
    Abstain: MessageKind.ABSTAIN,
    Evidence: MessageKind.EVIDENCE,
    Ask: MessageKind.ASK,
}


def kind_of(message: Message) -> MessageKind:
    return KIND_OF[type(message)]


_COUNTERS = struct.Struct(">qqq")  # step, attempt, sender


def commitment_digest(header: Header, pos_enu_m: tuple[float, ...], nonce: bytes) -> bytes:
    """SHA-256 over the header, the position (float64, big-endian) and the nonce."""
    counters = _COUNTERS.pack(header.step, header.attempt, header.sender)
    position = struct.pack(f">{len(pos_enu_m)}d", *pos_enu_m)
    return hashlib.sha256(
        b"".join((header.mission_id.encode(), counters, position, nonce))
    ).digest()


def envelope_digest(envelope: bytes) -> bytes:
    """Short digest of a signed envelope, as carried in `Decide.seen`."""
    return hashlib.sha256(envelope).digest()[:SEEN_DIGEST_BYTES]


def seen_entry(drone: DroneId, digest: bytes) -> bytes:
    """One `Decide.seen` entry. Raises ValueError for an id over 255 or a wrong digest."""
    if len(digest) != SEEN_DIGEST_BYTES:
        raise ValueError(f"a seen digest is {SEEN_DIGEST_BYTES} bytes, not {len(digest)}")
    return bytes((drone,)) + digest


def pack_seen(pairs: Iterable[tuple[DroneId, bytes]]) -> bytes:
    """`Decide.seen` from (sender, envelope_digest) pairs, in the order given."""
    return b"".join(seen_entry(drone, digest) for drone, digest in pairs)


def seen_pairs(seen: bytes) -> list[tuple[DroneId, bytes]]:
    """The (sender, digest) pairs of a packed `Decide.seen` (whole entries only)."""
    step = SEEN_ENTRY_BYTES
    return [
        (DroneId(seen[i]), seen[i + 1 : i + step]) for i in range(0, len(seen) - step + 1, step)
    ]


def id_bitmap(ids: Iterable[DroneId]) -> bytes:
    """A set of drone ids as a bitmap: bit d % 8 of byte d // 8, no trailing zero bytes."""
    bits = 0
    for drone in ids:
        bits |= 1 << drone
    return bits.to_bytes((bits.bit_length() + 7) // 8, "little")


def bitmap_ids(bitmap: bytes) -> list[DroneId]:
    """The drone ids of an `id_bitmap`, ascending."""
    return [DroneId(8 * i + b) for i, byte in enumerate(bitmap) for b in range(8) if byte >> b & 1]


def frozen_set_digest(commits: dict[DroneId, bytes]) -> bytes:
    """`Reveal.frozen_digest` of a commit set: SHA-256 over (id byte, commitment) in id
    order, truncated to FROZEN_DIGEST_BYTES."""
    joined = b"".join(bytes((int(d),)) + commits[d] for d in sorted(commits))
    return hashlib.sha256(joined).digest()[:FROZEN_DIGEST_BYTES]
