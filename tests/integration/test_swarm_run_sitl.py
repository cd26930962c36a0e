"""`swarm run --vehicle ardupilot --sitl $GEOSWARM_ARDUCOPTER`: a 3-drone mission on
real ArduCopter SITL instances that the launcher starts and stops (only where one is
installed: CI has none, so this skips). Run with `-s` to see the wall times."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from launcher.runner import sitl
from swarmd import eventlog as el
from swarmd.core.messages import DroneId

BINARY = os.environ.get("GEOSWARM_ARDUCOPTER", "")
pytestmark = pytest.mark.skipif(
    not BINARY, reason="GEOSWARM_ARDUCOPTER is not set to an arducopter SITL binary"
)
DRONES = 3


@pytest.fixture(scope="module")
def small_mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """3 drones, d = 2, K = 2, on circles small enough for a copter's few minutes."""
    out = tmp_path_factory.mktemp("sitl-mission")
    argv = ["-m", "launcher.cli", "plan", "--out", str(out), "--drones", str(DRONES)]
    argv += ["--dim", "2", "--waypoints", "2", "--seed", "5", "--faults", "0"]
    argv += ["--radius-min", "60", "--radius-max", "150", "--force"]
    subprocess.run([sys.executable, *argv], check=True, capture_output=True, timeout=120)
    return out


@pytest.mark.integration
def test_three_drones_fly_a_mission_on_sitl_instances_the_launcher_starts(
    small_mission: Path,
) -> None:
    if not all(
        sitl.port_free(p, socket.SOCK_STREAM)
        for i in range(DRONES)
        for p in sitl.ports_of(DroneId(i))[0]
    ):
        pytest.skip("something on this machine holds the ports of SITL instances 0-2")
    argv = [sys.executable, "-m", "launcher.cli", "run", str(small_mission), "--json"]
    argv += ["--vehicle", "ardupilot", "--sitl", BINARY]
    started = time.monotonic()
    done = subprocess.run(argv, capture_output=True, timeout=600, check=False)
    wall_s = time.monotonic() - started
    assert done.returncode == 0, done.stderr.decode(errors="replace")[-3000:]
    summary = json.loads(done.stdout)
    assert summary["success"] and summary["config"]["vehicle"] == "ardupilot"
    results = small_mission / "results"
    for i in range(DRONES):
        entries = el.read_log(results / "logs" / f"drone-{i}.jsonl")
        states = [r.state for r in el.entries_of(entries, el.VehicleState)]
        assert {"waiting_ekf", "armed", "flying"} <= set(states) and states[-1] == "landing"
        assert summary["tracks"][str(i)]["flown_m"] > 100.0
        assert (results / "sitl" / f"drone-{i}" / "eeprom.bin").is_file()  # ran in its own
    pids = [p["pid"] for p in summary["processes"] if p["role"] == "sitl"]
    assert len(pids) == DRONES
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    for i in range(DRONES):
        tcp, udp = sitl.ports_of(DroneId(i))
        assert all(sitl.port_free(p, socket.SOCK_STREAM) for p in tcp)
        assert sitl.port_free(udp, socket.SOCK_DGRAM)
    print(
        f"\nreal SITL, {DRONES} drones: {wall_s:.1f} s wall in all, start-up (every drone "
        f"airborne and started) {summary['startup_s']:.1f} s, "
        f"mission {summary['mission_time_s']:.0f} mission s"
    )
