"""Smoke run of benchmarks/flood_capacity.py: a real router, two drones' intakes, an
honest probe and a small keyless flood. No timed assertions: it checks that the script
still measures the intake (honest frames pass, the flood is refused by reason) and
reports every figure docs/security.md quotes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "flood_capacity.py"


def test_a_small_flood_is_screened_and_the_probe_gets_through() -> None:
    argv = [sys.executable, str(SCRIPT), "--listeners", "2", "--rate", "500"]
    done = subprocess.run(
        [*argv, "--seconds", "2", "--probe-hz", "20"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    document = json.loads(done.stdout)
    assert document["flood"]["sent"] > 0 and document["probes_sent"] > 0
    listeners = document["listeners"]
    assert [r["drone"] for r in listeners] == [0, 1]
    for report in listeners:
        # The probe's frames carry real MACs and pass; the forgeries do not.
        assert report["probes_received"] > 0
        assert report["refused"].get("bad_mac", 0) > 0
        assert report["screened"] >= report["passed"] + report["refused"]["bad_mac"]
        assert report["cpu_per_sample_us"] > 0
        assert report["probe_delay_ms"]["p50"] <= report["probe_delay_ms"]["p99"]
    summary = document["summary"]
    assert summary["listeners_reporting"] == 2
    assert 0 < summary["probe_delivery_min"] <= 1
    assert summary["cores_for_all_listeners"] >= summary["core_share_per_drone"] > 0
