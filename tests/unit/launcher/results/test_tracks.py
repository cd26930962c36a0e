"""The flown tracks and the autopilots' states from the drones' logs: folded by
DroneLog, summed up for summary.json, drawn on the plot, counted in the live view."""

from __future__ import annotations

from pathlib import Path

import pytest
from rich.console import Console

from launcher.planning.plan import PlanRequest, plan_mission
from launcher.results import plot
from launcher.results.logs import read_log
from launcher.results.report import track_summary
from launcher.runner.local import SwarmSpec
from launcher.runner.view import ProgressView, vehicle_states
from swarmd import eventlog as el
from swarmd.core.messages import DroneId

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def write_flight(path: Path, drone: int, points: list[tuple[float, ...]], last: str) -> None:
    """An autopilot's log: waiting for its EKF, then flying `points`, then `last`."""
    log = el.EventLog(path, drone, wall_clock=lambda: 1000.0)
    log.write(el.VehicleState("waiting_ekf", ""), 0.0)
    log.write(el.VehicleState("flying", ""), 0.0)
    for k, point in enumerate(points):
        log.write(el.Position(point), 10.0 * k)
    reason = "the autopilot switched to RTL" if last == "pilot" else ""
    log.write(el.VehicleState(last, reason), 10.0 * len(points))
    log.close()


def test_a_log_folds_its_track_and_its_autopilot_state(tmp_path: Path) -> None:
    path = tmp_path / "drone-0.jsonl"
    write_flight(path, 0, [(0.0, 0.0), (30.0, 40.0), (30.0, 100.0)], "pilot")
    log = read_log(path)
    assert log.track == [(0.0, (0.0, 0.0)), (10.0, (30.0, 40.0)), (20.0, (30.0, 100.0))]
    assert (log.vehicle_state, log.vehicle_reason) == ("pilot", "the autopilot switched to RTL")
    summary = track_summary({DroneId(0): log.track, DroneId(1): []}, {DroneId(0): "pilot"})
    assert summary == {
        "0": {"points": 3, "flown_m": 110.0, "first_enu_m": [0.0, 0.0],
              "last_enu_m": [30.0, 100.0], "vehicle": "pilot"},
        "1": {"points": 0, "flown_m": 0.0, "first_enu_m": None, "last_enu_m": None,
              "vehicle": None},
    }  # fmt: skip


@pytest.mark.parametrize("dim", [2, 3])
def test_the_plot_draws_every_drones_track(tmp_path: Path, dim: int) -> None:
    mission = plan_mission(PlanRequest(drones=5, dim=dim, seed=3, waypoints=2, faults=0))
    logs = {}
    for drone in range(5):
        path = tmp_path / f"drone-{drone}.jsonl"
        write_flight(path, drone, [(0.0,) * dim, (float(drone),) * dim, (50.0,) * dim], "landing")
        logs[DroneId(drone)] = read_log(path)
    picture = plot.from_logs(mission.manifest, mission.truth, logs, liars=frozenset({DroneId(4)}))
    assert [d for d, _ in picture.tracks] == list(range(5))
    assert picture.tracks[1][1] == ((0.0,) * dim, (1.0,) * dim, (50.0,) * dim)
    path = plot.render(picture, tmp_path / "mission.png")
    assert path.read_bytes()[:8] == PNG_MAGIC


def test_the_live_view_counts_the_autopilots_by_state(tmp_path: Path) -> None:
    mission = plan_mission(PlanRequest(drones=5, dim=2, seed=3, waypoints=2, faults=0))
    states = ["flying", "flying", "waiting_ekf", "lost", "flying"]
    logs = {}
    for drone, state in enumerate(states):
        path = tmp_path / f"drone-{drone}.jsonl"
        write_flight(path, drone, [(0.0, 0.0)], state)
        logs[DroneId(drone)] = read_log(path)
    assert vehicle_states(logs) == "flying 3, [red]lost 1[/], waiting_ekf 1"
    spec = SwarmSpec(tmp_path, tmp_path, tmp_path, drones=5, zombies={})
    view = ProgressView(Console(file=None, width=200), mission.manifest, spec)
    assert view.status(logs, 0) == "flying 3, [red]lost 1[/], waiting_ekf 1"  # before start
    kinematic = {d: read_log(tmp_path / "none.jsonl") for d in logs}
    assert vehicle_states(kinematic) == ""
