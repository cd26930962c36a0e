"""Faults that only containers and networks have, scheduled with `swarm run --faults`.

A 7-drone, d = 2 mission (f = 1, threshold T = 5) flown at --time-scale 20 in
containers, one fault schedule per test: docker kill and docker pause of a drone,
a restart of the router, one drone cut off the network for a while, a 5 / 2
partition, and netem on every drone. Each must end with no wrong decision; where
enough honest drones remain, the mission completes. The summary's fault records
say when each fault was applied and undone; the drones' logs say when their peers
noticed. About 7 minutes on a 2-core machine.
"""

from __future__ import annotations

import statistics
from pathlib import Path
from typing import Any

import pytest

from tests.docker.conftest import (
    Runs,
    assert_safe,
    copy_mission,
    dropped_after,
    log_entries,
    plan,
)

pytestmark = [pytest.mark.docker, pytest.mark.timeout(1800)]

DRONES = 7
LEASE_S = 1.0


@pytest.fixture(scope="module")
def mission7(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return plan(tmp_path_factory.mktemp("m7"), drones=DRONES, dim=2, waypoints=3, faults=1, seed=1)


def fly(
    source: Path,
    target: Path,
    runs: Runs,
    faults: list[dict[str, Any]] | None,
    *flags: str,
) -> tuple[Path, int, dict[str, Any]]:
    mission = copy_mission(source, target)
    code, summary = runs.start(mission, *flags, faults=faults).finish()
    if faults is not None:
        assert [f["error"] for f in summary["faults"]] == [None] * len(faults), summary["faults"]
        assert all(f["applied_at_s"] is not None for f in summary["faults"])
    return mission, code, summary


def decided(step: dict[str, Any]) -> set[int]:
    """The honest drones that hold a decision for `step` (summary.json lists all)."""
    return {int(d) for d, decision in step["decisions"].items() if decision is not None}


def flight_s(mission: Path) -> float:
    """Wall seconds from the last drone's start to the last drone's exit."""
    entries = [e for d in range(DRONES) for e in log_entries(mission, d)]
    started = max(e["t_wall"] for e in entries if e["event"] == "start")
    return float(max(e["t_wall"] for e in entries if e["event"] == "exit") - started)


def commit_phases_s(mission: Path) -> dict[tuple[int, int, int], float]:
    """Wall seconds from entering `commit` to entering `reveal`, by (drone, step, attempt)."""
    spans = {}
    for drone in range(DRONES):
        entered: dict[tuple[int, int, str], float] = {}
        for e in log_entries(mission, drone):
            if e["event"] == "phase":
                entered.setdefault((e["step"], e["attempt"], e["phase"]), e["t_wall"])
        for (step, attempt, phase), t in entered.items():
            if phase == "commit" and (step, attempt, "reveal") in entered:
                spans[(drone, step, attempt)] = entered[(step, attempt, "reveal")] - t
    return spans


def others(*excluded: int) -> list[int]:
    return [d for d in range(DRONES) if d not in excluded]


def test_docker_kill_mid_step_drops_the_drone_at_once(
    mission7: Path, tmp_path: Path, runs: Runs
) -> None:
    kill = {"kind": "kill", "drones": [6], "at_step": 1, "at_phase": "commit"}
    mission, code, summary = fly(mission7, tmp_path / "kill", runs, [kill])
    assert code == 0, summary["outcome"]
    assert summary["lost"] == [6] and summary["honest_finished"] == 6
    assert_safe(summary)
    victim = next(p for p in summary["processes"] if p["name"] == "drone-6")
    assert victim["exit_code"] == 137 and not victim["stopped_by_launcher"]
    detected = dropped_after(mission, others(6), 6, summary["faults"][0]["applied_wall_s"])
    assert detected is not None and detected < 2.0  # its TCP link closes: no lease to wait


def test_docker_pause_drops_the_drone_within_about_the_lease(
    mission7: Path, tmp_path: Path, runs: Runs
) -> None:
    freeze = {"kind": "freeze", "drones": [0], "at_step": 1}
    mission, code, summary = fly(mission7, tmp_path / "pause", runs, [freeze])
    assert code == 0, summary["outcome"]
    assert summary["lost"] == [0] and summary["honest_finished"] == 6
    assert_safe(summary)
    detected = dropped_after(mission, others(0), 0, summary["faults"][0]["applied_wall_s"])
    assert detected is not None and detected < LEASE_S + 3.0


def test_a_router_restart_mid_mission_is_rejoined_by_every_drone(
    mission7: Path, tmp_path: Path, runs: Runs
) -> None:
    # Killed as step 1 starts and started again at once. A router container takes a
    # few seconds to be back (docker start, then Python and zenoh), while the drones
    # publish into the void: at time scale 10 the step's retries outlast that.
    restart = {"kind": "restart", "at_step": 1, "at_phase": "fly", "duration_s": 0.0}
    mission, code, summary = fly(mission7, tmp_path / "restart", runs, [restart],
                                 "--time-scale", "10")  # fmt: skip
    assert code == 0, summary["outcome"]
    assert summary["honest_finished"] == DRONES and summary["router_restarts"] == 1
    assert_safe(summary)
    back = summary["faults"][0]["undone_wall_s"]
    for drone in range(DRONES):
        # A client keeps its view while its router is gone, so the roster may never
        # have changed; it must be whole at the end, and the drone must have decided
        # after the router came back.
        entries = log_entries(mission, drone)
        rosters = [e["alive"] for e in entries if e["event"] == "membership"]
        assert sorted(rosters[-1]) == list(range(DRONES)), (drone, rosters[-1])
        assert any(e["event"] == "decided" and e["t_wall"] > back for e in entries), drone


def test_a_drone_cut_off_for_a_step_never_decides_on_a_stale_view(
    mission7: Path, tmp_path: Path, runs: Runs
) -> None:
    isolate = {"kind": "isolate", "drones": [3], "at_step": 1, "duration_s": 4.0}
    mission, code, summary = fly(mission7, tmp_path / "isolate", runs, [isolate])
    assert_safe(summary)  # the cut-off drone is honest: its decisions are counted too
    assert summary["lost"] == []
    for step in summary["steps"]:
        assert decided(step) >= set(others(3))  # the rest go on
    cut = summary["faults"][0]
    detected = dropped_after(mission, others(3), 3, cut["applied_wall_s"])
    assert detected is not None and detected < LEASE_S + 3.0
    # It either rejoined and finished, or stayed out and aborted: never a third way.
    entries = log_entries(mission, 3)
    finished = any(e["event"] == "finished" for e in entries)
    aborted = any(e["event"] == "aborted" for e in entries)
    assert finished != aborted
    assert code == (0 if finished else 1), summary["outcome"]
    # Nobody saw it publish under a step it was not at, nor had cause to exclude it.
    assert "future_step" not in summary["rejections"]
    assert all(step["exclusions"] == [] for step in summary["steps"])


def test_a_partition_lets_the_majority_go_on_and_the_minority_hold(
    mission7: Path, tmp_path: Path, runs: Runs
) -> None:
    groups = [{"name": "big", "drones": [0, 1, 2, 3, 4]}, {"name": "small", "drones": [5, 6]}]
    split = {"kind": "partition", "groups": groups, "at_step": 1, "duration_s": 60.0}
    mission, code, summary = fly(mission7, tmp_path / "partition", runs, [split])
    assert_safe(summary)
    assert summary["threshold"] == 5  # the big side is at the threshold, the small below
    for step in summary["steps"][1:]:
        assert decided(step) == {0, 1, 2, 3, 4}
    for drone in (5, 6):
        entries = log_entries(mission, drone)
        assert any(e["event"] == "phase" and e["phase"] == "hold" for e in entries)
        assert [e["step"] for e in entries if e["event"] == "aborted"] == [1]
        assert not any(e["event"] == "decided" and e["step"] >= 1 for e in entries)
    assert code == 1 and summary["aborted_at_steps"] == [1]


def test_netem_on_every_drone_slows_the_mission_but_it_completes(
    mission7: Path, tmp_path: Path, runs: Runs
) -> None:
    clean_dir, code, clean = fly(mission7, tmp_path / "clean", runs, None)
    assert code == 0 and clean["success"]
    degrade = {"kind": "netem", "drones": list(range(DRONES)), "at_s": 0.0, "delay_ms": 100.0,
               "jitter_ms": 20.0, "loss_pct": 5.0}  # fmt: skip
    slow_dir, code, slow = fly(mission7, tmp_path / "netem", runs, [degrade])
    assert code == 0, slow["outcome"]
    assert slow["success"] and slow["honest_finished"] == DRONES
    assert_safe(slow)
    assert "netem" in slow["faults"][0]["detail"] or "NFQUEUE" in slow["faults"][0]["detail"]
    flights = {name: flight_s(m) for name, m in (("clean", clean_dir), ("netem", slow_dir))}
    # Every commitment reaches its peers 80-120 ms late: the commit phase, which ends
    # once every live member's commitment is in, shows it. Compared drone by drone and
    # step by step: which drones pass through `commit` at all (a late one may adopt
    # instead) differs between two flights, and the median of one flight's spans against
    # the other's moved by 29-117 ms in three runs where the paired median moved by 90-191.
    clean_spans, slow_spans = commit_phases_s(clean_dir), commit_phases_s(slow_dir)
    both = clean_spans.keys() & slow_spans.keys()
    later = statistics.median(slow_spans[k] - clean_spans[k] for k in both)
    print(f"\nfirst start to last exit, wall s: {flights}; commit phase later by {later:.3f} s")
    assert len(both) >= DRONES  # at least a step's worth of commit phases in both flights
    assert later > 0.05
