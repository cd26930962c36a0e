"""Smoke run of benchmarks/sim.py: the JSON document has its keys and sane values.

Runs `main(["--quick"])` in-process (the script is loaded by path: `benchmarks/` is
not a package). No timed assertions: speed is the benchmark's business.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import runpy
from pathlib import Path
from typing import Any

import pytest

SCRIPT = Path(__file__).resolve().parents[3] / "benchmarks" / "sim.py"
LEVELS = ["budget", "budget+1", "paper_bound", "majority"]
OUTCOMES = {"success", "fake", "aborted"}


@pytest.fixture(scope="module")
def figures() -> dict[str, Any]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        main = runpy.run_path(str(SCRIPT))["main"]
        assert main(["--quick"]) == 0
    document = json.loads(out.getvalue())
    assert isinstance(document, dict)
    return document


def test_document_has_every_section(figures: dict[str, Any]) -> None:
    assert set(figures) >= {
        "benchmark",
        "machine",
        "code",
        "config",
        "throughput",
        "targets",
        "plans",
        "adversary",
        "controls",
        "elapsed_s",
    }
    assert figures["benchmark"] == "sim" and figures["config"]["quick"] is True
    assert {"cpus", "date_utc", "load_average_1m"} <= set(figures["machine"])


def test_throughput_and_the_two_second_target_are_reported(figures: dict[str, Any]) -> None:
    honest = figures["throughput"]["honest"]
    assert (honest["drones"], honest["dim"], honest["waypoints"]) == (21, 3, 10)
    assert honest["steps_per_s"] > 0 and honest["messages_per_s"] > 0
    target = figures["targets"]["mission_10_steps_n21_d3"]
    assert target["target_s"] == 2.0 and isinstance(target["met"], bool)
    assert target["median_wall_s"] > 0


def test_the_adversary_table_covers_every_cell(figures: dict[str, Any]) -> None:
    cells = figures["adversary"]
    keys = {(c["dim"], c["strategy"], c["commit_reveal"], c["level"]) for c in cells}
    assert keys == {
        (d, s, cr, level)
        for d in (2, 3)
        for s in ("collude", "tangent")
        for cr in (True, False)
        for level in LEVELS
    }
    for cell in cells:
        assert set(cell["rates"]) == OUTCOMES
        assert math.isclose(sum(cell["rates"].values()), 1.0)
        assert sum(cell["counts"].values()) == cell["missions"] >= 1
        low, high = cell["fake_wilson95"]
        assert 0.0 <= low <= cell["rates"]["fake"] <= high <= 1.0


def test_the_levels_are_the_plans_own_budgets_and_bounds(figures: dict[str, Any]) -> None:
    plans = {p["dim"]: p for p in figures["plans"]}
    for cell in figures["adversary"]:
        plan = plans[cell["dim"]]
        expected = {
            "budget": plan["fault_budget"],
            "budget+1": [f + 1 for f in plan["fault_budget"]],
            "paper_bound": [plan["paper_bound"]],
            "majority": [plan["majority"]],
        }[cell["level"]]
        assert cell["f"] == expected
    assert plans[3]["paper_bound"] == 8 and plans[2]["paper_bound"] == 9


def test_the_controls_weaken_one_rule_each(figures: dict[str, Any]) -> None:
    controls = {(c["dim"], c["control"], c["level"]) for c in figures["controls"]}
    assert controls == {
        (d, control, level)
        for d in (2, 3)
        for control, level in [
            ("uncertified", "budget"),
            ("uncertified_no_ambiguity", "budget"),
            ("no_outlier_bound", "budget+1"),
            ("no_outlier_bound", "paper_bound"),
        ]
    }
    plans = {p["dim"]: p for p in figures["plans"]}
    for cell in figures["controls"]:
        assert set(cell["rates"]) == OUTCOMES
        if cell["control"].startswith("uncertified"):
            assert cell["f"] == [plans[cell["dim"]]["paper_bound"]]
