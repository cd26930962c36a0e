"""An ArduPilotVehicle joined to a FakeArduCopter in memory, on one fake clock.

`Rig.sleep(dt)` is the vehicle's `sleep`: it advances the fake wall clock and steps
the stand-in, whose simulated time is the wall clock times `rate` (1: a SITL that
keeps up). `prepare` and `fly` drive the vehicle as `swarmd` and its daemon would,
with mission time starting when the preparation ends. No socket, no real sleep.
"""

from __future__ import annotations

from collections.abc import Callable

from swarmd.core import events as ev
from swarmd.mission import Origin
from swarmd.vehicle.ardupilot import ArduPilotTiming, ArduPilotVehicle
from swarmd.vehicle.autopilot import AutopilotOptions
from swarmd.vehicle.base import VehicleEvent, VehicleSpec
from swarmd.vehicle.mavlink_link import MemoryLink, memory_link_pair
from tests.fakes.arducopter import FakeArduCopter, FakeConfig

URL = "tcp:127.0.0.1:5760"


class Rig:
    """One vehicle and its stand-in (see the module docstring)."""

    def __init__(
        self,
        config: FakeConfig | None = None,
        *,
        dim: int = 2,
        options: AutopilotOptions | None = None,
        origin: Origin | None = None,
        timing: ArduPilotTiming | None = None,
        rate: float = 1.0,
        tolerance_m: float = 1.0,
    ) -> None:
        self.wall_s = 0.0
        self.rate = rate
        self.ours, self.theirs = memory_link_pair()
        self.copter = FakeArduCopter(self.theirs, config or FakeConfig(ekf_ready_s=6.0))
        self.notes: list[str] = []
        self.opened = 0
        spec = VehicleSpec(
            drone=0,
            dim=dim,
            launch_enu_m=(0.0,) * dim,
            cruise_speed_m_s=10.0,
            arrival_tolerance_m=tolerance_m,
            sigma_m=0.5,
            seed=1,
            origin=origin or Origin(*self.copter.config.home),
            autopilot=options or AutopilotOptions(URL),
        )
        self.vehicle = ArduPilotVehicle(
            spec,
            link_opener=self.open,
            clock=lambda: self.wall_s,
            sleep=self.sleep,
            note=self.notes.append,
            timing=timing,
        )
        self.t0_s = 0.0

    def open(self, url: str) -> MemoryLink:
        self.opened += 1
        return self.ours

    def sleep(self, dt_s: float) -> None:
        self.wall_s += dt_s
        self.copter.step(self.wall_s * self.rate)

    def prepare(self, timeout_s: float = 120.0) -> bool:
        ok = self.vehicle.prepare(timeout_s)
        self.t0_s = self.wall_s
        return ok

    @property
    def now_s(self) -> float:
        """Mission time: wall seconds since the preparation ended."""
        return self.wall_s - self.t0_s

    def fly(
        self,
        seconds: float,
        dt_s: float = 0.05,
        until: Callable[[list[VehicleEvent]], bool] = lambda events: False,
    ) -> list[VehicleEvent]:
        """Poll every `dt_s` for `seconds` (or until `until(events)`); the events."""
        events: list[VehicleEvent] = []
        end_s = self.wall_s + seconds
        while self.wall_s < end_s and not until(events):
            self.sleep(dt_s)
            events += self.vehicle.poll(self.now_s)
        return events

    def commands_sent(self, command: int) -> list[tuple[float, ...]]:
        """The parameters of every COMMAND_LONG `command` the vehicle sent."""
        return [
            (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
            for m in self.ours.sent
            if m.get_type() == "COMMAND_LONG" and m.command == command
        ]


def arrivals(events: list[VehicleEvent]) -> list[ev.Arrived]:
    return [e for e in events if isinstance(e, ev.Arrived)]


def fixes(events: list[VehicleEvent]) -> list[ev.Fix]:
    return [e for e in events if isinstance(e, ev.Fix)]
