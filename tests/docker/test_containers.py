"""`swarm run --containers`: a mission in containers flies as it does locally, each
drone holds its own clue alone as a non-root user, and the run always tears down.

About 3 minutes on a 2-core machine once the image is built (the first test of the
session builds it: about 3 minutes cold, seconds when it is up to date).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from launcher.cli import swarm
from launcher.deploy.docker import compose_tool
from tests.docker.conftest import (
    Runs,
    assert_safe,
    copy_mission,
    log_entries,
    plan,
    project_left,
)
from tests.integration.conftest import wait_until

pytestmark = [pytest.mark.docker, pytest.mark.timeout(1800)]

START_S = 180.0


@pytest.fixture(scope="module")
def zombie_mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """9 drones, d = 3, 3 waypoints, fault budget 2 (certified), as `swarm demo` plans."""
    return plan(tmp_path_factory.mktemp("m9"), drones=9, dim=3, waypoints=3, faults=2, seed=5)


def test_nine_drones_with_two_zombies_fly_as_they_do_locally(
    zombie_mission: Path, tmp_path: Path, runs: Runs
) -> None:
    mission = copy_mission(zombie_mission, tmp_path / "containers")
    code, summary = runs.start(mission, "--zombies", "2", "--strategy", "collude").finish()
    assert code == 0, summary["outcome"]
    assert summary["success"] and summary["config"]["runner"] == "containers"
    assert len(summary["liars"]) == 2 and summary["honest_finished"] == 7
    assert_safe(summary)
    drones = [p for p in summary["processes"] if p["drone"] is not None]
    assert len(drones) == 9 and all(p["exit_code"] == 0 for p in drones)
    assert all("pid" not in p and p["container"] for p in summary["processes"])
    addresses = [p["addresses"][0] for p in drones]
    assert len(set(addresses)) == 9  # each drone its own host on the project network
    assert (mission / "results" / "mission.png").stat().st_size > 10_000
    # TLS by default: the router listened on tls/ only, and every drone got through it.
    assert "router listening on tls/" in (mission / "results" / "logs" / "router.out").read_text()
    assert (mission / "deploy" / "docker-compose.yml").is_file()
    assert not (mission / "deploy" / "secrets").exists()  # the clue copies went with the run

    local = copy_mission(zombie_mission, tmp_path / "local")
    argv = [sys.executable, "-m", "launcher.cli", "run", str(local), "--json"]
    argv += ["--time-scale", "20", "--zombies", "2", "--strategy", "collude"]
    done = subprocess.run(argv, capture_output=True, timeout=600, check=False)
    there = json.loads((local / "results" / "summary.json").read_text())
    assert done.returncode == 0 and there["success"]
    assert there["liars"] == summary["liars"] and there["honest_total"] == summary["honest_total"]
    for here_step, local_step in zip(summary["steps"], there["steps"], strict=True):
        assert here_step["decided"] == local_step["decided"] == 7


def test_each_drone_reads_its_own_clue_alone_and_sigterm_tears_down(
    zombie_mission: Path, tmp_path: Path, runs: Runs
) -> None:
    mission = copy_mission(zombie_mission, tmp_path / "sigterm")
    run = runs.start(mission)
    wait_until(
        lambda: any(e["event"] == "start" for e in log_entries(mission, 0)), START_S, "drone 0"
    )
    containers = {p["name"]: p["container"] for p in run.processes()}

    def inside(service: str, *argv: str) -> str:
        done = subprocess.run(["docker", "exec", containers[service], *argv],
                              capture_output=True, text=True, check=True)  # fmt: skip
        return done.stdout.strip()

    # Its clue and its own TLS identity (TLS is the containers' default), nobody else's.
    secrets = inside("drone-3", "ls", "/run/secrets").split()
    assert secrets == ["ca.pem", "drone-3-clue", "drone-3.key", "drone-3.pem"]
    assert inside("drone-3", "id", "-u") != "0"
    assert json.loads(inside("drone-3", "cat", "/run/secrets/drone-3-clue"))["drone_id"] == 3
    assert inside("drone-3", "stat", "-c", "%a", "/run/secrets/drone-3.key") == "400"
    assert inside("router", "ls", "/run/secrets").split() == ["ca.pem", "router.key", "router.pem"]
    assert "drone-3.jsonl" in inside("drone-3", "ls", "/logs")
    assert inside("drone-4", "ls", "/logs") == "drone-4.jsonl"  # no other drone's log

    os.killpg(run.popen.pid, signal.SIGTERM)
    code, summary = run.finish()
    assert code == 128 + signal.SIGTERM
    assert summary["ended"] == "interrupted" and not summary["success"]
    project = run.project()
    assert project is not None and project_left(project) == []
    assert summary["teardown"]["left_behind"] == []
    stopped = [p for p in summary["processes"] if p["stopped_by_launcher"]]
    assert {p["name"] for p in stopped} >= {"router", "drone-3"}


def test_a_launcher_killed_outright_takes_its_containers_with_it(
    zombie_mission: Path, tmp_path: Path, runs: Runs
) -> None:
    """SIGKILL leaves the launcher no teardown of its own: its reaper does it, paused
    drone included (`launcher.runner.reaper`)."""
    mission = copy_mission(zombie_mission, tmp_path / "sigkill")
    run = runs.start(mission)
    wait_until(
        lambda: any(e["event"] == "start" for e in log_entries(mission, 0)), START_S, "drone 0"
    )
    containers = {p["name"]: p["container"] for p in run.processes()}
    project = run.project()
    assert project is not None and project_left(project) != []
    subprocess.run(["docker", "pause", containers["drone-3"]], capture_output=True, check=True)
    os.killpg(run.popen.pid, signal.SIGKILL)
    run.popen.wait()
    secrets = mission / "deploy" / "secrets"
    wait_until(lambda: project_left(project) == [] and not secrets.exists(), 120.0, "the reaper")
    # Every container's output is kept, as the launcher's own teardown keeps it.
    saved = {p.name for p in (mission / "results" / "logs").glob("*.out")}
    assert {"router.out", "drone-3.out"} <= saved


def test_the_compose_file_flies_the_mission_by_hand(
    zombie_mission: Path, tmp_path: Path, image: str
) -> None:
    """`swarm deploy compose` and then the compose tool alone, as docs/deploy.md says."""
    mission = copy_mission(zombie_mission, tmp_path / "by-hand")
    write = ["deploy", "compose", str(mission), "--zombies", "2", "--time-scale", "20"]
    assert swarm.main([*write, "--image", image]) == 0
    tool = [*compose_tool(), "--project-name", f"geoswarm-by-hand-{os.getpid()}"]
    tool += ["--file", str(mission / "deploy" / "docker-compose.yml")]

    def drones_running() -> bool:
        listed = subprocess.run([*tool, "ps", "--quiet"], capture_output=True, text=True,
                                check=True).stdout.split()  # fmt: skip
        if not listed:
            return False
        states = subprocess.run(["docker", "inspect", "--format",
                                 "{{index .Config.Labels \"org.geoswarm.role\"}} {{.State.Status}}",
                                 *listed], capture_output=True, text=True, check=True)  # fmt: skip
        return any(line.split() != ["router", "running"] and "running" in line
                   for line in states.stdout.splitlines())  # fmt: skip

    try:
        subprocess.run([*tool, "up", "--detach"], capture_output=True, check=True, timeout=300)
        wait_until(lambda: not drones_running(), 300, "every drone to exit")
    finally:
        subprocess.run([*tool, "down", "--volumes"], capture_output=True, check=False,
                       timeout=300)  # fmt: skip
    exits = [e for i in range(9) for e in log_entries(mission, i) if e["event"] == "exit"]
    assert len(exits) == 9 and all(e["code"] == 0 for e in exits), exits
