"""The built-in vehicle: a point mass with speed and acceleration limits, and a GNSS model.

What is modelled
----------------
Flight. The vehicle steers its *believed* position (its navigation solution) to the
target: the commanded velocity points at the target with speed min(v_max, ~sqrt(2·a·d)),
so it brakes to arrive, and the velocity changes by at most a·dt per integration step.
v_max is the manifest's `cruise_speed_m_s`; a is `max_accel_m_s2`. Flight is integrated
in mission seconds, so a time scale (the daemon's clock) speeds everything up alike.
`Arrived` is reported once per target, when the believed position is within the
manifest's arrival tolerance.

GNSS. Every `fix_period_s` the receiver produces a fix = believed position + bias +
white noise. The bias is drawn N(0, σ²) per axis on every `goto` (one bias per leg, as
the simulator draws one per measurement) and the white noise is N(0, (0.25σ)²) per fix.
Each fix is independently lost with probability `fix_loss`.

RF environment (`swarmd.vehicle.rf`). A drone whose *true* position is within range of
a jammer gets no fixes at all. Within range of a spoofer it is captured: from the
moment of capture its believed position runs away from the truth at the spoofer's
`drift` velocity (capped at `max`). Because the vehicle navigates on what it believes,
it is physically pulled the opposite way while it thinks it holds its target, and its
fixes report that believed position. Leaving the spoofer's range (or the spoofer
switching off) ends the capture: the offset snaps back to zero. While jammed the
vehicle dead-reckons without error (no inertial drift is modelled).

Vectors are tuples of floats and the arithmetic is `math`, not numpy: on vectors of two
or three elements numpy's per-call overhead costs three times the arithmetic
(`benchmarks/vehicle.py` prints both), and on a machine that runs a hundred drones the
flying ones take that CPU from the peers still deciding. The draws come from the standard
library's `random.Random` as well, seeded per vehicle: `numpy.random` alone would add
2.2-6.6 MiB to every drone's resident set.
"""

from __future__ import annotations

import math
import operator
import random
from dataclasses import dataclass

from swarmd.core import events as ev
from swarmd.vehicle.base import VehicleEvent, VehicleSpec, register
from swarmd.vehicle.rf import Emitter

WHITE_NOISE_FRACTION = 0.25  # white fix noise, as a fraction of σ (as the simulator's)
Vector = tuple[float, ...]


@dataclass(frozen=True)
class KinematicOptions:
    max_accel_m_s2: float = 4.0
    fix_period_s: float = 0.2
    fix_loss: float = 0.0  # probability that one fix is missing
    dt_s: float = 0.05  # integration step, mission seconds


