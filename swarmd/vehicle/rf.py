"""The simulated RF environment: GNSS jammers and spoofers as small msgpack maps.

An emitter process publishes one `Emitter` on `keys.gnss_emitter(mission, id)` whenever
it changes (and may repeat it); every drone's vehicle reads them all from
`keys.all_gnss_emitters(mission)`. The wire form is one msgpack map::

    {"v": 1, "id": "jam-1", "kind": "jam" | "spoof", "pos": [e, n(, u)],
     "range": 300.0, "on": true, "drift": [de, dn(, du)], "max": 500.0}

- `pos` (ENU metres) and `range` (metres): a drone whose true position is within
  `range` of `pos` is affected.
- `on`: false switches the emitter off (the vehicle forgets it). An emitter stays in
  effect until then: there is no expiry, so a crashed emitter process leaves its effect.
- spoof only: `drift` is the velocity (ENU metres per mission second) at which the
  spoofed position runs away from the truth once a drone is captured, and `max`
  caps the offset (metres; 0: no cap). A jammer sends `drift: []` and `max: 0`.

`decode` is strict (exact keys, types, finite numbers) and raises `RFFormatError`, a
ValueError, for anything else: the RF topic is open to anyone on the bus.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import msgpack

RF_VERSION = 1
MAX_RF_BYTES = 512
MAX_ID_CHARS = 64
KINDS = ("jam", "spoof")
_KEYS = ("v", "id", "kind", "pos", "range", "on", "drift", "max")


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


def encode(emitter: Emitter) -> bytes:
    """The wire form of `emitter`."""
    body = {
        "v": RF_VERSION,
        "id": emitter.emitter_id,
        "kind": emitter.kind,
        "pos": [float(x) for x in emitter.pos_enu_m],
        "range": float(emitter.range_m),
        "on": bool(emitter.on),
        "drift": [float(x) for x in emitter.drift_enu_m_s],
        "max": float(emitter.max_offset_m),
    }
    packed: bytes = msgpack.packb(body, use_bin_type=True)
    return packed


def decode(raw: bytes) -> Emitter:
    """The emitter in `raw`; raises RFFormatError unless it is exactly the documented map."""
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
    return emitter


def _number(value: object) -> float:
    if type(value) not in (int, float) or not math.isfinite(value):  # type: ignore[arg-type]
        raise RFFormatError("bad_number")
    return float(value)  # type: ignore[arg-type]


def _vector(value: object) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) > 3:
        raise RFFormatError("bad_vector")
    return tuple(_number(x) for x in value)
