"""Manifest checks that a signature cannot stand in for: deadlines a drone can run on."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import pytest

from launcher.planning.plan import PlanRequest, plan_mission
from swarmd.errors import MissionError
from swarmd.mission import Manifest, validate_manifest


def manifest() -> Manifest:
    return plan_mission(PlanRequest(drones=5, dim=2, seed=3, waypoints=1)).manifest


def with_timing(m: Manifest, **changes: Any) -> Manifest:
    return dataclasses.replace(m, timing=dataclasses.replace(m.timing, **changes))


def test_a_planned_manifest_passes() -> None:
    validate_manifest(manifest())


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("commit_timeout_s", 0.0),
        ("measure_window_s", -1.0),
        ("fly_timeout_s", math.nan),
        ("decide_timeout_s", math.inf),
        ("arrival_tolerance_m", 0.0),
        ("cruise_speed_m_s", 0.0),
        ("reveal_delay_s", -0.1),
        ("retry_hold_s", math.nan),
        ("strike_limit", 0),
        ("max_retries", -1),
    ],
)
def test_a_deadline_no_drone_can_run_on_is_refused_by_name(field: str, value: float) -> None:
    with pytest.raises(MissionError, match=f"timing.{field}"):
        validate_manifest(with_timing(manifest(), **{field: value}))
