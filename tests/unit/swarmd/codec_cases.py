"""Shared cases for the codec tests: fixed keys, sample messages, envelope surgery.

Malformed envelopes are built by hand from wire items (`items_of`, `sign_items`), so a
test can break exactly one field and still sign validly: the rejection it sees is then
the field's, not `bad_signature`.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace
from typing import cast

import msgpack
import pytest

from swarmd.codec import (
    MAX_DRONES,
    Decoder,
    encode,
)
from swarmd.core.messages import (
    Abstain,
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
from swarmd.crypto import Signer
from swarmd.errors import PeerMisbehaved

MISSION = "test-mission"
N = 7
ACCUSED = DroneId(3)


def _key(name: str) -> Signer:
    # Fixed keys keep every envelope, and so every failure, reproducible.
    return Signer.from_hex(hashlib.sha256(name.encode()).hexdigest())


SIGNERS = [_key(f"drone-{i}") for i in range(MAX_DRONES)]
OUTSIDER = _key("outsider")
Items = list[object]


def decoder(dim: int = 3, commit_reveal: bool = True, n: int = N) -> Decoder:
    keys = [s.public_hex for s in SIGNERS[:n]]
    return Decoder(MISSION, dim, keys, commit_reveal=commit_reveal)


def header(sender: int = 1, step: int = 4, attempt: int = 0) -> Header:
    return Header(MISSION, step, attempt, DroneId(sender))


def reveal(dim: int = 3, sender: int = 1, x: float = 12.5, step: int = 4) -> Reveal:
    return Reveal(header(sender, step), (x, -3.25, 100.0)[:dim], bytes(range(16)))


def sample(kind: str, dim: int = 3) -> Message:
    ids = [DroneId(i) for i in range(6)]
    quoted = (encode(reveal(dim, 3), SIGNERS[3]), encode(reveal(dim, 3, x=13.0), SIGNERS[3]))
    table: dict[str, Message] = {
        "commit": Commit(header(), bytes(range(32))),
        "reveal": reveal(dim),
        "withdraw": Withdraw(header(), "no GNSS fix"),
        "decide": Decide(
            header(),
            (1.0, 2.0, -3.5)[:dim],
            (ids[0], ids[1], ids[2], ids[4]),
            (ids[5],),
            pack_seen((i, bytes([i]) * 8) for i in ids[:4]),
        ),
        "abstain": Abstain(header(), "ambiguous: two spheres reach T"),
        "evidence": Evidence(header(), ACCUSED, quoted),
    }
    return table[kind]


KINDS = ["commit", "reveal", "withdraw", "decide", "abstain", "evidence"]


def items_of(message: Message) -> Items:
    """The seven signed wire items of `message`, ready to be broken."""
    return cast(Items, msgpack.unpackb(encode(message, SIGNERS[message.header.sender])))[:7]


def sign_items(items: Items, signer: Signer = SIGNERS[1], **packing: bool) -> bytes:
    signed = msgpack.packb(items[:7], use_bin_type=True, **packing)
    return cast(bytes, msgpack.packb([*items[:7], signer.sign(signed)], **packing))


def rejection(raw: bytes, dec: Decoder | None = None) -> PeerMisbehaved:
    with pytest.raises(PeerMisbehaved) as caught:
        (dec or decoder()).decode(raw)
    return caught.value


VALID = encode(reveal(), SIGNERS[1])
STEP_AT = 3 + len(MISSION)  # after the array byte, the version, the fixstr byte, the mission


def quote(*messages: Message, accused: int = ACCUSED) -> Evidence:
    raws = tuple(encode(m, SIGNERS[m.header.sender]) for m in messages)
    return Evidence(header(), DroneId(accused), raws)


CONFLICTS: list[tuple[Message, Message]] = [
    (reveal(sender=3), reveal(sender=3, x=13.0)),
    (reveal(sender=3, x=0.0), reveal(sender=3, x=-0.0)),  # different signed bytes
    (Commit(header(3), bytes(32)), Commit(header(3), b"\x01" * 32)),
    (Withdraw(header(3), "a"), Withdraw(header(3), "b")),
    (Abstain(header(3), "a"), Abstain(header(3), "b")),
    (
        replace(cast(Decide, sample("decide")), header=header(3)),
        Decide(header(3), (0.0,) * 3, (), (), b""),
    ),
]
