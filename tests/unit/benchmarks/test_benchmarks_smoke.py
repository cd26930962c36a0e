"""Smoke run of benchmarks/solver.py: the JSON document has its keys and sane values.

Runs `main(["--quick", ...])` in-process (the script is loaded by path, as in
test_codec: `benchmarks/` is not a package). No timed assertions: speed is the
benchmark's business, not the unit tests'.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import runpy
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[3] / "benchmarks" / "solver.py"
CELL_KEYS = {"n", "d", "f", "m_star", "threshold", "steps", "solve_ms", "rates", "error_correct_m"}


@pytest.fixture(scope="module")
def figures() -> dict[str, object]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        main = runpy.run_path(str(SCRIPT))["main"]
        assert main(["--quick", "--seed", "5", "--workers", "1"]) == 0
    document = json.loads(out.getvalue())
    assert isinstance(document, dict)
    return document


def as_dicts(value: object) -> list[dict[str, object]]:
    assert isinstance(value, list)
    assert all(isinstance(item, dict) for item in value)
    return value


def check_outcomes(record: dict[str, object]) -> None:
    rates = record["rates"]
    solve_ms = record["solve_ms"]
    assert isinstance(rates, dict) and isinstance(solve_ms, dict)
    assert set(rates) == {"correct", "fake", "abstained"}
    assert math.isclose(sum(rates.values()), 1.0)
    assert all(0.0 <= r <= 1.0 for r in rates.values())
    assert isinstance(record["steps"], int) and record["steps"] > 0
    assert 0 < solve_ms["median"] <= solve_ms["p95"]


def test_document_has_every_section(figures: dict[str, object]) -> None:
    assert {
        "machine",
        "config",
        "targets",
        "cells",
        "paper_threshold",
        "clipped_control",
        "plan",
        "skimage_over_ours_median_time_d2",
    } <= set(figures)
    config = figures["config"]
    assert isinstance(config, dict) and config["quick"] is True
    assert config["noise_clipped"] is False


def test_every_cell_is_measured_with_sane_values(figures: dict[str, object]) -> None:
    cells = as_dicts(figures["cells"])
    assert {(c["n"], c["d"]) for c in cells} == {(n, d) for n in (7, 21, 51, 101) for d in (2, 3)}
    for cell in cells:
        assert set(cell) >= CELL_KEYS
        check_outcomes(cell)
        if cell["d"] == 2:
            skimage = cell["skimage"]
            assert isinstance(skimage, dict)
            check_outcomes(skimage)


def test_extra_sections_and_targets(figures: dict[str, object]) -> None:
    paper = as_dicts(figures["paper_threshold"])
    assert {(p["n"], p["d"]) for p in paper} == {(21, 2), (21, 3), (51, 2), (51, 3)}
    for record in paper + as_dicts(figures["clipped_control"]):
        check_outcomes(record)
    for plan in as_dicts(figures["plan"]):
        assert plan["n"] == 101
        assert isinstance(plan["max_s"], float) and plan["max_s"] > 0
    ratios = figures["skimage_over_ours_median_time_d2"]
    assert isinstance(ratios, dict) and set(ratios) == {"7", "21", "51", "101"}
    assert all(r > 0 for r in ratios.values())
    targets = as_dicts(figures["targets"])
    assert len(targets) == 4
    assert all(isinstance(t["met"], bool) for t in targets)
