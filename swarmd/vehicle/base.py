"""The interface every vehicle backend offers the daemon, and the registry of backends.

A vehicle takes FlyTo targets (`goto`) and is polled with the mission clock; `poll`
returns the events the protocol core consumes: `Arrived` once per target, and a `Fix`
every fix period while the GNSS receiver has a fix (none while jammed). Backends
register by name in `VEHICLES`; `swarmd --vehicle NAME` picks one.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from swarmd.core import events as ev
from swarmd.errors import VehicleError
from swarmd.mission import Manifest, Origin
from swarmd.vehicle.autopilot import AutopilotOptions
from swarmd.vehicle.rf import Emitter

VehicleEvent = ev.Arrived | ev.Fix


class Vehicle(Protocol):
    """One drone's airframe and GNSS receiver, on mission time (seconds)."""

    @property
    def position_enu_m(self) -> tuple[float, ...]:
        """Where the vehicle believes it is (its navigation solution), ENU metres."""

    @property
    def poll_interval_s(self) -> float:
        """Mission seconds between polls that can produce something new."""

    def goto(self, target_enu_m: tuple[float, ...]) -> None:
        """Fly to `target_enu_m`; replaces any earlier target."""

    def poll(self, now_s: float) -> list[VehicleEvent]:
        """Advance to mission time `now_s`; the events since the last poll, oldest first."""

    def sense_rf(self, emitter: Emitter, now_s: float) -> None:
        """An emitter appeared, changed or switched off (backends may ignore it)."""


@dataclass(frozen=True)
class VehicleSpec:
    """What any backend needs from the mission, plus the run's options."""

    drone: int
    dim: int
    launch_enu_m: tuple[float, ...]
    cruise_speed_m_s: float
    arrival_tolerance_m: float
    sigma_m: float
    seed: int
    origin: Origin | None = None  # ENU (0, 0, 0) on WGS-84: for backends that need it
    autopilot: AutopilotOptions | None = None  # the run's options for an autopilot backend


VehicleFactory = Callable[[VehicleSpec, random.Random], Vehicle]
VEHICLES: dict[str, VehicleFactory] = {}


def register(name: str, factory: VehicleFactory) -> None:
    """Make a backend available as `--vehicle NAME`."""
    VEHICLES[name] = factory


def spec_for(manifest: Manifest, drone: int, seed: int) -> VehicleSpec:
    """The vehicle spec of `drone` in `manifest`'s mission."""
    return VehicleSpec(
        drone=drone,
        dim=manifest.dim,
        launch_enu_m=manifest.launch_enu_m,
        cruise_speed_m_s=manifest.timing.cruise_speed_m_s,
        arrival_tolerance_m=manifest.timing.arrival_tolerance_m,
        sigma_m=manifest.sigma_m,
        seed=seed,
    )


def make_vehicle(name: str, spec: VehicleSpec) -> Vehicle:
    """Build the backend registered as `name`; VehicleError if there is none."""
    import swarmd.vehicle.kinematic  # noqa: F401 - registers the built-in backend

    factory = VEHICLES.get(name)
    if factory is None:
        known = ", ".join(sorted(VEHICLES)) or "none"
        raise VehicleError(f"unknown vehicle {name!r} (known: {known})")
    return factory(spec, random.Random(spec.seed))
