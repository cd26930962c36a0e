"""The vehicle in the event log: its autopilot's state and the track it flew.

`VehicleRecorder` writes a `vehicle` record whenever an autopilot's state changes
(waiting for its EKF, armed, flying, landed, lost, a pilot in charge): the progress
view of `swarm run` shows it. And it writes a `position` record at most every
TRACK_PERIOD_S wall seconds, only once the vehicle has moved TRACK_STEP_M since the
last one, so a hovering drone adds no lines: the flown track of the summary and plot.

`swarmd` drives it (through `swarmd.observers`): while the autopilot prepares, before
the mission clock starts; from the daemon's telemetry timer while the mission runs;
and once more after the on-finish action.
Positions are recorded for every vehicle; states only for an autopilot.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from swarmd import eventlog
from swarmd.eventlog import EventLog
from swarmd.vehicle.autopilot import AutopilotState, AutopilotVehicle
from swarmd.vehicle.base import Vehicle

TRACK_PERIOD_S = 0.5  # wall
TRACK_STEP_M = 1.0
# Before the EKF has a position the autopilot's estimate is no place at all.
_NO_POSITION = frozenset({AutopilotState.CONNECTING, AutopilotState.WAITING_EKF})
_WITH_REASON = frozenset({AutopilotState.LOST, AutopilotState.PILOT})


class VehicleRecorder:
    """Writes the vehicle's state changes and track points to `log` (module doc)."""

    def __init__(
        self,
        vehicle: Vehicle,
        log: EventLog,
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.vehicle, self.log, self.clock = vehicle, log, clock
        self.autopilot = vehicle if isinstance(vehicle, AutopilotVehicle) else None
        self._state: AutopilotState | None = None
        self._last_pos: tuple[float, ...] | None = None
        self._next_point_s = -math.inf

    def on_telemetry(self, now_s: float | None) -> None:
        """Record what changed; `now_s` is the mission time (None: the clock is not
        running, before the mission or after it: the log's last time is kept)."""
        state = self._record_state(now_s)
        if state in _NO_POSITION:
            return
        wall = self.clock()
        if wall < self._next_point_s:
            return
        pos = tuple(float(x) for x in self.vehicle.position_enu_m)
        if self._last_pos is not None and math.dist(pos, self._last_pos) < TRACK_STEP_M:
            return
        self._last_pos, self._next_point_s = pos, wall + TRACK_PERIOD_S
        self.log.write(eventlog.Position(pos), now_s)

    def _record_state(self, now_s: float | None) -> AutopilotState | None:
        if self.autopilot is None:
            return None
        state = self.autopilot.autopilot_state
        if state is not self._state:
            self._state = state
            fault = self.autopilot.fault
            reason = fault.reason if fault is not None and state in _WITH_REASON else ""
            self.log.write(eventlog.VehicleState(state.value, reason), now_s)
        return state


__all__ = ["TRACK_PERIOD_S", "TRACK_STEP_M", "VehicleRecorder"]
