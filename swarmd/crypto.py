"""Ed25519 keys and signatures (via `cryptography`, which is audited and constant-time).

Keys travel as lowercase hex of their 32 raw bytes. This module is the only place
that touches the signature library, so the codec, the planner and the manifest all
agree on one encoding.
"""

from __future__ import annotations

from dataclasses import dataclass

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives.asymmetric.ed25519 import (
    Ed25519PrivateKey,
    Ed25519PublicKey,
)

from swarmd.errors import MissionError

SIGNATURE_BYTES = 64
KEY_BYTES = 32


@dataclass(frozen=True)
class Signer:
    """A private key that signs; `public_hex` is what peers verify against."""

    private: Ed25519PrivateKey

    @classmethod
    def generate(cls) -> Signer:
        return cls(Ed25519PrivateKey.generate())

    @classmethod
    def from_hex(cls, private_hex: str) -> Signer:
        return cls(Ed25519PrivateKey.from_private_bytes(_key_bytes(private_hex, "private key")))

    @property
    def private_hex(self) -> str:
        return self.private.private_bytes_raw().hex()

    @property
    def public_hex(self) -> str:
        return self.private.public_key().public_bytes_raw().hex()

    def sign(self, data: bytes) -> bytes:
        return self.private.sign(data)


@dataclass(frozen=True)
class Verifier:
    """A public key that checks signatures."""

    public: Ed25519PublicKey

    @classmethod
    def from_hex(cls, public_hex: str) -> Verifier:
        return cls(Ed25519PublicKey.from_public_bytes(_key_bytes(public_hex, "public key")))

    def verify(self, signature: bytes, data: bytes) -> bool:
        try:
            self.public.verify(signature, data)
        except InvalidSignature:
            return False
        return True


def _key_bytes(text: str, what: str) -> bytes:
    try:
        raw = bytes.fromhex(text)
    except ValueError as err:
        raise MissionError(f"{what} is not hex") from err
    if len(raw) != KEY_BYTES:
        raise MissionError(f"{what} must be {KEY_BYTES} bytes, got {len(raw)}")
    return raw
