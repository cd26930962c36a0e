"""What an eavesdropper learns from the bus: one record per sample, and a tally.

Pure: `Eavesdropper.hear(key, payload, t_s)` takes what a `geoswarm/**` subscriber
(and a liveliness subscriber) received at wall time `t_s` and returns a JSON-ready
record: the key, its family, the size, and whatever decodes with public knowledge
alone (the manifest's keys): a protocol frame's verified header and, for a Reveal
or a Decide, its position; a telemetry report; an emitter; a liveliness token.

`report()` tallies it and looks for leaks before reveal: a position of drone i in
step s heard on telemetry (the bus channel that carries positions besides the Reveal)
before drone i's Reveal of step s was heard, within the mission's tolerance of the
point it then revealed. Each is reported with its lead time. A channel that suppresses, delays
or coarsens its positions until the Reveal shows zero leaks here: this is the
listener that proves such a fix.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, TypeGuard

import msgpack

from swarmd import codec
from swarmd.core.messages import Decide, Reveal, kind_of
from swarmd.errors import PeerMisbehaved
from swarmd.transport import keys
from swarmd.vehicle import rf

MAX_TELEMETRY_BYTES = 1024
# (drone, step) -> (t_s, position): the earliest pre-reveal position heard, per channel.
Sighting = tuple[float, tuple[float, ...]]


def family_of(mission: str, key: str) -> str:
    """Which part of the key space `key` is in: protocol, alive, telemetry, rf, ctl,
    adv, or other (another mission's, or not geoswarm's)."""
    prefix = f"{keys.ROOT}/{mission}/"
    if not key.startswith(prefix):
        return "other"
    head = key[len(prefix) :].split("/", 1)[0]
    return {"s": "protocol", "env": "rf"}.get(head, head if head in _FAMILIES else "other")


_FAMILIES = ("alive", "telemetry", "ctl", "adv")


@dataclass
class Eavesdropper:
    """The records and the tally of one listener (see the module docstring)."""

    decoder: codec.Decoder
    tolerance_m: float
    families: Counter[str] = field(default_factory=Counter)
    bytes_by_family: Counter[str] = field(default_factory=Counter)
    undecoded: Counter[str] = field(default_factory=Counter)
    reveals: dict[tuple[int, int], Sighting] = field(default_factory=dict)
    early: dict[tuple[int, int], list[Sighting]] = field(default_factory=dict)
    drones_seen: set[int] = field(default_factory=set)

    def hear(self, key: str, payload: bytes, t_s: float) -> dict[str, Any]:
        """The record of one sample (and it is tallied)."""
        family = family_of(self.decoder.mission_id, key)
        self.families[family] += 1
        self.bytes_by_family[family] += len(payload)
        record: dict[str, Any] = {"t": round(t_s, 4), "key": key, "family": family}
        record["size"] = len(payload)
        decoded = _DECODERS.get(family)
        if decoded is not None:
            record |= decoded(self, payload, t_s)
        return record

    def token(self, key: str, present: bool, t_s: float) -> dict[str, Any]:
        """The record of a liveliness token appearing (or going)."""
        self.families["alive"] += 1
        drone = keys.drone_of_alive_key(key)
        if drone is not None:
            self.drones_seen.add(int(drone))
        out = {"t": round(t_s, 4), "key": key, "family": "alive", "present": present}
        return out | {"drone": None if drone is None else int(drone)}

    def _protocol(self, payload: bytes, t_s: float) -> dict[str, Any]:
        try:
            message = self.decoder.decode(codec.unframe(payload, self.decoder.roster))
        except (PeerMisbehaved, ValueError) as err:
            reason = str(getattr(err, "reason", "malformed"))
            self.undecoded[reason] += 1
            return {"undecoded": reason}
        h = message.header
        out: dict[str, Any] = {"step": h.step, "attempt": h.attempt, "sender": int(h.sender)}
        out["phase"] = kind_of(message).name.lower()
        self.drones_seen.add(int(h.sender))
        if isinstance(message, Reveal):
            out["pos_enu_m"] = list(message.pos_enu_m)
            self.reveals.setdefault((int(h.sender), h.step), (t_s, message.pos_enu_m))
        elif isinstance(message, Decide):
            out["waypoint_enu_m"] = list(message.waypoint_enu_m)
        return out

    def _telemetry(self, payload: bytes, t_s: float) -> dict[str, Any]:
        report = _small_map(payload)
        if report is None:
            self.undecoded["telemetry"] += 1
            return {"undecoded": "telemetry"}
        pos, drone, step = report.get("pos_enu_m"), report.get("drone"), report.get("step")
        if _is_vector(pos) and type(drone) is int and type(step) is int:
            where = (drone, step)
            if where not in self.reveals:  # heard before this drone's Reveal of the step
                self.early.setdefault(where, []).append((t_s, tuple(pos)))
        return {"telemetry": report}

    def _rf(self, payload: bytes, t_s: float) -> dict[str, Any]:
        try:
            e = rf.decode(payload).emitter
        except rf.RFFormatError as err:
            self.undecoded["rf"] += 1
            return {"undecoded": f"rf: {err}"}
        return {"emitter": {"id": e.emitter_id, "kind": e.kind, "on": e.on, "range_m": e.range_m}}

    def leaks(self) -> list[dict[str, Any]]:
        """Every (drone, step) whose revealed point was heard before its Reveal."""
        found = []
        for (drone, step), sightings in sorted(self.early.items()):
            reveal = self.reveals.get((drone, step))
            if reveal is None:
                continue
            t_reveal, point = reveal
            close = [(t, math.dist(p, point)) for t, p in sightings if len(p) == len(point)]
            close = [(t, d) for t, d in close if d <= self.tolerance_m and t < t_reveal]
            if close:
                t_first, error = min(close)
                found.append(
                    {
                        "drone": drone,
                        "step": step,
                        "lead_s": round(t_reveal - t_first, 3),
                        "error_m": round(error, 3),
                    }
                )
        return found

    def report(self) -> dict[str, Any]:
        """The tally: samples and bytes by family, what did not decode, the drones
        heard of, the reveals and the leaks before reveal."""
        leaks = self.leaks()
        return {
            "samples": dict(sorted(self.families.items())),
            "bytes": dict(sorted(self.bytes_by_family.items())),
            "undecoded": dict(sorted(self.undecoded.items())),
            "drones_seen": sorted(self.drones_seen),
            "reveals_heard": len(self.reveals),
            "leaks_before_reveal": len(leaks),
            "max_lead_s": max((leak["lead_s"] for leak in leaks), default=0.0),
            "leaks": leaks,
        }


def _small_map(payload: bytes) -> dict[str, Any] | None:
    if len(payload) > MAX_TELEMETRY_BYTES:
        return None
    try:
        data = msgpack.unpackb(payload, raw=False, max_ext_len=0, strict_map_key=True)
    except Exception:  # msgpack raises many types on hostile input; all mean "not a report"
        return None
    return data if isinstance(data, dict) else None


def _is_vector(value: object) -> TypeGuard[list[float]]:
    return (
        isinstance(value, list)
        and 2 <= len(value) <= 3
        and all(type(x) in (int, float) and math.isfinite(x) for x in value)
    )


_DECODERS = {
    "protocol": Eavesdropper._protocol,
    "telemetry": Eavesdropper._telemetry,
    "rf": Eavesdropper._rf,
}
