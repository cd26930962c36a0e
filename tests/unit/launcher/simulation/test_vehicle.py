"""The simulator's vehicle: exact arrival times, fixes on a grid, a clock for the loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from launcher.simulation.vehicle import FIX_PERIOD_S, StraightLineVehicle
from swarmd.core import events as ev


def vehicle(*, jammed: bool = False, sigma_m: float = 2.0) -> StraightLineVehicle:
    return StraightLineVehicle((0.0, 0.0), 10.0, sigma_m, np.random.default_rng(1), jammed=jammed)


def test_it_arrives_when_the_distance_says_and_says_when_to_poll() -> None:
    v = vehicle()
    v.goto((30.0, 40.0))  # 50 m at 10 m/s
    assert v.poll_interval_s == pytest.approx(5.0)
    assert v.poll(4.0) == []
    assert v.position_enu_m == pytest.approx((24.0, 32.0))
    events = v.poll(6.0)
    assert isinstance(events[0], ev.Arrived) and events[0].now == pytest.approx(5.0)
    assert [e.now for e in events[1:]] == pytest.approx(
        [5.0 + FIX_PERIOD_S * k for k in (1, 2, 3, 4, 5)]
    )
    assert v.position_enu_m == (30.0, 40.0)


def test_fixes_scatter_about_the_target_with_one_bias_per_leg() -> None:
    v = vehicle(sigma_m=2.0)
    v.goto((100.0, 0.0))
    fixes = [e for e in v.poll(400.0) if isinstance(e, ev.Fix)]
    assert len(fixes) > 1000
    spread = np.array([f.pos_enu_m for f in fixes]) - (100.0, 0.0)
    assert np.std(spread, axis=0) == pytest.approx([0.5, 0.5], rel=0.15)  # white: 0.25 σ
    assert not np.allclose(np.mean(spread, axis=0), 0.0, atol=0.05)  # the leg's bias


def test_no_fixes_in_flight_or_when_jammed() -> None:
    v = vehicle(jammed=True)
    v.goto((10.0, 0.0))
    events = v.poll(100.0)
    assert [type(e) for e in events] == [ev.Arrived]
    assert math.isinf(v.poll_interval_s)


def test_a_new_target_mid_flight_starts_from_where_it_is() -> None:
    v = vehicle()
    v.goto((100.0, 0.0))
    v.poll(5.0)  # at (50, 0)
    v.goto((50.0, 30.0))
    assert v.poll_interval_s == pytest.approx(3.0)
