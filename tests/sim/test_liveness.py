"""Liveness: with f within the budget and loss within the measured limits, the mission
completes: every honest drone reaches the last waypoint, with no wrong decision.

The loss limits are measured, not derived (see docs/protocol.md). A drone needs T
reports to decide, and at the full budget with silent liars the honest reports exceed
T by at most one, so each lost commitment or reveal can cost a drone its decision;
adoption (f + 1 matching decisions) and retries win most of that back. Over 9 plans x
7 strategies x commit-reveal on/off x 3 seeds (378 missions per loss level):

- f = budget: all completed at loss 0.5%; 376/378 at 1%; 247/256 at 2%.
- f = 0: all completed at 1%, 2% and 5%; at 10% some abort.

Liveness is a probability, so these tests are derandomized: the same examples every
run, never a flaky CI. The control shows the assertion can fail: far beyond the
limit, the mission aborts (and still follows no fake).
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from launcher.plan import PlannedMission
from launcher.sim import SimConfig
from swarmd.mission import Manifest
from tests.sim.conftest import STRATEGIES, Flight, fly, mission, scenarios, within_budget

SLOW = [HealthCheck.too_slow, HealthCheck.filter_too_much]
LOSS_AT_BUDGET = 0.005
LOSS_WITHOUT_LIARS = 0.05


def no_liars(m: Manifest) -> tuple[int, int]:
    return 0, 0


def assert_completes(flight: Flight) -> None:
    assert flight.completed(), flight.describe()
    assert flight.summary["success"] is True, flight.describe()
    assert flight.summary["honest_finished"] == flight.summary["honest_total"]


@pytest.mark.parametrize("strategy", STRATEGIES)
@settings(max_examples=10, deadline=None, derandomize=True, suppress_health_check=SLOW)
@given(data=st.data())
def test_within_the_budget_and_the_loss_limit_the_mission_completes(
    strategy: str, data: st.DataObject
) -> None:
    losses = st.sampled_from((0.0, LOSS_AT_BUDGET))
    scenario = data.draw(scenarios(within_budget, strategies=st.just(strategy), loss=losses))
    assert_completes(fly(*scenario))


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=SLOW)
@given(scenarios(no_liars, loss=st.sampled_from((0.01, 0.02, LOSS_WITHOUT_LIARS))))
def test_without_liars_the_mission_survives_more_loss(
    scenario: tuple[PlannedMission, SimConfig],
) -> None:
    assert_completes(fly(*scenario))


@pytest.mark.parametrize("commit_reveal", [True, False], ids=["commit-reveal", "plain"])
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_every_strategy_at_the_full_budget_n21_d2(strategy: str, commit_reveal: bool) -> None:
    planned = mission(21, 2, 2.0, 1, commit_reveal)
    zombies = planned.manifest.fault_budget
    config = SimConfig(zombies=zombies, strategy=strategy, loss=LOSS_AT_BUDGET, seed=7)
    assert_completes(fly(planned, config))


def test_control_far_beyond_the_loss_limit_the_mission_aborts_safely() -> None:
    planned = mission(21, 3, 2.0, 0)
    zombies = planned.manifest.fault_budget
    flight = fly(planned, SimConfig(zombies=zombies, strategy="withhold", loss=0.2, seed=1))
    with pytest.raises(AssertionError):
        assert_completes(flight)
    assert flight.aborted() and not flight.wrong()
