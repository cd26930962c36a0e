"""Fault schedules (launcher.runner.faults): what a file may say, and when each fault fires.

The checks run against a planned manifest; the scheduler runs on a FakeClock with
hand-written actions that record what they were asked to do. No sockets, no sleeps.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from launcher.cli import swarm
from launcher.planning.plan import PlanRequest, plan_mission, write_mission
from launcher.runner.faults import (
    PHASE_RANK,
    Fault,
    Group,
    Scheduler,
    check_schedule,
    load_schedule,
    swarm_progress,
)
from swarmd.errors import ConfigError, SwarmError
from swarmd.mission import Manifest
from tests.fakes.vehicles import FakeClock

DRONES = 7


@pytest.fixture(scope="module")
def manifest() -> Manifest:
    return plan_mission(PlanRequest(drones=DRONES, dim=2, seed=3, waypoints=3, faults=1)).manifest


def schedule_file(tmp_path: Path, *faults: dict[str, Any]) -> Path:
    path = tmp_path / "faults.json"
    path.write_text(json.dumps({"faults": list(faults)}))
    return path


EVERY_KIND = [
    {"kind": "kill", "drones": [3], "at_step": 1, "at_phase": "commit"},
    {"kind": "freeze", "drones": [4], "at_s": 20, "duration_s": 10},
    {"kind": "restart", "at_step": 1, "duration_s": 2},
    {"kind": "isolate", "drones": [5], "at_step": 1, "duration_s": 15},
    {
        "kind": "partition",
        "groups": [{"name": "big", "drones": [0, 1, 2, 3, 4]}, {"name": "small", "drones": [5, 6]}],
        "at_step": 1,
        "duration_s": 30,
    },
    {"kind": "netem", "drones": [0, 1], "at_s": 0, "delay_ms": 100, "jitter_ms": 20,
     "loss_pct": 5},
]  # fmt: skip


def test_a_schedule_of_every_kind_loads_for_containers(tmp_path: Path, manifest: Manifest) -> None:
    schedule = load_schedule(schedule_file(tmp_path, *EVERY_KIND), manifest, runner="containers")
    assert [f.kind for f in schedule.faults] == [f["kind"] for f in EVERY_KIND]
    assert [g.name for g in schedule.partition] == ["big", "small"]
    assert schedule.netem_drones == {0, 1}


@pytest.mark.parametrize("kind", ["isolate", "partition", "netem"])
def test_the_local_runner_refuses_network_faults_by_name(
    tmp_path: Path, manifest: Manifest, kind: str
) -> None:
    entry = next(f for f in EVERY_KIND if f["kind"] == kind)
    with pytest.raises(ConfigError, match=rf"faults\[0\] \({kind}\): the local runner cannot"):
        load_schedule(schedule_file(tmp_path, entry), manifest, runner="local")


def test_the_local_runner_takes_kill_freeze_and_restart(tmp_path: Path, manifest: Manifest) -> None:
    path = schedule_file(tmp_path, *EVERY_KIND[:3])
    assert len(load_schedule(path, manifest, runner="local").faults) == 3


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ({"kind": "kill", "drones": [1]}, "exactly one of at_step and at_s"),
        ({"kind": "kill", "drones": [1], "at_s": 1, "at_step": 0}, "exactly one of"),
        ({"kind": "kill", "drones": [1], "at_step": 3}, r"at_step must be in \[0, 2\]"),
        ({"kind": "kill", "drones": [1], "at_s": -1}, "at_s must be >= 0"),
        ({"kind": "kill", "drones": [1], "at_s": 1, "duration_s": 5}, "a kill has no duration"),
        ({"kind": "freeze", "drones": [1], "at_s": 1, "duration_s": -1}, "duration_s must be"),
        ({"kind": "kill", "at_s": 1}, "needs a list of drones"),
        ({"kind": "restart", "drones": [1], "at_s": 1}, "takes no drones"),
        ({"kind": "kill", "drones": [7], "at_s": 1}, r"no such drone\(s\) \[7\]"),
        ({"kind": "kill", "drones": [1, 1], "at_s": 1}, "listed twice"),
        ({"kind": "netem", "drones": [1], "at_s": 1}, "needs a delay or a loss"),
        ({"kind": "netem", "drones": [1], "at_s": 1, "delay_ms": 5, "jitter_ms": 9}, "jitter"),
        ({"kind": "netem", "drones": [1], "at_s": 1, "loss_pct": 100}, r"loss_pct in \[0, 100\)"),
        ({"kind": "kill", "drones": [1], "at_s": 1, "loss_pct": 5}, "belong to netem only"),
        (
            {"kind": "partition", "at_s": 1, "groups": [{"name": "a", "drones": [0, 1, 2]}]},
            "two or more groups",
        ),
        (
            {"kind": "partition", "at_s": 1, "groups": [
                {"name": "a", "drones": [0, 1, 2]}, {"name": "b", "drones": [3, 4, 5]}]},
            "each in exactly one group",
        ),
        (
            {"kind": "partition", "at_s": 1, "groups": [
                {"name": "a b", "drones": [0, 1, 2]}, {"name": "c", "drones": [3, 4, 5, 6]}]},
            "group names",
        ),
    ],
)  # fmt: skip
def test_a_bad_entry_is_refused_by_its_index_and_reason(
    tmp_path: Path, manifest: Manifest, entry: dict[str, Any], message: str
) -> None:
    with pytest.raises(ConfigError, match=message) as caught:
        load_schedule(schedule_file(tmp_path, entry), manifest, runner="containers")
    assert f"{tmp_path / 'faults.json'}: faults[0]" in str(caught.value)


def test_unknown_keys_kinds_and_files_are_refused(tmp_path: Path, manifest: Manifest) -> None:
    typo = {"kind": "kill", "drones": [1], "at_step": 0, "druation_s": 3}
    with pytest.raises(ConfigError, match=r"unknown key\(s\) druation_s"):
        load_schedule(schedule_file(tmp_path, typo), manifest, runner="containers")
    with pytest.raises(ConfigError, match="must be one of"):
        load_schedule(schedule_file(tmp_path, {"kind": "nuke", "at_s": 0}), manifest,
                      runner="containers")  # fmt: skip
    with pytest.raises(ConfigError, match="schedule is empty"):
        load_schedule(schedule_file(tmp_path), manifest, runner="containers")
    with pytest.raises(ConfigError, match="no such file"):
        load_schedule(tmp_path / "absent.json", manifest, runner="local")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ConfigError, match="not valid json"):
        load_schedule(tmp_path / "broken.json", manifest, runner="local")


def test_one_partition_per_schedule(manifest: Manifest) -> None:
    split = check_schedule(
        (Fault("partition", at_s=1.0, groups=(Group("a", (0, 1, 2, 3)), Group("b", (4, 5, 6)))),),
        manifest,
        runner="containers",
    ).faults[0]
    with pytest.raises(ConfigError, match="at most one partition"):
        check_schedule((split, split), manifest, runner="containers")


@dataclass
class RecordingActions:
    """Remembers every apply and undo; `fail` names kinds whose apply raises."""

    calls: list[tuple[str, str]] = field(default_factory=list)
    fail: frozenset[str] = frozenset()

    def apply(self, fault: Fault) -> str:
        if fault.kind in self.fail:
            raise SwarmError("docker said no")
        self.calls.append(("apply", fault.kind))
        return f"applied {fault.kind}"

    def undo(self, fault: Fault) -> str:
        self.calls.append(("undo", fault.kind))
        return f"undone {fault.kind}"


def scheduler(manifest: Manifest, *faults: Fault, fail: frozenset[str] = frozenset()) -> Any:
    clock = FakeClock(0.0)
    actions = RecordingActions(fail=fail)
    s = Scheduler(check_schedule(faults, manifest, runner="containers"), actions, clock)
    s.start()
    return s, actions, clock


def at(step: int, phase: str) -> tuple[int, int]:
    return (step, PHASE_RANK[phase])


def test_a_timed_fault_fires_at_its_time_and_ends_after_its_duration(manifest: Manifest) -> None:
    s, actions, clock = scheduler(manifest, Fault("freeze", at_s=5.0, duration_s=3.0, drones=(2,)))
    s.tick(at(0, "fly"))
    clock.advance(4.9)
    s.tick(at(0, "fly"))
    assert actions.calls == []
    clock.advance(0.2)
    s.tick(at(0, "fly"))
    assert actions.calls == [("apply", "freeze")] and s.revives()
    clock.advance(3.0)
    s.tick(at(0, "fly"))
    assert actions.calls == [("apply", "freeze"), ("undo", "freeze")] and not s.revives()
    [record] = s.report()
    assert record["applied_at_s"] == pytest.approx(5.1)
    assert record["undone_at_s"] == pytest.approx(8.1)
    assert record["detail"] == "applied freeze; undone freeze" and record["error"] is None


def test_a_step_fault_fires_when_the_swarm_reaches_its_phase(manifest: Manifest) -> None:
    s, actions, _ = scheduler(manifest, Fault("kill", at_step=1, at_phase="commit", drones=(3,)))
    for progress in (at(0, "decide"), at(1, "fly"), at(1, "measure")):
        s.tick(progress)
    assert actions.calls == []
    s.tick(at(1, "reveal"))  # a poll may see a later phase first: it still fires, once
    s.tick(at(2, "fly"))
    assert actions.calls == [("apply", "kill")]
    assert s.report()[0]["applied_step"] == 1
    s.finish()
    assert actions.calls == [("apply", "kill")]  # a killed drone stays down


def test_a_restart_ends_even_without_a_duration_and_finish_undoes_the_rest(
    manifest: Manifest,
) -> None:
    s, actions, clock = scheduler(
        manifest, Fault("restart", at_s=0.0), Fault("isolate", at_s=0.0, drones=(1,))
    )
    s.tick(at(0, "fly"))
    s.tick(at(0, "fly"))
    assert actions.calls == [("apply", "restart"), ("apply", "isolate"), ("undo", "restart")]
    clock.advance(100.0)
    s.tick(at(0, "fly"))
    s.finish()
    assert actions.calls[-1] == ("undo", "isolate")
    assert s.report()[1]["undone_at_s"] == 100.0


def test_a_failed_apply_is_recorded_and_never_retried(manifest: Manifest) -> None:
    s, actions, _ = scheduler(
        manifest, Fault("isolate", at_s=0.0, drones=(1,)), fail=frozenset({"isolate"})
    )
    s.tick(at(0, "fly"))
    s.tick(at(0, "fly"))
    s.finish()
    assert actions.calls == []
    assert s.report()[0]["error"] == "apply: docker said no"


def test_the_swarm_progress_is_its_furthest_drone() -> None:
    assert swarm_progress([]) == (0, -1)
    assert swarm_progress([(0, "launch", False), (1, "commit", False), (1, "fly", False)]) == (
        1,
        PHASE_RANK["commit"],
    )
    assert swarm_progress([(0, "fly", False), (2, "done", True)])[0] > 2


@pytest.mark.parametrize("runner_flags", [[], ["--containers"]])
def test_swarm_run_refuses_a_bad_schedule_before_anything_starts(
    tmp_path: Path, runner_flags: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    mission = tmp_path / "m"
    write_mission(mission, plan_mission(PlanRequest(drones=5, dim=2, seed=3, waypoints=2)))
    local_only = {"kind": "isolate", "drones": [1], "at_step": 0}
    bad = local_only if not runner_flags else {"kind": "kill", "drones": [1], "at_s": 1,
                                               "duration_s": 2}  # fmt: skip
    path = schedule_file(tmp_path, bad)
    assert swarm.main(["run", str(mission), "--faults", str(path), *runner_flags]) == 2
    err = capsys.readouterr().err
    assert err.startswith("swarm run: error: --faults") and "faults[0]" in err
    assert not (mission / "results").exists()
