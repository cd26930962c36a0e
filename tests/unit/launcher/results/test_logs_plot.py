"""Drone logs -> DroneRecord (launcher.results.logs) and the mission plot (launcher.results.plot).

Logs are written with the daemon's own `swarmd.eventlog.EventLog`, so these tests
hold the reader to the writer's real format. No sockets, no sleeps.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from rich.console import Console

from launcher.planning.plan import PlanRequest, plan_mission
from launcher.results import plot
from launcher.results.logs import DroneLog, LogTail, read_log
from launcher.results.report import print_table, summarize
from launcher.simulation.simulator import SimConfig, simulate
from swarmd import eventlog as el
from swarmd.core import events as ev
from swarmd.core.messages import DroneId
from swarmd.eventlog import EventLog
from swarmd.mission import Manifest, Truth

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def planned() -> tuple[Manifest, Truth, list[object]]:
    mission = plan_mission(PlanRequest(drones=7, dim=2, seed=3, waypoints=2, faults=1))
    return mission.manifest, mission.truth, list(mission.clues)


def write_mission_log(path: Path, drone: int, *, finish: bool = True) -> None:
    """The records a daemon writes for a two-step mission."""
    log = EventLog(path, drone, wall_clock=lambda: 1000.0)
    ids = tuple(map(DroneId, range(3)))
    log.write(el.Start("m", pid=4242, time_scale=10.0, roster=ids, alive=ids, waited_s=0.5), 0.0)
    log.write(el.PhaseChanged(step=0, attempt=0, phase="fly"), 0.0)
    log.write(el.Fly(step=0, target_enu_m=(10.0, 20.0)), 0.0)
    reports = ((ids[0], (1.0, 2.0)), (ids[1], (3.0, 4.0)), (ids[2], (500.0, 500.0)))
    log.write(el.Abstained(0, 0, "no_support", reports, threshold=3), 30.0)
    log.write(el.Decided(0, 1, (5.0, 6.0), ids[:2], ids[2:], False, reports, threshold=2), 40.0)
    log.write(el.Excluded(step=0, excluded=ids[2], reason="strikes"), 41.0)
    log.write(el.PhaseChanged(step=1, attempt=0, phase="commit"), 41.0)
    log.write(el.Membership(alive=ids[:2]), 42.0)
    log.write(el.Decided(1, 0, (7.0, 8.0), ids[:2], (), True, (), threshold=0), 80.0)
    if finish:
        log.write(el.Finished(waypoint_enu_m=(7.0, 8.0)), 80.0)
        outsiders = {"bad_mac": 7, "replay": drone}
        recovery = {"asks_sent": 1, "commits_vouched": drone}
        exit_ = el.Exit(
            0, "finished", {"stale_step": 3}, queue_overflow=0, outsiders=outsiders,
            recovery=recovery,
        )  # fmt: skip
        log.write(exit_, 81.0)
    log.close()


def test_a_daemon_log_folds_into_a_drone_record(tmp_path: Path) -> None:
    path = tmp_path / "drone-1.jsonl"
    write_mission_log(path, 1)
    log = read_log(path)
    assert (log.drone, log.pid, log.time_scale, log.exit_code) == (1, 4242, 10.0, 0)
    assert log.bad_lines == 0 and log.finished and log.exited
    assert log.rejections == Counter({"stale_step": 3})
    assert log.mission_time_s == 81.0
    assert log.alive == {0, 1} and (log.step, log.phase) == (1, "done")
    assert log.targets == [(0, (10.0, 20.0))]
    # An `excluded` line names the peer in "excluded"; "drone" is the logger, drone 1.
    assert log.exclusions == [(0, ev.Excluded(DroneId(2), "strikes"))]
    record = log.record(liar=False)
    assert record.decisions[0].attempt == 1  # the retry's decision is the one followed
    assert record.decisions[0].reports[2] == (DroneId(2), (500.0, 500.0))
    assert record.decisions[1].adopted and record.finished
    assert log.abstentions[0].reason == "no_support"


def test_records_feed_the_summary_shape(tmp_path: Path, planned: tuple) -> None:  # type: ignore[type-arg]
    manifest, truth, _ = planned
    logs = []
    for drone in range(manifest.drones):
        path = tmp_path / f"drone-{drone}.jsonl"
        write_mission_log(path, drone)
        logs.append(read_log(path).record(liar=drone == 6))
    summary = summarize(manifest, truth, logs, Counter(), {"mode": "run"})
    assert summary["honest_total"] == 6 and summary["liars"] == [6]
    # What the drones refused from outsiders, summed apart from the insiders' rejections.
    n = manifest.drones
    assert summary["outsiders"] == {"bad_mac": 7 * n, "replay": sum(range(n))}
    # The honest drones' recovery of lost messages, summed (drone 6 is the liar).
    assert summary["recovery"] == {"asks_sent": n - 1, "commits_vouched": sum(range(n - 1))}
    assert [s["decided"] for s in summary["steps"]] == [6, 6]


def test_a_truncated_last_line_is_read_once_complete(tmp_path: Path) -> None:
    path = tmp_path / "drone-0.jsonl"
    write_mission_log(path, 0, finish=False)
    line = json.dumps({"t_wall": 1.0, "t_mission": 90.0, "drone": 0, "event": "finished",
                       "waypoint_enu_m": [7.0, 8.0]})  # fmt: skip
    with path.open("a") as out:
        out.write(line[:25])  # the writer is mid-line
    tail = LogTail(path)
    tail.poll()
    assert not tail.log.finished and tail.log.bad_lines == 0
    with path.open("a") as out:
        out.write(line[25:] + "\n")
    assert tail.poll()
    assert tail.log.finished and tail.log.bad_lines == 0


def test_a_killed_writers_half_line_is_counted_not_raised(tmp_path: Path) -> None:
    path = tmp_path / "drone-0.jsonl"
    write_mission_log(path, 0, finish=False)
    with path.open("a") as out:
        out.write('{"t_wall": 1.0, "event": "fini')
    log = read_log(path)
    assert log.bad_lines == 1 and not log.finished
    assert set(log.decisions) == {0, 1}  # everything before it is intact


V = el.SCHEMA_VERSION
HEADER = json.dumps(
    {"t_wall": 1.0, "t_mission": 0.0, "drone": 0, "event": "header", "schema_version": V}
)


@pytest.mark.parametrize(
    ("line", "problem"),
    [
        ("not json", "not JSON"),
        ("[1, 2, 3]", "not a JSON object"),
        ('{"drone": 0}', 'no "event" field'),
        ('{"event": "landed"}', "unknown record kind 'landed'"),
        ('{"event": "decided", "step": "zero"}', "missing field(s) 't_wall'"),
        (
            '{"t_wall": 1.0, "t_mission": 2.0, "drone": 0, "event": "withdrew", "step": "zero",'
            ' "attempt": 0, "reason": "no_fix"}',
            "field 'step': expected an integer, got a string",
        ),
        ('{"event": "excluded", "step": 0}', "missing field(s)"),
        ('{"event": "exit", "code": null}', "missing field(s)"),
    ],
)
def test_malformed_lines_never_raise(line: str, problem: str) -> None:
    log = DroneLog(path="drone-0.jsonl")
    log.feed_line(HEADER)
    log.feed_line(line)
    assert log.bad_lines == 1 and log.lines == 1
    [said] = log.problems
    assert said.startswith("drone-0.jsonl:2: ") and problem in said, said


def test_a_log_of_another_schema_version_is_refused_line_by_line() -> None:
    log = DroneLog(path="drone-0.jsonl")
    log.feed_line(HEADER.replace(f'"schema_version": {V}', f'"schema_version": {V + 1}'))
    log.feed_line(
        '{"t_wall": 1.0, "t_mission": 0.0, "drone": 0, "event": "membership", "alive": [0]}'
    )
    assert log.bad_lines == 2 and log.lines == 0 and not log.alive
    assert f"schema version {V + 1}" in log.problems[0] and f"version {V + 1}" in log.problems[1]


def test_a_missing_log_is_an_empty_one(tmp_path: Path) -> None:
    tail = LogTail(tmp_path / "absent.jsonl")
    assert not tail.poll(final=True)
    assert not tail.log.started and tail.log.drone is None


# ---- the plot ----------------------------------------------------------------------------------


def test_plot_of_a_simulated_3d_mission(tmp_path: Path) -> None:
    mission = plan_mission(PlanRequest(drones=9, dim=3, seed=7, waypoints=2, faults=2))
    outcome = simulate(
        mission.manifest, list(mission.clues), mission.truth, SimConfig(zombies=2, seed=1)
    )
    picture = plot.from_sim(outcome)
    assert picture.dim == 3 and picture.liars == outcome.liars
    assert all(picture.decisions[s] for s in range(2))
    reporters = {d for step in picture.reports for d, _ in step}
    assert outcome.liars <= reporters  # the liars' points are drawn (and marked)
    path = plot.render(picture, tmp_path / "mission.png")
    assert path.read_bytes()[:8] == PNG_MAGIC


def test_plot_from_logs_leaves_out_liars_and_lost_drones(
    tmp_path: Path,
    planned: tuple,  # type: ignore[type-arg]
) -> None:
    manifest, truth, _ = planned
    logs = {}
    for drone in range(manifest.drones):
        write_mission_log(tmp_path / f"drone-{drone}.jsonl", drone)
        logs[DroneId(drone)] = read_log(tmp_path / f"drone-{drone}.jsonl")
    liars, lost = frozenset({DroneId(2)}), frozenset({DroneId(5)})
    picture = plot.from_logs(manifest, truth, logs, liars=liars, lost=lost)
    assert len(picture.decisions[0]) == manifest.drones - 2
    # Reports are the union over honest solvers, each distinct point once.
    assert sorted(d for d, _ in picture.reports[0]) == [0, 1, 2]
    path = plot.render(picture, tmp_path / "mission.png")
    assert path.read_bytes()[:8] == PNG_MAGIC


def test_the_table_shows_routine_drops_apart_from_refusals() -> None:
    summary = {
        "mission_id": "m",
        "steps": [],
        "honest_total": 0,
        "honest_finished": 0,
        "success": True,
        "outcome": "success",
        "wrong_decisions": 0,
        "error_bound_m": 1.0,
        "rejections": {"bad_mac": 2, "duplicate": 3, "stale_step": 41},
    }
    console = Console(record=True, width=200)
    print_table(summary, console)
    text = console.export_text()
    assert "dropped as late or repeated (normal traffic): duplicate=3, stale_step=41" in text
    assert "refused messages: bad_mac=2" in text
    print_table(summary | {"rejections": {"stale_step": 1}}, console)
    text = console.export_text()
    assert "refused messages: none" in text and "outsiders" not in text
    print_table(summary | {"outsiders": {"bad_mac": 9, "replay": 2}}, console)
    assert "refused from outsiders (unauthenticated, replays): bad_mac=9, replay=2" in (
        console.export_text()
    )


def test_the_table_names_the_excluded_drones_by_reason_at_terminal_width() -> None:
    step: dict[str, Any] = {"step": 2, "decided": 7, "max_error_m": 1.0, "median_error_m": 1.0}
    step |= {"wrong_decisions": 0, "outliers": [5, 7]}
    step["exclusions"] = [[5, "strikes"], [7, "strikes"], [3, "equivocation"]]
    summary = {
        "mission_id": "m",
        "steps": [step],
        "honest_total": 7,
        "honest_finished": 7,
        "success": True,
        "outcome": "success",
        "wrong_decisions": 0,
        "error_bound_m": 1.0,
        "rejections": {},
    }
    console = Console(record=True, width=80)
    print_table(summary, console)
    text = console.export_text()
    assert "5,7 (strikes);" in text and "(equivocation)" in text
    assert "…" not in text  # wrapped, never cut short
