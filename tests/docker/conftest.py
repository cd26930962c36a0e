"""Real containers on real (bridge) networks: the image, and `swarm run --containers` runs.

Where Docker is missing these tests skip and say why; under CI=true they never
skip: a skip is turned into a failure (`pytest_runtest_makereport`), so a CI host
that cannot run them is caught rather than reported green. The image is built
once per session (`image`, by `swarm deploy build`, which installs debootstrap and
builds the Debian base the first time) and shared by every test. Each run is a
`swarm run DIR --containers --json` subprocess in its own session; the `runs`
fixture SIGKILLs a launcher that outlived its test and removes whatever of its
compose project is left, then fails the test if the launcher itself had left any.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Generator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from launcher.cli import swarm
from launcher.deploy.docker import docker_missing

BUILD_TIMEOUT_S = 1500.0
SCALE = "20"
RUN_TIMEOUT_S = 420.0
PROJECT_LABEL = "com.docker.compose.project"


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "docker: real containers and networks (skip without Docker)")


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(
    item: pytest.Item, call: pytest.CallInfo[None]
) -> Generator[None, Any, None]:
    outcome = yield
    report = outcome.get_result()
    if in_ci() and report.skipped and "tests/docker/" in str(item.path).replace(os.sep, "/"):
        report.outcome = "failed"
        report.longrepr = f"tests/docker must run under CI=true, but skipped: {report.longrepr}"


@pytest.fixture(scope="session")
def image() -> str:
    """The project's image, built (or found up to date) once for the session."""
    missing = docker_missing()
    if missing is not None:
        pytest.skip(f"needs Docker: {missing}")
    built = subprocess.run(
        [sys.executable, "-m", "launcher.cli", "deploy", "build", "--json"],
        capture_output=True,
        text=True,
        timeout=BUILD_TIMEOUT_S,
        check=False,
    )
    assert built.returncode == 0, built.stderr[-3000:]
    report = json.loads(built.stdout)
    print(f"\nimage {report['tag']}: base {report['base']}, built {report['built']}, "
          f"{report['build_s']:.0f} s, {report['size_bytes'] / 1e6:.0f} MB")  # fmt: skip
    return str(report["source_tag"])  # this session's code, whatever is built later


def plan(directory: Path, *, drones: int, dim: int, waypoints: int, faults: int, seed: int) -> Path:
    argv = ["plan", "--out", str(directory), "--drones", str(drones), "--dim", str(dim)]
    argv += ["--waypoints", str(waypoints), "--faults", str(faults), "--seed", str(seed)]
    assert swarm.main(argv) == 0
    return directory


def copy_mission(source: Path, target: Path) -> Path:
    """A private copy of a planned mission (each run writes its own deploy/ and results/)."""
    target.mkdir()
    for name in ("manifest.json", "truth.json"):
        (target / name).write_bytes((source / name).read_bytes())
    (target / "clues").mkdir()
    for clue in (source / "clues").iterdir():
        (target / "clues" / clue.name).write_bytes(clue.read_bytes())
        (target / "clues" / clue.name).chmod(0o600)
    return target


def log_entries(mission: Path, drone: int) -> list[dict[str, Any]]:
    path = mission / "results" / "logs" / f"drone-{drone}.jsonl"
    entries = []
    for line in path.read_text().splitlines() if path.exists() else []:
        with contextlib.suppress(ValueError):
            entries.append(json.loads(line))
    return entries


def project_left(project: str) -> list[str]:
    """Containers and networks docker still has of a compose project."""
    label = f"label={PROJECT_LABEL}={project}"
    found = []
    for argv in (["ps", "-aq", "--filter", label], ["network", "ls", "-q", "--filter", label]):
        listed = subprocess.run(["docker", *argv], capture_output=True, text=True, check=False)
        found += listed.stdout.split()
    return found


@dataclass
class Run:
    mission: Path
    popen: subprocess.Popen[bytes]
    started_at: float

    def processes(self) -> list[dict[str, Any]]:
        path = self.mission / "results" / "processes.json"
        return list(json.loads(path.read_text())) if path.exists() else []

    def project(self) -> str | None:
        listed = self.processes()
        return str(listed[0]["project"]) if listed else None

    def finish(self, timeout_s: float = RUN_TIMEOUT_S) -> tuple[int, dict[str, Any]]:
        code = self.popen.wait(timeout=timeout_s)
        summary = json.loads((self.mission / "results" / "summary.json").read_text())
        return code, summary


@dataclass
class Runs:
    image: str
    started: list[Run] = field(default_factory=list)

    def start(self, mission: Path, *flags: str, faults: list[dict[str, Any]] | None = None) -> Run:
        argv = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--containers"]
        argv += ["--json", "--time-scale", SCALE, *flags]
        if faults is not None:
            schedule = mission / "faults.json"
            schedule.write_text(json.dumps({"faults": faults}))
            argv += ["--faults", str(schedule)]
        # The session's image, as built: code edited mid-session does not rebuild it.
        env = {**os.environ, "GEOSWARM_IMAGE": self.image}
        with (mission.parent / f"{mission.name}.stdout").open("wb") as out:
            popen = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT,
                                     start_new_session=True, env=env)  # fmt: skip
        run = Run(mission, popen, time.monotonic())
        self.started.append(run)
        return run

    def cleanup(self) -> list[str]:
        """Kill what is still running and remove what is left; what the launcher left."""
        left: list[str] = []
        for run in self.started:
            if run.popen.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(run.popen.pid, signal.SIGKILL)
                run.popen.wait()
            project = run.project()
            if project is None:
                continue
            remains = project_left(project)
            left += remains
            for thing in remains:
                subprocess.run(["docker", "rm", "-f", thing], capture_output=True, check=False)
                subprocess.run(["docker", "network", "rm", thing], capture_output=True,
                               check=False)  # fmt: skip
        return left


@pytest.fixture
def runs(image: str) -> Iterator[Runs]:
    started = Runs(image)
    try:
        yield started
    finally:
        left = started.cleanup()
    assert left == [], f"the launcher left containers or networks behind: {left}"


def assert_safe(summary: dict[str, Any]) -> None:
    """No wrong decision at any step, and nobody but a liar excluded by anyone."""
    assert summary["wrong_decisions"] == 0
    for step in summary["steps"]:
        assert step["wrong_decisions"] == 0
        excluded = {drone for drone, _ in step["exclusions"]}
        assert excluded <= set(summary["liars"]), (step["step"], step["exclusions"])
    assert summary["teardown"]["left_behind"] == []


def dropped_after(mission: Path, observers: list[int], victim: int, wall_s: float) -> float | None:
    """Seconds from `wall_s` until the first of `observers` logged a roster without `victim`."""
    times = [
        e["t_wall"]
        for drone in observers
        for e in log_entries(mission, drone)
        if e["event"] == "membership" and e["t_wall"] >= wall_s and victim not in e["alive"]
    ]
    return min(times) - wall_s if times else None
