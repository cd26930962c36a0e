"""`load_truth` is strict about shapes (regressions found by fuzz/, docs/fuzzing.md).

A truth with a waypoint or sphere centre of the wrong dimension, or a step count that
differs from the manifest's, used to load and break the report later (numpy
broadcasting, zip) after a mission had flown."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from launcher.planning.plan import PlanRequest, plan_mission
from swarmd.config import to_mapping, write_json_atomic
from swarmd.errors import MissionError
from swarmd.mission import Manifest, load_truth


def _planned() -> tuple[Manifest, dict[str, Any]]:
    planned = plan_mission(PlanRequest(drones=5, dim=3, waypoints=2, seed=3))
    return planned.manifest, to_mapping(planned.truth)


def _load(tmp_path: Path, manifest: Manifest, truth: dict[str, Any]) -> None:
    write_json_atomic(tmp_path / "truth.json", truth)
    load_truth(tmp_path / "truth.json", manifest)


def test_a_planned_truth_loads(tmp_path: Path) -> None:
    manifest, truth = _planned()
    _load(tmp_path, manifest, truth)


@pytest.mark.parametrize(
    ("breaks", "message"),
    [
        (lambda t: t["waypoints_enu_m"][1].pop(), "waypoints_enu_m\\[1\\] must have 3"),
        (lambda t: t["steps"][0]["centre_enu_m"].append(1.0), "centre_enu_m must have 3"),
        (lambda t: t["steps"].pop(), "expected 2 steps"),
        (lambda t: t["steps"][1].update(radius_m=-1.0), "radius_m must be non-negative"),
    ],
)
def test_a_truth_of_the_wrong_shape_is_refused(tmp_path: Path, breaks: Any, message: str) -> None:
    manifest, truth = _planned()
    breaks(truth)
    with pytest.raises(MissionError, match=message):
        _load(tmp_path, manifest, truth)
