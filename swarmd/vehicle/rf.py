"""The simulated RF environment: GNSS jammers and spoofers as small signed msgpack maps.

An emitter process publishes one message on `keys.gnss_emitter(mission, id)` every
fraction of a second (a refresh: an emitter not heard for `swarmd.rfenv.EMITTER_TTL_S`
is switched off by every drone); every drone reads them all from
`keys.all_gnss_emitters(mission)`. The wire form is one msgpack map::

    {"v": 2, "id": "jam-1", "kind": "jam" | "spoof", "pos": [e, n(, u)],
     "range": 300.0, "on": true, "drift": [de, dn(, du)], "max": 500.0,
     "t": 1766190000.25, "auth": <bytes>, "sig": <64 bytes>}

- `pos` (ENU metres) and `range` (metres): a drone whose true position is within
  `range` of `pos` is affected. No range may exceed MAX_RANGE_M (see below).
- `on`: false switches the emitter off (the vehicle forgets it).
- spoof only: `drift` is the velocity (ENU metres per mission second) at which the
  spoofed position runs away from the truth once a drone is captured, and `max`
  caps the offset (metres; 0: no cap). A jammer sends `drift: []` and `max: 0`.
- `t`: when it was sent (Unix seconds), so a copy replayed later is refused.
- `auth`: the launcher's authorisation of this emitter (`swarmd.rfauth`), signed by
  the mission authority: its id, kind, public key, range ceiling and expiry.
- `sig`: the emitter's Ed25519 signature, under the key `auth` names, of `signed`.

Only emitters the mission launched may act: `swarmd.rfenv` checks all of this
against the authority key each drone's clue pins. `decode` is strict (exact keys,
types, finite numbers) and raises `RFFormatError`, a ValueError, for anything else:
the RF topic is open to anyone on the bus.

MAX_RANGE_M, the physical ceiling: a handheld ("personal privacy") GNSS jammer of
tens of milliwatts to a watt denies GPS L1 out to several kilometres over an
unobstructed line of sight, which a drone in the air has. 10 km covers that with
margin; larger military systems are outside what this simulation models.

MAX_DRIFT_M_S, the spoofer's ceiling: a spoofer that captures a receiver drags its
solution away slowly enough for the receiver to follow, metres per second. 100 m/s
covers that with margin and keeps a captive's offset finite and inside the wire
format's coordinates for a day of capture; a drift of 1e308 m/s made the vehicle's
fixes infinite or NaN, and the drone's next Reveal unencodable (found by fuzz/).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import msgpack

RF_VERSION = 2
MAX_RF_BYTES = 1024  # the longest honest message (3-D spoofer, 64-character id) is ~450
MAX_ID_CHARS = 64
MAX_RANGE_M = 10_000.0  # the physical ceiling (module docstring)
MAX_DRIFT_M_S = 100.0  # a spoofer's ceiling (module docstring)
MAX_AUTH_BYTES = 512
SIGNATURE_BYTES = 64
KINDS = ("jam", "spoof")
_KEYS = ("v", "id", "kind", "pos", "range", "on", "drift", "max", "t", "auth", "sig")


class RFFormatError(ValueError):
    """Bytes on the RF topic that are not a valid emitter message."""


@dataclass(frozen=True)
class Emitter:
    """One jammer or spoofer; see the module docstring for the meaning of each field."""

    emitter_id: str
    kind: Literal["jam", "spoof"]
    pos_enu_m: tuple[float, ...]
    range_m: float
    on: bool = True
    drift_enu_m_s: tuple[float, ...] = ()
    max_offset_m: float = 0.0

    def covers(self, pos_enu_m: tuple[float, ...]) -> bool:
        """Whether a receiver at `pos_enu_m` is within range (and the emitter is on)."""
        return self.on and math.dist(self.pos_enu_m, pos_enu_m) <= self.range_m


@dataclass(frozen=True)
class RFMessage:
    """One decoded RF message: the emitter's state, when it was sent, the launcher's
    authorisation (still to be checked) and the emitter's signature of `signed`."""

    emitter: Emitter
    sent_s: float  # Unix seconds
    authorisation: bytes
    signature: bytes

    @property
    def signed(self) -> bytes:
        return signed_bytes(self.emitter, self.sent_s, self.authorisation)


