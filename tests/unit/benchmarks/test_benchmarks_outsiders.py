"""benchmarks/outsiders.py's verdicts on the issue's targets, from made-up runs (no swarm)."""

from __future__ import annotations

import runpy
from pathlib import Path
from typing import Any

SCRIPT = Path(__file__).resolve().parents[3] / "benchmarks" / "outsiders.py"
targets = runpy.run_path(str(SCRIPT))["targets"]


def run(success: bool, wall_s: float, rss_mib: float, **extra: Any) -> dict[str, Any]:
    return {
        "success": success,
        "outcome": "success" if success else "aborted",
        "wrong_decisions": 0,
        "wall_s": wall_s,
        "drone_peak_rss_mib": {"max": rss_mib},
        "outsiders": [],
        **extra,
    }


def flooder(hz: float) -> list[dict[str, Any]]:
    return [{"name": "flood", "connected": True, "achieved_hz": hz}]


def test_all_met() -> None:
    runs = {
        "undisturbed": run(True, 30.0, 60.0),
        "flood": run(True, 33.0, 80.0, outsiders=flooder(21000.0)),
        "tls": run(True, 50.0, 60.0, outsiders=[{"connected": False}] * 7),
    }
    verdict = targets(runs)
    assert all(t["met"] for t in verdict.values()), verdict
    assert verdict["flood_wall_ratio"]["value"] == 1.1


def test_an_aborted_flood_run_has_no_ratios_and_misses() -> None:
    runs = {
        "undisturbed": run(True, 30.0, 60.0),
        "flood": run(False, 29.0, 61.0, outsiders=flooder(14000.0)),
        "tls": run(True, 50.0, 60.0, outsiders=[{"connected": False}, {"connected": True}]),
    }
    verdict = targets(runs)
    assert verdict["flood_wall_ratio"] == {"value": None, "met": False}
    assert verdict["flood_rss_ratio"] == {"value": None, "met": False}
    assert not verdict["mission_completes"]["met"]
    assert not verdict["flood_rate_achieved_hz"]["met"]
    assert not verdict["tls_refused_at_connect"]["met"]
    assert verdict["zero_wrong_decisions"]["met"]
