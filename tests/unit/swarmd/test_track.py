"""The vehicle recorder (swarmd.track): autopilot states on change, track points
thinned by time and distance, nothing from an autopilot that has no position yet."""

from __future__ import annotations

from pathlib import Path

from swarmd import eventlog as el
from swarmd.track import TRACK_PERIOD_S, TRACK_STEP_M, VehicleRecorder
from swarmd.vehicle.autopilot import AutopilotState, VehicleFault
from tests.fakes.vehicles import FakeClock, PlacedAutopilot, PlacedVehicle


def records(path: Path) -> list[el.Record]:
    return [e.record for e in el.read_log(path)[1:]]


def test_a_kinematic_track_is_thinned_by_time_and_distance(tmp_path: Path) -> None:
    path, clock, vehicle = tmp_path / "d.jsonl", FakeClock(), PlacedVehicle((0.0, 0.0))
    log = el.EventLog(path, 0)
    recorder = VehicleRecorder(vehicle, log, clock=clock)
    recorder.on_telemetry(0.0)  # the first point
    vehicle.position_enu_m = (50.0, 0.0)
    recorder.on_telemetry(1.0)  # too soon after it
    clock.advance(TRACK_PERIOD_S)
    recorder.on_telemetry(2.0)
    clock.advance(TRACK_PERIOD_S)
    vehicle.position_enu_m = (50.0 + TRACK_STEP_M / 2, 0.0)
    recorder.on_telemetry(3.0)  # hovering: no line
    log.close()
    assert records(path) == [el.Position((0.0, 0.0)), el.Position((50.0, 0.0))]
    assert [e.t_mission_s for e in el.read_log(path)[1:]] == [0.0, 2.0]


def test_autopilot_states_are_logged_on_change_with_the_fault_reason(tmp_path: Path) -> None:
    path, clock = tmp_path / "d.jsonl", FakeClock()
    vehicle = PlacedAutopilot((5.0, 5.0, 20.0), autopilot_state=AutopilotState.WAITING_EKF)
    log = el.EventLog(path, 0)
    recorder = VehicleRecorder(vehicle, log, clock=clock)
    recorder.on_telemetry(None)
    recorder.on_telemetry(None)  # no change, no line; no position before the EKF has one
    vehicle.autopilot_state = AutopilotState.FLYING
    recorder.on_telemetry(None)
    clock.advance(TRACK_PERIOD_S)
    vehicle.autopilot_state = AutopilotState.PILOT
    vehicle.fault = VehicleFault("pilot", "the autopilot switched to RTL", final=True)
    vehicle.position_enu_m = (5.0, 30.0, 20.0)
    recorder.on_telemetry(4.0)
    log.close()
    assert records(path) == [
        el.VehicleState("waiting_ekf", ""),
        el.VehicleState("flying", ""),
        el.Position((5.0, 5.0, 20.0)),
        el.VehicleState("pilot", "the autopilot switched to RTL"),
        el.Position((5.0, 30.0, 20.0)),
    ]