def signed_bytes(emitter: Emitter, sent_s: float, authorisation: bytes) -> bytes:
    """What the emitter signs: every field but the signature, in a fixed order."""
    fields = [
        RF_VERSION,
        emitter.emitter_id,
        emitter.kind,
        [float(x) for x in emitter.pos_enu_m],
        float(emitter.range_m),
        bool(emitter.on),
        [float(x) for x in emitter.drift_enu_m_s],
        float(emitter.max_offset_m),
        float(sent_s),
        bytes(authorisation),
    ]
    packed: bytes = msgpack.packb(fields, use_bin_type=True)
    return packed


def encode(
    emitter: Emitter, *, sent_s: float, authorisation: bytes, sign: Callable[[bytes], bytes]
) -> bytes:
    """The wire form of `emitter` sent at `sent_s`, signed with `sign` (the emitter's key)."""
    body = {
        "v": RF_VERSION,
        "id": emitter.emitter_id,
        "kind": emitter.kind,
        "pos": [float(x) for x in emitter.pos_enu_m],
        "range": float(emitter.range_m),
        "on": bool(emitter.on),
        "drift": [float(x) for x in emitter.drift_enu_m_s],
        "max": float(emitter.max_offset_m),
        "t": float(sent_s),
        "auth": bytes(authorisation),
        "sig": sign(signed_bytes(emitter, sent_s, authorisation)),
    }
    packed: bytes = msgpack.packb(body, use_bin_type=True)
    return packed


def decode(raw: bytes) -> RFMessage:
    """The message in `raw`; raises RFFormatError unless it is exactly the documented map
    (the authorisation and the signature are checked by `swarmd.rfenv`, not here)."""
    if len(raw) > MAX_RF_BYTES:
        raise RFFormatError("oversized")
    try:
        body = msgpack.unpackb(raw, raw=False, strict_map_key=True, max_ext_len=0)
    except Exception:
        raise RFFormatError("malformed") from None  # msgpack raises many types on bad input
    # A set, not sorted(): keys of two types (str and bytes) do not sort (found by fuzz/).
    if not isinstance(body, dict) or set(body) != set(_KEYS):
        raise RFFormatError("bad_keys")
    if body["v"] != RF_VERSION or type(body["v"]) is not int:
        raise RFFormatError("bad_version")
    if type(body["id"]) is not str or not 0 < len(body["id"]) <= MAX_ID_CHARS:
        raise RFFormatError("bad_id")
    if body["kind"] not in KINDS or type(body["on"]) is not bool:
        raise RFFormatError("bad_kind")
    emitter = Emitter(
        emitter_id=body["id"],
        kind=body["kind"],
        pos_enu_m=_vector(body["pos"]),
        range_m=_number(body["range"]),
        on=body["on"],
        drift_enu_m_s=_vector(body["drift"]),
        max_offset_m=_number(body["max"]),
    )
    if emitter.range_m < 0 or emitter.max_offset_m < 0:
        raise RFFormatError("negative")
    auth, sig = body["auth"], body["sig"]
    if type(auth) is not bytes or not 0 < len(auth) <= MAX_AUTH_BYTES:
        raise RFFormatError("bad_authorisation")
    if type(sig) is not bytes or len(sig) != SIGNATURE_BYTES:
        raise RFFormatError("bad_signature")
    return RFMessage(emitter, _number(body["t"]), auth, sig)


def _number(value: object) -> float:
    if type(value) not in (int, float) or not math.isfinite(value):  # type: ignore[arg-type]
        raise RFFormatError("bad_number")
    return float(value)  # type: ignore[arg-type]


def _vector(value: object) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) > 3:
        raise RFFormatError("bad_vector")
    return tuple(_number(x) for x in value)
