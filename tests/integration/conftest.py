"""Real processes and real Zenoh on 127.0.0.1: helpers and the `integration` marker.

Everything here is built for a loaded 2-core machine: every wait polls against a
generous deadline, and every child process is killed (SIGKILL, then reaped) when its
test ends, whatever happened.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from swarmd.core.messages import DroneId
from swarmd.transport import keys
from swarmd.transport.session_config import zenoh_config
from swarmd.transport.zenoh_bus import ZenohBus

STARTUP_S = 60.0  # a Python process importing numpy and zenoh on a busy machine


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "integration: real processes and real Zenoh on loopback")


def free_port() -> int:
    """A TCP port nobody listens on right now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def wait_until(condition: Callable[[], bool], timeout_s: float, what: str) -> float:
    """Poll `condition` every 10 ms until it holds; the seconds it took. Fails at timeout."""
    started = time.monotonic()
    while not condition():
        if time.monotonic() - started > timeout_s:
            pytest.fail(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.01)
    return time.monotonic() - started


@dataclass
class Processes:
    """Spawns fresh Python processes (`sys.executable -m ...`) and always kills them."""

    workdir: Path
    children: list[subprocess.Popen[bytes]] = field(default_factory=list)

    def spawn(self, name: str, *argv: str) -> subprocess.Popen[bytes]:
        out = (self.workdir / f"{name}.out").open("wb")
        proc = subprocess.Popen(
            [sys.executable, *argv], stdout=out, stderr=subprocess.STDOUT, cwd=self.workdir
        )
        out.close()
        self.children.append(proc)
        return proc

    def output(self, name: str) -> str:
        return (self.workdir / f"{name}.out").read_text(errors="replace")

    def router(self, name: str, port: int) -> subprocess.Popen[bytes]:
        """`swarm router` on `port`, once it has printed that it listens."""
        proc = self.spawn(
            name, "-m", "launcher.cli", "router", "--listen", endpoint(port), "--no-multicast"
        )
        wait_until(
            lambda: "router listening on" in self.output(name) or proc.poll() is not None,
            STARTUP_S,
            f"{name} to listen",
        )
        assert proc.poll() is None, self.output(name)
        return proc

    def swarmd(self, mission: Path, drone: int, port: int, *extra: str) -> subprocess.Popen[bytes]:
        return self.spawn(
            f"drone-{drone}",
            "-m",
            "swarmd.cli",
            "--manifest",
            str(mission / "manifest.json"),
            "--clue",
            str(mission / "clues" / f"drone-{drone}.json"),
            "--zenoh-connect",
            endpoint(port),
            "--no-multicast",
            "--log",
            str(self.workdir / f"drone-{drone}.jsonl"),
            *extra,
        )

    def kill_all(self) -> None:
        for proc in self.children:
            if proc.poll() is None:
                proc.kill()  # SIGKILL works on a SIGSTOPped process too
            proc.wait(timeout=30)


@pytest.fixture
def procs(tmp_path: Path) -> Iterator[Processes]:
    p = Processes(tmp_path)
    try:
        yield p
    finally:
        p.kill_all()


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 5-drone, d = 2, K = 2 mission planned by `swarm plan` in its own process."""
    out = tmp_path_factory.mktemp("mission")
    argv = ["-m", "launcher.cli", "plan", "--out", str(out), "--drones", "5", "--dim", "2"]
    argv += ["--waypoints", "2", "--seed", "11", "--faults", "0", "--force"]
    subprocess.run([sys.executable, *argv], check=True, capture_output=True, timeout=120)
    return out


@dataclass
class Observers:
    """In-test ZenohBus clients of a mission; closed when the test ends."""

    buses: list[ZenohBus] = field(default_factory=list)

    def open(self, mission_id: str, drone: int, port: int) -> ZenohBus:
        config = zenoh_config("client", connect=[endpoint(port)], multicast=False)
        subscriptions = [keys.all_messages(mission_id)]
        bus = ZenohBus.open(config, mission_id, DroneId(drone), subscriptions, open_timeout_s=30)
        self.buses.append(bus)
        return bus


@pytest.fixture
def observers() -> Iterator[Observers]:
    o = Observers()
    try:
        yield o
    finally:
        for bus in o.buses:
            bus.close()
