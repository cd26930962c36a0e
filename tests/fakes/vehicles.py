"""Hand-written vehicles for the observers' tests: one that is only where it is told,
and an autopilot whose state and fault the test sets."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from swarmd.vehicle.autopilot import AutopilotState, VehicleFault
from swarmd.vehicle.base import VehicleEvent
from swarmd.vehicle.rf import Emitter


@dataclass
class FakeClock:
    """A wall clock that moves only when the test says so."""

    now_s: float = 100.0

    def __call__(self) -> float:
        return self.now_s

    def advance(self, dt_s: float) -> None:
        self.now_s += dt_s


@dataclass
class PlacedVehicle:
    """A `Vehicle` that is wherever the test puts it (`position_enu_m`)."""

    position_enu_m: tuple[float, ...] = (0.0, 0.0, 0.0)
    poll_interval_s: float = 0.1
    targets: list[tuple[float, ...]] = field(default_factory=list)

    def goto(self, target_enu_m: tuple[float, ...]) -> None:
        self.targets.append(target_enu_m)

    def poll(self, now_s: float) -> list[VehicleEvent]:
        return []

    def sense_rf(self, emitter: Emitter, now_s: float) -> None:
        pass


@dataclass
class PlacedAutopilot(PlacedVehicle):
    """A `PlacedVehicle` that is also an `AutopilotVehicle` in the state the test sets."""

    autopilot_state: AutopilotState = AutopilotState.CONNECTING
    fault: VehicleFault | None = None
    ready: bool = False
    clock_drift_s: float | None = None
    autopilot_time_s: float | None = None

    def prepare(self, timeout_s: float, should_stop: Callable[[], bool]) -> bool:
        return self.ready

    def finish(self) -> None:
        self.autopilot_state = AutopilotState.LANDING

    def close(self) -> None:
        pass
