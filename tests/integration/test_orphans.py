"""A launcher killed with -9 leaves no child behind, not even a stopped one.

The launcher runs in a subprocess; once `results/processes.json` lists what it
started (router, drones, zombie, emitter, outsider), one drone is SIGSTOPped and the launcher is
sent SIGKILL. Every listed pid must then disappear (or be a zombie waiting for init
to reap it): the kernel's PR_SET_PDEATHSIG SIGKILL reaches a stopped process too.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from launcher.cli.swarm import main as swarm
from tests.integration.conftest import STARTUP_S, wait_until

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(sys.platform != "linux", reason="PR_SET_PDEATHSIG is Linux's"),
]


def _alive(pid: int) -> bool:
    """Whether `pid` still runs (a zombie, dead but not yet reaped by init, does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[-1].split()[0] not in ("Z", "X")


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[-1].split()[0]
    except OSError:
        return "gone"


def test_a_stopped_drone_dies_with_a_killed_launcher(tmp_path: Path) -> None:
    mission = tmp_path / "m"
    assert swarm(["plan", "--out", str(mission), "--drones", "5", "--dim", "2"]) == 0
    emitters = tmp_path / "emitters.json"
    emitters.write_text(
        json.dumps(
            {
                "emitters": [
                    {"emitter_id": "jam-1", "kind": "jam", "pos_enu_m": [9e3, 9e3], "range_m": 1.0}
                ]
            }
        )
    )
    outsiders = tmp_path / "outsiders.json"
    outsiders.write_text(json.dumps({"outsiders": [{"mode": "sniff"}]}))
    argv = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--zombies", "1"]
    argv += ["--start-wait", "120", "--emitters", str(emitters), "--outsiders", str(outsiders)]
    out = (tmp_path / "launcher.out").open("wb")
    launcher = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT)
    out.close()
    listing = mission / "results" / "processes.json"
    pids: list[int] = []
    try:
        wait_until(
            lambda: listing.is_file() or launcher.poll() is not None,
            STARTUP_S,
            "the launcher to list its children",
        )
        assert launcher.poll() is None, (tmp_path / "launcher.out").read_text()
        children = json.loads(listing.read_text())
        pids = [int(c["pid"]) for c in children]
        roles = {c["role"] for c in children}
        assert {"router", "drone", "zombie", "emitter", "outsider"} <= roles
        drone = next(int(c["pid"]) for c in children if c["role"] == "drone")
        os.kill(drone, signal.SIGSTOP)
        wait_until(lambda: _state(drone) in ("T", "t"), 10.0, "the drone to stop")
        launcher.kill()
        launcher.wait()
        wait_until(
            lambda: not any(_alive(p) for p in pids),
            30.0,
            f"every child to die: {[(p, _state(p)) for p in pids if _alive(p)]}",
        )
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.wait()
        for pid in pids:  # never leave one behind, even when the test fails
            if _alive(pid):
                os.killpg(pid, signal.SIGKILL)
