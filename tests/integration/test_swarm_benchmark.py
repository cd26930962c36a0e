"""Smoke run of benchmarks/swarm.py --quick: a real 10-drone swarm, its fan-in baselines,
and a JSON document with every figure the docs quote. No timed assertions: the numbers
are the benchmark's business; this only proves the script still measures something."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "swarm.py"


def test_quick_benchmark_prints_every_figure(tmp_path: Path) -> None:
    kept = tmp_path / "kept"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--keep", str(kept)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    document = json.loads(done.stdout)
    assert {"date", "machine", "runs"} <= set(document)
    [run] = document["runs"]
    assert run["n"] == 10 and run["success"] and run["wrong_decisions"] == 0
    for name in ("consensus_ms", "fanin_ms", "fanin_verified_ms"):
        figure = run[name]
        assert figure["samples"] > 0 and 0 < figure["p50"] <= figure["p95"], name
    assert run["fanin_ms"]["rounds_complete"] == run["fanin_ms"]["rounds"] > 0
    assert run["ratio_p50"] > 0 and run["ratio_verified_p50"] > 0
    for kind in ("rss_mib", "rss_file_mib", "rss_anon_mib", "pss_mib", "private_mib"):
        assert 0 < run[kind]["median"] <= run[kind]["max"], kind
    # Both parts of the resident set are measured, and neither exceeds the whole.
    assert run["rss_file_mib"]["max"] <= run["rss_mib"]["max"]
    assert run["rss_anon_mib"]["max"] <= run["rss_mib"]["max"]
    assert run["startup_s"] > 0
    # --keep: the mission and every drone's log are still there for a post-mortem.
    assert len(list((kept / "n10" / "results" / "logs").glob("drone-*.jsonl"))) == 10
