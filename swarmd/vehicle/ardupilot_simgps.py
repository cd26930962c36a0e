"""GNSS attacks on a SITL: the RF environment acts on the simulator's own GPS.

Which emitters act on the drone is decided as in the kinematic vehicle
(`swarmd.vehicle.kinematic`): a jammer covering the drone's true position takes its
fix away; a spoofer covering it captures it, and from then on the reported position
runs away from the truth at the spoofer's drift velocity (capped at its `max`) until
the drone leaves its range or it switches off. `RFExposure` is that decision, pure.

`SimGPS` carries it out through the SITL's parameters, so the autopilot's real EKF
meets the attack: jamming disables the simulated GPS, spoofing sets its glitch offset
(x, y in degrees of latitude and longitude, z in metres: libraries/SITL/SIM_GPS.cpp).
The names changed between ArduPilot versions, so they are looked up in the
parameter list: SIM_GPS1_ENABLE / SIM_GPS1_GLTCH_X,Y,Z (4.6 on) or SIM_GPS_DISABLE /
SIM_GPS_GLITCH_X,Y,Z (before). A vehicle with neither is a real one: the emitters are
ignored, and the log says so once.

The true position is the autopilot's estimate minus the offset we applied: while the
EKF follows the glitched GPS, that is where the airframe really is.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass, field

from swarmd.geodesy import enu_to_geodetic
from swarmd.mission import Origin
from swarmd.vehicle.ardupilot_params import ParamTable, ParamWriter
from swarmd.vehicle.rf import Emitter

Vector = tuple[float, ...]
# (parameter, the value that disables the GPS), newest naming first.
JAM_PARAMS = (("SIM_GPS1_ENABLE", 0.0), ("SIM_GPS_DISABLE", 1.0))
GLITCH_PARAMS = (
    ("SIM_GPS1_GLTCH_X", "SIM_GPS1_GLTCH_Y", "SIM_GPS1_GLTCH_Z"),
    ("SIM_GPS_GLITCH_X", "SIM_GPS_GLITCH_Y", "SIM_GPS_GLITCH_Z"),
)
GLITCH_STEP_M = 0.2  # a growing offset is sent again once it has moved this far


@dataclass
class RFExposure:
    """Which emitters act on a drone, and the offset its spoofers have built up."""

    dim: int
    emitters: dict[str, Emitter] = field(default_factory=dict)
    captured_at: dict[str, float] = field(default_factory=dict)  # spoofer id -> since

    def sense(self, emitter: Emitter) -> None:
        """An emitter appeared, changed or switched off."""
        if len(emitter.pos_enu_m) != self.dim:
            return  # an emitter for another dimension cannot be placed in our frame
        if emitter.on:
            self.emitters[emitter.emitter_id] = emitter
        else:
            self.emitters.pop(emitter.emitter_id, None)

    def update(self, true_enu_m: Vector, now_s: float) -> None:
        """Begin and end captures for a drone now at `true_enu_m`."""
        for emitter_id in list(self.captured_at):
            e = self.emitters.get(emitter_id)
            if e is None or not e.covers(true_enu_m):
                del self.captured_at[emitter_id]
        for e in self.emitters.values():
            fits = len(e.drift_enu_m_s) in (0, self.dim)
            if e.kind == "spoof" and fits and e.covers(true_enu_m):
                self.captured_at.setdefault(e.emitter_id, now_s)

    def jammed(self, true_enu_m: Vector) -> bool:
        return any(e.kind == "jam" and e.covers(true_enu_m) for e in self.emitters.values())

    def spoof_offset(self, now_s: float) -> Vector:
        """Reported minus true position: every active capture's offset, summed."""
        total: Vector = (0.0,) * self.dim
        for emitter_id, since in self.captured_at.items():
            e = self.emitters[emitter_id]
            drift = e.drift_enu_m_s or (0.0,) * self.dim
            offset = tuple(d * max(0.0, now_s - since) for d in drift)
            norm = math.hypot(*offset)
            if 0 < e.max_offset_m < norm:
                offset = tuple(x * e.max_offset_m / norm for x in offset)
            total = tuple(map(operator.add, total, offset))
        return total


