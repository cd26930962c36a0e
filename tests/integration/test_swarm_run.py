"""`swarm run`, `swarm demo` and `swarm-adversary zombie` as real processes on 127.0.0.1.

Each mission test starts `swarm run DIR --json` as a subprocess in its own session
(as a user's shell would), disturbs it (kill -9 a drone, SIGSTOP one, kill the
router, Ctrl-C the launcher) by pids from DIR/results/processes.json, and checks the
exit code and summary.json. The `runs` fixture kills the launcher's group and, if
the launcher could not clean up after itself, every process it had started.

Missions are small and flown at --time-scale 20, so the module takes about two
minutes on a 2-core machine; deadlines are generous and every wait polls.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from adversary import cli as adversary_cli
from launcher import cli
from launcher.runner.local import DRONE_NICE
from swarmd import eventlog
from tests.integration.conftest import wait_until

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]

SCALE = "20"
MISSION_S = 150.0  # wall deadline for one small mission, start-up included
START_S = 60.0


# ---- harness -------------------------------------------------------------------------------


def plan(directory: Path, *, drones: int, dim: int, waypoints: int, faults: int, seed: int) -> Path:
    argv = ["plan", "--out", str(directory), "--drones", str(drones), "--dim", str(dim)]
    argv += ["--waypoints", str(waypoints), "--faults", str(faults), "--seed", str(seed)]
    assert cli.main(argv) == 0
    return directory


@pytest.fixture(scope="module")
def mission_2d(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """7 drones, d = 2, 3 waypoints, f = 1 (certified): re-flown by several tests."""
    return plan(tmp_path_factory.mktemp("m2d"), drones=7, dim=2, waypoints=3, faults=1, seed=1)


def log_events(mission: Path, drone: int) -> list[dict[str, Any]]:
    """A drone's log so far, each line read through the schema (`swarmd.eventlog`)."""
    path = mission / "results" / "logs" / f"drone-{drone}.jsonl"
    if not path.exists() or b"\n" not in path.read_bytes():
        return []  # not started, or not one whole line written yet
    return [eventlog.to_json(entry) for entry in eventlog.read_log(path)]


def at_step(mission: Path, drone: int, step: int, phase: str) -> bool:
    return any(
        e["event"] == "phase" and e["step"] == step and e["phase"] == phase
        for e in log_events(mission, drone)
    )


def pid_alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")  # a zombie awaiting its reaper is gone


