"""A real mission under a keyless flood and a replayer: it completes, decides right,
nobody looks dead, and what the outsiders sent is counted apart from the insiders.

The flood here is moderate (a few thousand messages per second): the test checks
behaviour, not speed, and must pass on a loaded 2-core machine; the 2 x 10^4/s
figures are benchmarks/flood.py's and benchmarks/outsiders.py's.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarmd import eventlog
from tests.integration.test_swarm_run import MISSION_S, Runs, plan, runs  # noqa: F401

pytestmark = [pytest.mark.integration, pytest.mark.timeout(300)]

# Reasons only an unauthenticated sender (or a replayer) can cause on a screened bus.
OUTSIDER_ONLY = {"bad_mac", "malformed", "unknown_sender", "unknown_phase", "replay", "oversized"}


def test_a_flooded_and_replayed_mission_completes_and_counts_outsiders_apart(
    tmp_path: Path,
    runs: Runs,  # noqa: F811 - the fixture
) -> None:
    mission = plan(tmp_path / "m", drones=5, dim=2, waypoints=2, faults=1, seed=4)
    schedule = tmp_path / "outsiders.json"
    attacks = [
        {"mode": "flood", "rate_hz": 1000, "keys": ["protocol", "liveliness"], "seed": 1},
        {"mode": "replay", "seed": 2},
    ]
    schedule.write_text(json.dumps({"outsiders": attacks}))
    run = runs.start(mission, "--outsiders", str(schedule), "--time-scale", "5")
    code, summary = run.finish(MISSION_S * 2)
    assert code == 0, summary["outcome"]
    assert summary["success"] and summary["wrong_decisions"] == 0
    outsiders, insiders = summary["outsiders"], summary["rejections"]
    assert outsiders.get("bad_mac", 0) > 0  # the flood's forged frames
    assert outsiders.get("replay", 0) > 0  # the replayer's copies
    assert not OUTSIDER_ONLY & set(insiders), insiders
    logs = mission / "results" / "logs"
    for drone in range(5):
        entries = eventlog.read_log(logs / f"drone-{drone}.jsonl")
        [exit_] = eventlog.entries_of(entries, eventlog.Exit)
        assert not OUTSIDER_ONLY & set(exit_.rejections)
        assert sum(exit_.outsiders.values()) > 0
    assert taken_for_dead(logs, drones=5) == 0


def taken_for_dead(logs: Path, *, drones: int) -> int:
    """Membership lines that leave out a roster member before any drone ended."""
    entries = [eventlog.read_log(logs / f"drone-{d}.jsonl") for d in range(drones)]
    ending = (eventlog.Finished, eventlog.Aborted, eventlog.Exit)
    ends = [e.t_wall_s for log in entries for e in log if isinstance(e.record, ending)]
    first_end = min(ends, default=float("inf"))
    return sum(
        1
        for log in entries
        for e in log
        if isinstance(e.record, eventlog.Membership)
        and e.t_wall_s < first_end
        and len(e.record.alive) < drones
    )
