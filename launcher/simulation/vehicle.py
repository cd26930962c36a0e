"""The simulator's vehicle: straight flight at cruise speed, and an exact event clock.

A `swarmd.vehicle.base.Vehicle`, so the simulated drone is the real daemon over an
in-memory vehicle. It flies in a straight line at the manifest's cruise speed and
arrives at the instant the distance says. Hovering at a target, its receiver gives a
fix every `FIX_PERIOD_S`: the position plus a bias of σ per axis, drawn once per leg
(as `swarmd.vehicle.kinematic` does), plus white noise of `WHITE_NOISE_FRACTION`·σ. A
jammed drone gets no fix at all. No fixes come in flight: nothing reads them there.

`poll_interval_s` is the time from the last poll to the next arrival or fix, so the
daemon's wake-up time (`Daemon.next_due_s`) lands exactly on the vehicle's next event
and the harness turns the daemon then, with nothing polled in between.
"""

from __future__ import annotations

import math
import random

import numpy as np

from swarmd.core import events as ev
from swarmd.vehicle.base import VehicleEvent
from swarmd.vehicle.rf import Emitter

FIX_PERIOD_S = 0.2
WHITE_NOISE_FRACTION = 0.25  # white fix noise, as a fraction of σ
# Fixes fall just before a multiple of the period, so that the last fix of a measure
# window that is a whole number of periods long comes before the window's deadline.
FIX_EARLY_S = 1e-9
Vector = tuple[float, ...]


class StraightLineVehicle:
    """One simulated drone's airframe and GNSS receiver (see the module docstring)."""

    def __init__(
        self,
        start_enu_m: Vector,
        speed_m_s: float,
        sigma_m: float,
        rng: np.random.Generator,
        *,
        jammed: bool = False,
    ) -> None:
        self.speed_m_s, self.sigma_m, self.rng, self.jammed = speed_m_s, sigma_m, rng, jammed
        self._from, self._to = start_enu_m, start_enu_m
        self._left_s = self._arrives_s = 0.0
        self._polled_s = 0.0
        self._arrival_reported = True
        self._next_fix_s = math.inf
        self._bias: Vector = tuple(0.0 for _ in start_enu_m)
        # Per-fix draws from the standard library: a numpy call per fix costs more than
        # the three numbers it draws, and every hovering drone gets five fixes a second.
        self._gauss = random.Random(int(rng.integers(2**63))).gauss

    @property
    def position_enu_m(self) -> Vector:
        return self._at(self._polled_s)

    @property
    def target_enu_m(self) -> Vector:
        """Where it flies (or hovers): a liar's true point, as the coalition knows it."""
        return self._to

    @property
    def poll_interval_s(self) -> float:
        due = self._next_fix_s if self._arrival_reported else self._arrives_s
        return max(0.0, due - self._polled_s)

    def goto(self, target_enu_m: Vector) -> None:
        now = self._polled_s
        self._from, self._to = self._at(now), tuple(float(x) for x in target_enu_m)
        self._left_s = now
        self._arrives_s = now + math.dist(self._from, self._to) / self.speed_m_s
        self._arrival_reported = False
        self._next_fix_s = math.inf
        self._bias = tuple(float(b) for b in self.rng.normal(0.0, self.sigma_m, len(self._to)))

    def poll(self, now_s: float) -> list[VehicleEvent]:
        self._polled_s = max(self._polled_s, now_s)
        out: list[VehicleEvent] = []
        if not self._arrival_reported and now_s >= self._arrives_s:
            self._arrival_reported = True
            out.append(ev.Arrived(self._arrives_s))
            self._next_fix_s = math.inf if self.jammed else self._arrives_s + self._period_end(1)
        while self._next_fix_s <= now_s:
            out.append(ev.Fix(self._next_fix_s, self._fix()))
            self._next_fix_s += FIX_PERIOD_S
        return out

    def sense_rf(self, emitter: Emitter, now_s: float) -> None:
        """The simulator jams by configuration (`SimConfig.jammed`), not by emitters."""

    def _at(self, t_s: float) -> Vector:
        if t_s >= self._arrives_s or self._arrives_s <= self._left_s:
            return self._to
        k = (t_s - self._left_s) / (self._arrives_s - self._left_s)
        return tuple(a + k * (b - a) for a, b in zip(self._from, self._to, strict=True))

    def _fix(self) -> Vector:
        white = self.rng.normal(0.0, WHITE_NOISE_FRACTION * self.sigma_m, len(self._to))
        return tuple(p + b + float(w) for p, b, w in zip(self._to, self._bias, white, strict=True))

    @staticmethod
    def _period_end(k: int) -> float:
        return k * FIX_PERIOD_S - FIX_EARLY_S


__all__ = ["FIX_PERIOD_S", "StraightLineVehicle"]