def processes_naming(text: str) -> list[int]:
    """Live pids whose command line mentions `text` (the mission directory)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            with contextlib.suppress(OSError):
                cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
                if text in cmdline and pid_alive(int(entry.name)):
                    found.append(int(entry.name))
    return found


@dataclass
class Run:
    mission: Path
    popen: subprocess.Popen[bytes]

    def processes(self) -> list[dict[str, Any]]:
        path = self.mission / "results" / "processes.json"
        return list(json.loads(path.read_text())) if path.exists() else []

    def pid_of(self, name: str) -> int:
        return next(int(p["pid"]) for p in self.processes() if p["name"] == name)

    def honest(self) -> list[int]:
        return [int(p["drone"]) for p in self.processes() if p["role"] == "drone"]

    def started(self) -> bool:
        drones = [p for p in self.processes() if p["drone"] is not None]
        return bool(drones) and all(
            any(e["event"] == "start" for e in log_events(self.mission, int(p["drone"])))
            for p in drones
        )

    def finish(self, timeout_s: float = MISSION_S) -> tuple[int, dict[str, Any]]:
        code = self.popen.wait(timeout=timeout_s)
        summary = json.loads((self.mission / "results" / "summary.json").read_text())
        return code, summary


@dataclass
class Runs:
    started: list[Run] = field(default_factory=list)

    def start(self, mission: Path, *flags: str) -> Run:
        with (mission.parent / f"{mission.name}.stdout").open("wb") as out:
            argv = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--json"]
            popen = subprocess.Popen(
                [*argv, "--time-scale", SCALE, *flags],
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        run = Run(mission, popen)
        self.started.append(run)
        return run

    def cleanup(self) -> None:
        for run in self.started:
            if run.popen.poll() is not None:
                continue  # it exited, so it reaped its own children
            with contextlib.suppress(ProcessLookupError):
                os.killpg(run.popen.pid, signal.SIGKILL)
            run.popen.wait()
            for proc in run.processes():
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(int(proc["pid"]), signal.SIGKILL)


@pytest.fixture
def runs() -> Iterator[Runs]:
    started = Runs()
    try:
        yield started
    finally:
        started.cleanup()


def copy_mission(source: Path, target: Path) -> Path:
    """A private copy of a planned mission (each run writes its own results/)."""
    target.mkdir()
    for name in ("manifest.json", "truth.json", "authority.json"):  # emitters need authority
        (target / name).write_bytes((source / name).read_bytes())
    (target / "clues").mkdir()
    for clue in (source / "clues").iterdir():
        (target / "clues" / clue.name).write_bytes(clue.read_bytes())
    return target


def assert_safe(summary: dict[str, Any]) -> None:
    """No wrong decision at any step, and nobody but a liar excluded by anyone."""
    assert summary["wrong_decisions"] == 0
    for step in summary["steps"]:
        assert step["wrong_decisions"] == 0
        excluded = {drone for drone, _ in step["exclusions"]}
        assert excluded <= set(summary["liars"]), (step["step"], step["exclusions"])


# ---- missions --------------------------------------------------------------------------------


def test_seven_honest_drones_in_2d(mission_2d: Path, tmp_path: Path, runs: Runs) -> None:
    mission = copy_mission(mission_2d, tmp_path / "honest")
    code, summary = runs.start(mission).finish()
    assert code == 0, summary["outcome"]
    assert summary["success"] and summary["mode"] == "run"
    assert summary["honest_finished"] == summary["honest_total"] == 7
    assert_safe(summary)
    drones = [p for p in summary["processes"] if p["role"] == "drone"]
    assert len({p["pid"] for p in drones}) == 7  # seven distinct OS processes
    assert all(p["exit_code"] == 0 for p in drones)
    assert summary["startup_s"] > 0
    assert (mission / "results" / "mission.png").stat().st_size > 10_000
    assert all((mission / "results" / "logs" / f"drone-{i}.jsonl").exists() for i in range(7))


def test_drones_that_lose_frames_on_purpose_still_fly_the_mission_safely(
    mission_2d: Path, tmp_path: Path, runs: Runs
) -> None:
    """The test aid `--test-drop-fraction`: every drone's intake loses a seeded share of
    the frames it receives, as a lossy radio would, over real Zenoh."""
    mission = copy_mission(mission_2d, tmp_path / "lossy")
    code, summary = runs.start(mission, "--test-drop-fraction", "0.02", "--seed", "3").finish()
    assert_safe(summary)
    dropped = summary["rejections"].get("test_dropped", 0)
    assert dropped > 0, summary["rejections"]
    exits = [e for d in range(7) for e in log_events(mission, d) if e["event"] == "exit"]
    assert sum(e["rejections"].get("test_dropped", 0) for e in exits) == dropped
    assert code == 0 and summary["success"], summary["outcome"]


@pytest.fixture(scope="module")
def mission_5_steps(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """As `mission_2d`, with 5 waypoints: more to lose, so that relays are sure to be due."""
    return plan(tmp_path_factory.mktemp("m5"), drones=7, dim=2, waypoints=5, faults=1, seed=1)


def test_lost_frames_are_recovered_over_zenoh_with_a_silent_liar_at_the_budget(
    mission_5_steps: Path, tmp_path: Path, runs: Runs
) -> None:
    """The recovery of swarmd.core.recovery over real Zenoh: at 12 % loss in every intake
    and a silent liar at the budget, the honest drones ask for what they lost, answer and
    relay, vouch for lost commitments, and finish.

    Relays answer only an asker's second ask of an attempt, which comes when the owner's
    answer too was lost, so how many there are is chance. At 8 % and 3 waypoints they
    numbered 2-3 a run, and a CI run on 2026-12-24 had none (its 8 asks were all
    answered at the first); here six runs had 2-10 (mean 6)."""
    mission = copy_mission(mission_5_steps, tmp_path / "recovering")
    flags = ["--test-drop-fraction", "0.12", "--seed", "5", "--zombies", "1"]
    code, summary = runs.start(mission, *flags, "--strategy", "withhold").finish()
    assert_safe(summary)
    recovery = summary["recovery"]
    assert recovery.get("asks_sent", 0) > 0 and recovery.get("answers_sent", 0) > 0, recovery
    assert recovery.get("copies_relayed", 0) > 0, recovery  # third drones quote their copies
    honest = [d for d in range(7) if d not in summary["liars"]]
    exits = [e for d in honest for e in log_events(mission, d) if e["event"] == "exit"]
    asked = sum(e["recovery"].get("asks_sent", 0) for e in exits)
    assert asked == recovery["asks_sent"]  # the summary sums the drones' own counts
    assert code == 0 and summary["success"], summary["outcome"]


def test_ten_drones_in_3d_with_certified_zombies(tmp_path: Path, runs: Runs) -> None:
    mission = plan(tmp_path / "m3d", drones=10, dim=3, waypoints=3, faults=2, seed=2)
    run = runs.start(mission, "--zombies", "2", "--strategy", "tangent", "--topology", "peer")
    code, summary = run.finish()
    assert code == 0, summary["outcome"]
    assert len(summary["liars"]) == 2 and summary["honest_total"] == 8
    assert_safe(summary)
    zombies = [p for p in summary["processes"] if p["role"] == "zombie"]
    assert sorted(p["drone"] for p in zombies) == summary["liars"]


def test_zombies_over_the_budget_abort_and_never_follow_a_fake(
    mission_2d: Path, tmp_path: Path, runs: Runs
) -> None:
    mission = copy_mission(mission_2d, tmp_path / "over")
    code, summary = runs.start(mission, "--zombies", "3", "--strategy", "collude").finish()
    assert code == 1
    assert summary["outcome"] == "aborted" and summary["aborted_at_steps"]
    assert_safe(summary)


# ---- faults --------------------------------------------------------------------------------


def niceness(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[16])


def test_kill_9_of_a_drone_mid_step(mission_2d: Path, tmp_path: Path, runs: Runs) -> None:
    mission = copy_mission(mission_2d, tmp_path / "kill")
    run = runs.start(mission)
    wait_until(run.started, START_S, "every drone to start")
    # The router keeps the launcher's priority, and the drones it serves are below
    # it (launcher.runner.local.DRONE_NICE), so that it is not starved behind them.
    router = niceness(run.pid_of("router"))
    assert router == niceness(run.popen.pid)
    drones = {niceness(run.pid_of(f"drone-{d}")) for d in run.honest()}
    assert drones == {min(19, router + DRONE_NICE)} and DRONE_NICE > 0
    victim = run.honest()[-1]
    wait_until(lambda: at_step(mission, victim, 1, "commit"), MISSION_S, "step 1 commits")
    os.kill(run.pid_of(f"drone-{victim}"), signal.SIGKILL)
    code, summary = run.finish()
    assert code == 0, summary["outcome"]
    assert summary["lost"] == [victim]
    assert summary["honest_finished"] == summary["honest_total"] == 6
    assert_safe(summary)


def test_sigstop_of_a_drone_drops_it_by_lease(mission_2d: Path, tmp_path: Path, runs: Runs) -> None:
    mission = copy_mission(mission_2d, tmp_path / "stop")
    run = runs.start(mission)
    wait_until(run.started, START_S, "every drone to start")
    victim = run.honest()[0]
    wait_until(lambda: at_step(mission, victim, 1, "fly"), MISSION_S, "step 1")
    frozen = run.pid_of(f"drone-{victim}")
    os.kill(frozen, signal.SIGSTOP)
    code, summary = run.finish()
    assert code == 0, summary["outcome"]
    assert summary["lost"] == [victim]
    assert_safe(summary)
    others = [d for d in range(7) if d != victim]
    dropped = [
        e for e in log_events(mission, others[0]) if e["event"] == "membership"
    ]  # its peers saw the frozen drone's token go
    assert any(victim not in e["alive"] for e in dropped)
    assert not pid_alive(frozen)


def test_router_killed_mid_mission_is_restarted(
    mission_2d: Path, tmp_path: Path, runs: Runs
) -> None:
    mission = copy_mission(mission_2d, tmp_path / "router")
    run = runs.start(mission)
    wait_until(run.started, START_S, "every drone to start")
    wait_until(lambda: at_step(mission, 0, 1, "fly"), MISSION_S, "step 1")
    os.kill(run.pid_of("router"), signal.SIGKILL)
    code, summary = run.finish()
    assert code == 0, summary["outcome"]
    assert summary["router_restarts"] >= 1
    assert summary["lost"] == []
    assert_safe(summary)


def lonely_point(mission: Path, step: int) -> tuple[int, list[float], float]:
    """The drone whose point at `step` (true waypoint + its clue) is farthest from every
    other drone's, that point, and the distance to the nearest other."""
    truth = json.loads((mission / "truth.json").read_text())
    base = truth["waypoints_enu_m"][step - 1]
    points = {}
    for clue_file in (mission / "clues").iterdir():
        clue = json.loads(clue_file.read_text())
        offset = clue["steps"][step]["offset_enu_m"]
        points[int(clue["drone_id"])] = [b + o for b, o in zip(base, offset, strict=True)]

    def nearest(drone: int) -> float:
        return min(math.dist(points[drone], p) for d, p in points.items() if d != drone)

    drone = max(points, key=nearest)
    return drone, points[drone], nearest(drone)


