"""Emitter authorisations: only emitters the mission launched may act on the RF topic.

The launcher holds the mission authority's key (`authority.json`). For every emitter
it starts it draws a fresh Ed25519 key and signs an `EmitterAuthorisation`: the
mission, the emitter's id and kind, its public key, the largest range it may claim,
and when the authorisation expires. The emitter process gets a `Credential` file (its
private key and that signed authorisation, mode 0600) and nothing else: never the
authority key. It puts the authorisation in every RF message and signs the message
with its own key (`swarmd.vehicle.rf`). A drone checks both signatures against the
authority key its clue pins (`swarmd.rfenv`).

Wire form of an authorisation: msgpack `[1, mission, id, kind, public key (32 bytes),
max range m, expires (Unix s), signature (64 bytes)]`, the signature over the packed
list of the first seven items.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import msgpack

from swarmd.config import load_file, to_mapping, write_json_atomic
from swarmd.crypto import KEY_BYTES, SIGNATURE_BYTES, Signer, Verifier
from swarmd.errors import ConfigError, MissionError
from swarmd.vehicle import rf

AUTH_VERSION = 1
CREDENTIAL_FORMAT = "geoswarm.emitter-credential/1"
MAX_LIFETIME_S = 7 * 24 * 3600.0  # the longest authorisation the launcher issues


class AuthorisationError(ValueError):
    """An authorisation that does not parse, or whose signature does not verify."""


@dataclass(frozen=True)
class EmitterAuthorisation:
    """What the mission authority lets one emitter do (module docstring)."""

    mission_id: str
    emitter_id: str
    kind: str
    public_key: bytes
    max_range_m: float
    expires_s: float  # Unix seconds

    def unsigned(self) -> list[object]:
        return [
            AUTH_VERSION,
            self.mission_id,
            self.emitter_id,
            self.kind,
            bytes(self.public_key),
            float(self.max_range_m),
            float(self.expires_s),
        ]


def issue(authority: Signer, auth: EmitterAuthorisation) -> bytes:
    """`auth` signed by the mission authority, in its wire form."""
    body = auth.unsigned()
    signature = authority.sign(msgpack.packb(body, use_bin_type=True))
    packed: bytes = msgpack.packb([*body, signature], use_bin_type=True)
    return packed


def open_authorisation(raw: bytes, authority: Verifier) -> EmitterAuthorisation:
    """The authorisation in `raw` if the authority signed it; AuthorisationError if not."""
    try:
        items = msgpack.unpackb(raw, raw=False, strict_map_key=True, max_ext_len=0)
    except Exception:
        raise AuthorisationError("malformed") from None  # msgpack raises many types
    if not isinstance(items, list) or len(items) != 8 or items[0] != AUTH_VERSION:
        raise AuthorisationError("malformed")
    _, mission, emitter_id, kind, key, max_range, expires, signature = items
    types_ok = (
        type(mission) is str
        and type(emitter_id) is str
        and type(kind) is str
        and type(key) is bytes
        and len(key) == KEY_BYTES
        and type(max_range) is float
        and type(expires) is float
        and type(signature) is bytes
        and len(signature) == SIGNATURE_BYTES
    )
    if not types_ok or not (math.isfinite(max_range) and math.isfinite(expires)):
        raise AuthorisationError("malformed")
    auth = EmitterAuthorisation(mission, emitter_id, kind, key, max_range, expires)
    if not authority.verify(signature, msgpack.packb(auth.unsigned(), use_bin_type=True)):
        raise AuthorisationError("not signed by the mission authority")
    return auth


@dataclass(frozen=True)
class Credential:
    """What an emitter process is given: its own key and its signed authorisation."""

    format: str
    mission_id: str
    emitter_id: str
    private_key: str  # hex
    authorisation: str  # hex of `issue`'s bytes

    @property
    def signer(self) -> Signer:
        return Signer.from_hex(self.private_key)

    @property
    def authorisation_bytes(self) -> bytes:
        return bytes.fromhex(self.authorisation)


def grant(
    authority: Signer, mission_id: str, emitter: rf.Emitter, *, now_s: float, lifetime_s: float
) -> Credential:
    """A fresh key for `emitter` and its authorisation, valid `lifetime_s` from `now_s`,
    for no more range than `emitter` has (ConfigError past the physical ceiling)."""
    if not 0 < emitter.range_m <= rf.MAX_RANGE_M:
        raise ConfigError(
            f"emitter {emitter.emitter_id}: range must be in (0, {rf.MAX_RANGE_M:g}] m,"
            f" got {emitter.range_m:g}"
        )
    if not 0 < lifetime_s <= MAX_LIFETIME_S:
        raise ConfigError(f"an emitter authorisation lasts (0, {MAX_LIFETIME_S:g}] s")
    key = Signer.generate()
    auth = EmitterAuthorisation(
        mission_id,
        emitter.emitter_id,
        emitter.kind,
        bytes.fromhex(key.public_hex),
        float(emitter.range_m),
        float(now_s + lifetime_s),
    )
    signed = issue(authority, auth)
    return Credential(
        CREDENTIAL_FORMAT, mission_id, emitter.emitter_id, key.private_hex, signed.hex()
    )


def write_credential(path: Path, credential: Credential) -> None:
    write_json_atomic(path, to_mapping(credential), mode=0o600)


def load_credential(path: Path, mission_id: str, emitter_id: str) -> Credential:
    """The credential at `path`, for this mission and emitter; ConfigError naming why not."""
    credential = load_file(Credential, path)
    if credential.format != CREDENTIAL_FORMAT:
        raise ConfigError(f"{path}: format must be {CREDENTIAL_FORMAT!r}")
    if (credential.mission_id, credential.emitter_id) != (mission_id, emitter_id):
        raise ConfigError(
            f"{path}: a credential for emitter {credential.emitter_id!r} of mission"
            f" {credential.mission_id}, not {emitter_id!r} of {mission_id}"
        )
    try:
        credential.signer  # noqa: B018 - checks the key now, not at the first message
        credential.authorisation_bytes  # noqa: B018
    except (MissionError, ValueError) as err:
        raise ConfigError(f"{path}: {err}") from None
    return credential


def load_authority(path: Path) -> Signer:
    """The mission authority's key from `authority.json` (written by `swarm plan`)."""
    mapping = load_file(_AuthorityFile, path)
    if mapping.format != "geoswarm.authority/1":
        raise ConfigError(f"{path}: format must be 'geoswarm.authority/1'")
    try:
        return Signer.from_hex(mapping.private_key)
    except MissionError as err:
        raise ConfigError(f"{path}: {err}") from None


@dataclass(frozen=True)
class _AuthorityFile:
    format: str
    private_key: str


__all__ = [
    "AUTH_VERSION",
    "CREDENTIAL_FORMAT",
    "AuthorisationError",
    "Credential",
    "EmitterAuthorisation",
    "grant",
    "issue",
    "load_authority",
    "load_credential",
    "open_authorisation",
    "write_credential",
]