class KinematicVehicle:
    """Point-mass flight and GNSS model for one drone (see the module docstring)."""

    def __init__(
        self,
        spec: VehicleSpec,
        rng: random.Random,
        options: KinematicOptions | None = None,
    ) -> None:
        self.spec = spec
        self.options = options or KinematicOptions()
        self.rng = rng
        self.true_pos: Vector = tuple(float(x) for x in spec.launch_enu_m)
        self.velocity: Vector = (0.0,) * spec.dim
        self.target: Vector = self.true_pos
        self.arrived = True
        self.resting = True  # on the target, still: nothing to integrate until goto()
        self.bias = self._draw_bias()
        self.emitters: dict[str, Emitter] = {}
        self.captured_at: dict[str, float] = {}  # spoofer id -> mission time of capture
        self.t_s = 0.0
        self.next_fix_s = self.options.fix_period_s

    # ---- the Vehicle protocol ---------------------------------------------------------

    @property
    def position_enu_m(self) -> tuple[float, ...]:
        return self._believed()

    @property
    def true_position_enu_m(self) -> tuple[float, ...]:
        return self.true_pos

    @property
    def poll_interval_s(self) -> float:
        return self.options.fix_period_s

    def goto(self, target_enu_m: tuple[float, ...]) -> None:
        self.target = tuple(float(x) for x in target_enu_m)
        self.arrived = False
        self.resting = False
        self.bias = self._draw_bias()

    def poll(self, now_s: float) -> list[VehicleEvent]:
        if self.resting and not self.captured_at and now_s < self.next_fix_s:
            # At rest and not spoofed, nothing moves until the next fix (a capture can
            # only begin in `sense_rf`): the daemon asks on every turn of its loop.
            self.t_s = max(self.t_s, now_s)
            return []
        out: list[VehicleEvent] = []
        while self.t_s < now_s:
            # Hovering on the target with no spoofer moving the believed position is
            # most of a drone's time (measuring, consensus): jump to the next fix.
            still = self.resting and not self.captured_at
            step_s = math.inf if still else self.options.dt_s
            until = min(now_s, self.t_s + step_s, self.next_fix_s)
            if not still:
                self._integrate(until - self.t_s)
            self.t_s = until
            self._update_capture()
            if not self.arrived and self._distance_to_target() <= self.spec.arrival_tolerance_m:
                self.arrived = True
                out.append(ev.Arrived(self.t_s))
            if self.t_s >= self.next_fix_s:
                self.next_fix_s += self.options.fix_period_s
                fix = self._fix()
                if fix is not None:
                    out.append(ev.Fix(self.t_s, fix))
        return out

    def sense_rf(self, emitter: Emitter, now_s: float) -> None:
        if len(emitter.pos_enu_m) != self.spec.dim:
            return  # an emitter for another dimension cannot be placed in our frame
        if not emitter.on:
            self.emitters.pop(emitter.emitter_id, None)
        else:
            self.emitters[emitter.emitter_id] = emitter
        self._update_capture()

    # ---- flight -------------------------------------------------------------------------

    def _integrate(self, dt_s: float) -> None:
        if dt_s <= 0:
            return
        to_target = _sub(self.target, self._believed())
        distance = math.hypot(*to_target)
        speed = min(self.spec.cruise_speed_m_s, self._braking_speed(distance))
        accel = self.options.max_accel_m_s2
        wanted = _scale(to_target, speed / distance) if distance > 0 else (0.0,) * len(to_target)
        change = _sub(wanted, self.velocity)
        limit = accel * dt_s
        norm = math.hypot(*change)
        if norm > limit:
            change = _scale(change, limit / norm)
        self.velocity = _add(self.velocity, change)
        step = _scale(self.velocity, dt_s)
        if math.hypot(*step) >= distance:
            # Would overshoot this step: land on the target (what the controller steers
            # to is the believed position, so the true position lands target - offset).
            self.true_pos = _add(self.true_pos, to_target)
            self.velocity = (0.0,) * len(self.velocity)
            self.resting = True
        else:
            self.true_pos = _add(self.true_pos, step)

    def _braking_speed(self, distance_m: float) -> float:
        # The speed from which slowing by a·dt per step stops exactly in `distance_m`:
        # the discrete form of sqrt(2·a·d), which the steps could not follow near d = 0.
        k = self.options.max_accel_m_s2 * self.options.dt_s
        return k * (math.sqrt(2.0 * distance_m / (k * self.options.dt_s) + 0.25) - 0.5)

    def _distance_to_target(self) -> float:
        return math.hypot(*_sub(self.target, self._believed()))

    # ---- GNSS and RF --------------------------------------------------------------------

    def jammed(self) -> bool:
        """Whether a jammer covers the vehicle's true position."""
        here = self.true_pos
        return any(e.kind == "jam" and e.covers(here) for e in self.emitters.values())

    def _believed(self) -> Vector:
        """Where the navigation solution puts us: the truth, unless a spoofer has us."""
        return _add(self.true_pos, self.spoof_offset()) if self.captured_at else self.true_pos

    def spoof_offset(self) -> Vector:
        """Believed minus true position: the sum of every active capture's offset."""
        total: Vector = (0.0,) * self.spec.dim
        for emitter_id, since in self.captured_at.items():
            e = self.emitters[emitter_id]
            drift = tuple(float(x) for x in e.drift_enu_m_s) or (0.0,) * self.spec.dim
            offset = _scale(drift, max(0.0, self.t_s - since))
            norm = math.hypot(*offset)
            if 0 < e.max_offset_m < norm:
                offset = _scale(offset, e.max_offset_m / norm)  # max 0 means uncapped
            total = _add(total, offset)
        return total

    def _update_capture(self) -> None:
        here = self.true_pos
        for emitter_id in list(self.captured_at):
            e = self.emitters.get(emitter_id)
            if e is None or not e.covers(here):
                del self.captured_at[emitter_id]  # out of range: real signals are back
                self.resting = False  # the believed position jumps: steer again
        for e in self.emitters.values():
            fits = len(e.drift_enu_m_s) in (0, self.spec.dim)
            if (
                e.kind == "spoof"
                and fits
                and e.covers(here)
                and e.emitter_id not in self.captured_at
            ):
                self.captured_at[e.emitter_id] = self.t_s

    def _fix(self) -> tuple[float, ...] | None:
        if self.jammed() or self.rng.random() < self.options.fix_loss:
            return None
        white, gauss = WHITE_NOISE_FRACTION * self.spec.sigma_m, self.rng.gauss
        return tuple(
            p + b + gauss(0.0, white) for p, b in zip(self._believed(), self.bias, strict=True)
        )

    def _draw_bias(self) -> Vector:
        gauss, sigma = self.rng.gauss, self.spec.sigma_m
        return tuple(gauss(0.0, sigma) for _ in range(self.spec.dim))


def _add(a: Vector, b: Vector) -> Vector:
    return tuple(map(operator.add, a, b))


def _sub(a: Vector, b: Vector) -> Vector:
    return tuple(map(operator.sub, a, b))


def _scale(a: Vector, k: float) -> Vector:
    return tuple([x * k for x in a])


register("kinematic", KinematicVehicle)