def test_a_jammed_drone_withdraws_and_the_others_decide_without_it(
    mission_2d: Path, tmp_path: Path, runs: Runs
) -> None:
    mission = copy_mission(mission_2d, tmp_path / "jam")
    victim, point, clearance = lonely_point(mission, step=1)
    reach = 15.0  # the decided waypoint is within a few metres of the true one
    assert clearance > 3 * reach, "the planned geometry no longer leaves room for one jammer"
    jammer = {"emitter_id": "jam-1", "kind": "jam", "pos_enu_m": point, "range_m": reach}
    emitters = tmp_path / "emitters.json"
    emitters.write_text(json.dumps({"emitters": [jammer]}))
    code, summary = runs.start(mission, "--emitters", str(emitters)).finish()
    assert code == 0, summary["outcome"]
    assert_safe(summary)
    withdrew = [
        (e["step"], e["reason"]) for e in log_events(mission, victim) if e["event"] == "withdrew"
    ]
    assert withdrew == [(1, "no_fix")]  # jammed at step 1 only: its other points are clear
    assert summary["honest_finished"] == summary["honest_total"] == 7
    others = [d for d in range(7) if d != victim]
    assert not any(e["event"] == "withdrew" for d in others for e in log_events(mission, d))
    [process] = [p for p in summary["processes"] if p["role"] == "emitter"]
    assert process["name"] == "emitter-jam-1" and process["stopped_by_launcher"]
    assert process["exit_code"] == 128 + signal.SIGTERM  # it switched itself off first
    assert summary["config"]["emitters"][0]["emitter_id"] == "jam-1"


