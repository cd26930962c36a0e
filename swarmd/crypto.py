"""Ed25519 keys and signatures (via PyNaCl, libsodium's audited, constant-time code).

libsodium rather than `cryptography`: measured here, its verify is about 40 % faster
and its import adds 2.6 MiB of resident memory instead of 8.3 MiB (cryptography brings
its own OpenSSL). Every drone verifies every peer's message, so both count.

Keys travel as lowercase hex of their 32 raw bytes. This module is the only place
that touches the signature library, so the codec, the planner and the manifest all
agree on one encoding.
"""

from __future__ import annotations

import hashlib
import hmac
from collections.abc import Sequence
from dataclasses import dataclass

from nacl import bindings as sodium
from nacl.exceptions import BadSignatureError, CryptoError
from nacl.signing import SigningKey, VerifyKey

from swarmd.errors import MissionError

SIGNATURE_BYTES = 64
KEY_BYTES = 32
MAC_BYTES = 8  # per recipient; a forger gets one 2^-64 guess per message it sends
_MAC_PERSON = b"geoswarm-mac-v1"


@dataclass(frozen=True)
class Signer:
    """A private key that signs; `public_hex` is what peers verify against."""

    private: SigningKey  # from the 32-byte seed, as RFC 8032 defines the private key

    @classmethod
    def generate(cls) -> Signer:
        return cls(SigningKey.generate())

    @classmethod
    def from_hex(cls, private_hex: str) -> Signer:
        return cls(SigningKey(_key_bytes(private_hex, "private key")))

    @property
    def private_hex(self) -> str:
        return bytes(self.private).hex()

    @property
    def public_hex(self) -> str:
        return bytes(self.private.verify_key).hex()

    def sign(self, data: bytes) -> bytes:
        return self.private.sign(data).signature


@dataclass(frozen=True)
class Verifier:
    """A public key that checks signatures."""

    public: VerifyKey

    @classmethod
    def from_hex(cls, public_hex: str) -> Verifier:
        return cls(VerifyKey(_key_bytes(public_hex, "public key")))

    def verify(self, signature: bytes, data: bytes) -> bool:
        if len(signature) != SIGNATURE_BYTES:
            return False  # PyNaCl would raise ValueError, not BadSignatureError
        try:
            self.public.verify(data, signature)
        except BadSignatureError:
            return False
        return True


class PairwiseMacs:
    """One secret MAC key per (me, peer) pair: the fast authenticator of live traffic.

    Verifying an Ed25519 signature costs ~60 µs, and every drone would verify every
    peer's message: at n = 100 that is most of a phase's CPU on two cores. So, as in
    PBFT, live messages carry a vector of MACs, one per recipient, and a receiver checks
    only its own (~1.5 µs). The signature stays in the envelope and is verified only
    when an envelope is quoted as evidence, where it must convince third parties.

    Key for drones i and j: X25519 agreement on their Ed25519 keys (libsodium's
    birational map), hashed with the mission id, so no key material is added to the
    mission files and k_ij = k_ji. The tag is keyed BLAKE2b, truncated to MAC_BYTES.
    """

    def __init__(self, signer: Signer, drone_keys: Sequence[str], me: int, mission_id: str) -> None:
        _, expanded = sodium.crypto_sign_seed_keypair(bytes(signer.private))
        secret = sodium.crypto_sign_ed25519_sk_to_curve25519(expanded)
        salt = mission_id.encode()
        self.me = me
        self._keys: list[bytes] = []
        for drone, public_hex in enumerate(drone_keys):
            try:
                peer = sodium.crypto_sign_ed25519_pk_to_curve25519(
                    _key_bytes(public_hex, "public key")
                )
                shared = sodium.crypto_scalarmult(secret, peer)
            except CryptoError:
                raise MissionError(f"drone {drone}'s public key is not a usable point") from None
            self._keys.append(
                hashlib.blake2b(shared + salt, digest_size=32, person=_MAC_PERSON).digest()
            )

    @property
    def roster(self) -> int:
        return len(self._keys)

    def tags(self, data: bytes) -> bytes:
        """The tag of `data` for every drone, in id order (ours included: one layout)."""
        return b"".join(_tag(key, data) for key in self._keys)

    def check(self, data: bytes, sender: int, tag: bytes) -> bool:
        """Whether `tag` is `sender`'s tag of `data` for us."""
        return 0 <= sender < len(self._keys) and hmac.compare_digest(
            _tag(self._keys[sender], data), tag
        )


def _tag(key: bytes, data: bytes) -> bytes:
    return hashlib.blake2b(data, key=key, digest_size=MAC_BYTES).digest()


def _key_bytes(text: str, what: str) -> bytes:
    try:
        raw = bytes.fromhex(text)
    except ValueError as err:
        raise MissionError(f"{what} is not hex") from err
    if len(raw) != KEY_BYTES:
        raise MissionError(f"{what} must be {KEY_BYTES} bytes, got {len(raw)}")
    return raw