@dataclass(frozen=True)
class SimGPSNames:
    """The SITL's GPS parameters and the values they had when we connected."""

    switch: str
    disabled: float  # the switch's value that disables the GPS
    original: float  # the switch's value when we found it
    glitch: tuple[str, str, str]
    glitch_original: tuple[float, float, float]


class SimGPS:
    """Applies `RFExposure` to a SITL's GPS through its parameters (module docstring).

    Parameters are only written while an emitter acts on us, and put back to the
    values we found once none does."""

    def __init__(
        self,
        table: ParamTable,
        writer: ParamWriter,
        origin: Origin,
        dim: int,
        note: Callable[[str], None],
    ) -> None:
        self.table, self.writer, self.origin, self.dim = table, writer, origin, dim
        self.exposure = RFExposure(dim)
        self.note = note
        self.names: SimGPSNames | None = None
        self.real_vehicle = False
        self.jam_applied = False
        self.applied_enu_m: Vector = (0.0,) * dim
        self._ignored: set[str] = set()

    def sense(self, emitter: Emitter) -> None:
        """An emitter appeared, changed or switched off."""
        self.exposure.sense(emitter)

    def true_position(self, estimate_enu_m: Vector) -> Vector:
        """Where the airframe is, given the autopilot's (possibly spoofed) estimate."""
        return tuple(map(operator.sub, estimate_enu_m, self.applied_enu_m))

    def update(self, estimate_enu_m: Vector | None, now_s: float) -> None:
        """Follow the emitters for a drone whose estimate is `estimate_enu_m`."""
        if estimate_enu_m is None or not self._resolved():
            return
        true = self.true_position(estimate_enu_m)
        self.exposure.update(true, now_s)
        names = self.names
        if names is None:
            for emitter_id in self.exposure.emitters.keys() - self._ignored:
                self._ignored.add(emitter_id)
                self.note(f"emitter {emitter_id} ignored: no SIM_GPS parameters (a real vehicle)")
            return
        jammed = self.exposure.jammed(true)
        if jammed != self.jam_applied:
            self.jam_applied = jammed
            self.writer.want(names.switch, names.disabled if jammed else names.original, now_s)
        offset = self.exposure.spoof_offset(now_s)
        moved = math.dist(offset, self.applied_enu_m)
        if moved >= GLITCH_STEP_M or (moved > 0 and not any(offset)):
            self._glitch(true, offset, now_s)

    def _glitch(self, true_enu_m: Vector, offset_enu_m: Vector, now_s: float) -> None:
        names = self.names
        assert names is not None
        lat0, lon0, alt0 = enu_to_geodetic(true_enu_m, self.origin)
        moved = tuple(map(operator.add, true_enu_m, offset_enu_m))
        lat1, lon1, alt1 = enu_to_geodetic(moved, self.origin)
        up_m = alt1 - alt0 if self.dim == 3 else 0.0
        for name, base, delta in zip(
            names.glitch, names.glitch_original, (lat1 - lat0, lon1 - lon0, up_m), strict=True
        ):
            self.writer.want(name, base + delta, now_s)
        self.applied_enu_m = offset_enu_m

    def _resolved(self) -> bool:
        """Whether we know the SITL's names (or that there are none); looks them up."""
        if self.names is not None or self.real_vehicle:
            return True
        values = self.table.values
        switch = next(((n, off) for n, off in JAM_PARAMS if n in values), None)
        glitch = next((g for g in GLITCH_PARAMS if all(n in values for n in g)), None)
        if switch is not None and glitch is not None:
            name, off = switch
            x, y, z = (values[n] for n in glitch)
            self.names = SimGPSNames(name, off, values[name], glitch, (x, y, z))
            self.note(f"GNSS attacks act on the SITL through {name} and {glitch[0][:-2]}_X,Y,Z")
            return True
        if self.table.settled:
            self.real_vehicle = True
            return True
        return False