def test_ctrl_c_leaves_no_process_and_no_port(mission_2d: Path, tmp_path: Path, runs: Runs) -> None:
    mission = copy_mission(mission_2d, tmp_path / "ctrlc")
    run = runs.start(mission, "--zombies", "1", "--strategy", "random")
    wait_until(run.started, START_S, "every drone to start")
    pids = [int(p["pid"]) for p in run.processes()]
    router_argv = next(p["argv"] for p in run.processes() if p["role"] == "router")
    port = int(router_argv[router_argv.index("--listen") + 1].rsplit(":", 1)[1])
    os.kill(run.popen.pid, signal.SIGINT)
    assert run.popen.wait(timeout=30) == 128 + signal.SIGINT
    assert [pid for pid in pids if pid_alive(pid)] == []
    assert processes_naming(str(mission)) == []
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))  # nobody listens on the router's port any more
    summary = json.loads((mission / "results" / "summary.json").read_text())
    assert summary["ended"] == "interrupted" and not summary["success"]


# ---- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "/nonexistent/mission"],
        ["run", "{m}", "--zombies", "99"],
        ["run", "{m}", "--from-step", "7"],
        ["run", "{m}", "--time-scale", "0"],
        ["run", "{m}", "--time-scale", "nan"],
        ["run", "{m}", "--strategy", "nonsense"],
        ["run", "{m}", "--topology", "mesh"],
        ["run", "{m}", "--timeout", "-1"],
        ["run", "{m}", "--emitters", "/nonexistent/emitters.json"],
        ["run", "{m}", "--test-drop-fraction", "1.0"],
        ["run", "{m}", "--test-drop-fraction", "nan"],
        ["demo", "--time-scale", "x"],
    ],
)
def test_bad_input_to_swarm_run_is_exit_2(
    argv: list[str], mission_2d: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main([a.replace("{m}", str(mission_2d)) for a in argv]) == 2
    assert capsys.readouterr().err.strip()  # one clear line, no traceback
    assert not (mission_2d / "results" / "processes.json").exists()


JAM = {"emitter_id": "j", "kind": "jam", "pos_enu_m": [1.0, 2.0], "range_m": 5.0}


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("not json", "not valid json"),
        ('{"emitters": [{"emitter_id": "j"}]}', "kind"),
        (json.dumps({"emitters": [JAM | {"on": False}]}), "starts switched on"),
        (json.dumps({"emitters": [JAM | {"colour": "red"}]}), "colour"),
        (json.dumps({"emitters": [JAM | {"pos_enu_m": [1.0, 2.0, 3.0]}]}), "position must be 2"),
        (json.dumps({"emitters": [JAM | {"kind": "spoof"}]}), "needs a drift"),
        (json.dumps({"emitters": [JAM | {"range_m": 0}]}), "range must be a positive"),
        (json.dumps({"emitters": [JAM, JAM]}), "distinct"),
    ],
)
def test_a_bad_emitters_file_is_exit_2_before_anything_starts(
    content: str, needle: str, mission_2d: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "emitters.json"
    path.write_text(content)
    assert cli.main(["run", str(mission_2d), "--emitters", str(path)]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err
    assert not (mission_2d / "results" / "processes.json").exists()


ZOMBIE = ["zombie", "--strategy", "collude", "--manifest", "{m}/manifest.json", "--clue", "{c}"]
JAMMER = ["emitter", "--kind", "jam", "--id", "j", "--range", "5"]
JAMMER += ["--manifest", "{m}/manifest.json", "--pos", "1,2"]


def swap(argv: list[str], flag: str, value: str) -> list[str]:
    """`argv` with the value after `flag` replaced."""
    at = argv.index(flag) + 1
    return [*argv[:at], value, *argv[at + 1 :]]


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["zombie"],
        ["zombie", "--strategy", "collude", "--manifest", "{m}/manifest.json"],
        [*ZOMBIE[:2], "bogus", *ZOMBIE[3:]],
        [*ZOMBIE, "--from-step", "9"],
        [*ZOMBIE, "--coalition", "1,x"],
        [*ZOMBIE, "--coalition", "42"],
        [*ZOMBIE, "--time-scale", "-3"],
        [*ZOMBIE[:4], "{m}/truth.json", *ZOMBIE[5:]],
        [*ZOMBIE[:6], "{m}/clues/nonexistent.json"],
        ["emitter", "--kind", "jam", "--id", "j", "--pos", "1,2", "--range", "5"],
        swap(JAMMER, "--pos", "1,2,3"),  # a 3-D point in a 2-D mission
        swap(JAMMER, "--range", "-5"),
        [*JAMMER, "--drift", "1,1"],  # a jammer does not drift
        [*JAMMER, "--for", "0"],
        [*JAMMER, "--period", "nan"],
        [*JAMMER, "--bogus"],
        swap(JAMMER, "--kind", "spoof"),  # a spoofer needs --drift
        swap(JAMMER, "--id", "a/b"),
        swap(JAMMER, "--manifest", "{m}/truth.json"),
        [*JAMMER, "--zenoh-connect", "bogus"],
    ],
)
def test_bad_input_to_swarm_adversary_is_exit_2(
    argv: list[str], mission_2d: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    clue = mission_2d / "clues" / "drone-0.json"
    filled = [a.replace("{m}", str(mission_2d)).replace("{c}", str(clue)) for a in argv]
    assert adversary_cli.main(filled) == 2
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err
