"""`swarm run --faults FILE` with local processes: kill, freeze and restart on schedule.

One 7-drone mission (f = 1) at --time-scale 20 with all three faults at once: drone 6
killed as step 1 commits, drone 0 frozen at step 1 and thawed 3 s later, the router
killed at step 2 and restarted 1 s later. About 40 s on a 2-core machine.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from launcher.cli import swarm

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]


def test_kill_freeze_and_restart_on_schedule(tmp_path: Path) -> None:
    mission = tmp_path / "m"
    argv = ["plan", "--out", str(mission), "--drones", "7", "--dim", "2", "--waypoints", "3"]
    assert swarm.main([*argv, "--faults", "1", "--seed", "1"]) == 0
    schedule = tmp_path / "faults.json"
    schedule.write_text(json.dumps({"faults": [
        {"kind": "kill", "drones": [6], "at_step": 1, "at_phase": "commit"},
        {"kind": "freeze", "drones": [0], "at_step": 1, "duration_s": 3},
        {"kind": "restart", "at_step": 2, "duration_s": 1},
    ]}))  # fmt: skip
    run = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--json"]
    done = subprocess.run([*run, "--time-scale", "20", "--faults", str(schedule)],
                          capture_output=True, timeout=200, check=False)  # fmt: skip
    summary = json.loads((mission / "results" / "summary.json").read_text())
    assert done.returncode == 0, (summary["outcome"], done.stderr[-2000:])
    assert summary["wrong_decisions"] == 0 and summary["lost"] == [6]
    kill, freeze, restart = summary["faults"]
    assert kill["applied_step"] == 1 and kill["undone_at_s"] is None
    assert kill["detail"] == "SIGKILL drone(s) [6]"
    assert freeze["undone_at_s"] == pytest.approx(freeze["applied_at_s"] + 3, abs=0.5)
    assert restart["applied_step"] == 2 and restart["undone_at_s"] is not None
    assert summary["router_restarts"] == 1
    assert all(f["error"] is None for f in summary["faults"])
