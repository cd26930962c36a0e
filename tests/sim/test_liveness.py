"""Liveness: with f within the budget and loss within the measured limits, the mission
completes: every honest drone reaches the last waypoint, with no wrong decision.

The limits are measured, not derived (see docs/protocol.md §6). A drone needs T_s
reports to decide itself, and T_s matching peer decisions to adopt. With f liars that
stay silent there are n − f honest drones, and at the full budget n − f_s = T_s + r with
r ∈ {0, 1}: an honest drone has T_s + r − 1 honest peers, so when r = 0 it can never
adopt, and one missing report (lost, or a reveal after its window closed) leaves it
without a decision; the swarm then falls short at the next step and aborts. Over 9 plans
x 7 strategies x commit-reveal on/off x 3 seeds (378 missions per point):

- f ≤ budget − 1: all completed at loss 0; 377/378 at 0.5% and at 1%; 351/378 at 2%.
- f = budget: 371/378 at loss 0 (all 7 with r = 0 and silent or aimed liars); 335/378
  at 0.5%. There is no loss limit at the full budget: `test_full_budget_...` is a
  strict xfail that reproduces an abort with no loss at all.
- f = 0 (54 distinct missions): all completed at 0.5%, 1%, 2%; 45/54 at 5%.

So the stated limits: f ≤ budget − 1 and loss 0 (no loss); no liars and loss ≤ 2%. The
tests are derandomized (the same examples every run, never a flaky CI); the control shows
the assertion can fail.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from launcher.plan import PlannedMission
from launcher.sim import SimConfig
from swarmd.mission import Manifest
from tests.sim.conftest import STRATEGIES, Flight, fly, mission, scenarios

SLOW = [HealthCheck.too_slow, HealthCheck.filter_too_much]
LOSS_WITHOUT_LIARS = 0.02


def one_short_of_the_budget(m: Manifest) -> tuple[int, int]:
    return 0, max(0, m.fault_budget - 1)


def no_liars(m: Manifest) -> tuple[int, int]:
    return 0, 0


def assert_completes(flight: Flight) -> None:
    assert flight.completed(), flight.describe()
    assert flight.summary["success"] is True, flight.describe()
    assert flight.summary["honest_finished"] == flight.summary["honest_total"]


@pytest.mark.parametrize("strategy", STRATEGIES)
@settings(max_examples=10, deadline=None, derandomize=True, suppress_health_check=SLOW)
@given(data=st.data())
def test_one_liar_short_of_the_budget_without_loss_the_mission_completes(
    strategy: str, data: st.DataObject
) -> None:
    scenario = data.draw(scenarios(one_short_of_the_budget, strategies=st.just(strategy)))
    assert_completes(fly(*scenario))


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=SLOW)
@given(scenarios(no_liars, loss=st.sampled_from((0.005, 0.01, LOSS_WITHOUT_LIARS))))
def test_without_liars_the_mission_survives_some_loss(
    scenario: tuple[PlannedMission, SimConfig],
) -> None:
    assert_completes(fly(*scenario))


@pytest.mark.parametrize("commit_reveal", [True, False], ids=["commit-reveal", "plain"])
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_every_strategy_one_short_of_the_budget_n21_d2(strategy: str, commit_reveal: bool) -> None:
    planned = mission(21, 2, 2.0, 1, commit_reveal)
    zombies = planned.manifest.fault_budget - 1
    assert_completes(fly(planned, SimConfig(zombies=zombies, strategy=strategy, seed=7)))


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="at the full budget with r = 0 a drone that misses one report can never adopt "
    "(it has T_s - 1 honest peers): the T_s adoption rule of d3f2dea",
)
def test_full_budget_silent_liars_without_loss_completes() -> None:
    planned = mission(11, 3, 2.0, 0, commit_reveal=False)  # n - f_s = T_s exactly
    m = planned.manifest
    assert m.drones - m.fault_budget == m.threshold
    config = SimConfig(zombies=m.fault_budget, strategy="withhold", seed=0)
    assert_completes(fly(planned, config))


def test_control_far_beyond_the_loss_limit_the_mission_aborts_safely() -> None:
    planned = mission(21, 3, 2.0, 0)
    zombies = planned.manifest.fault_budget
    flight = fly(planned, SimConfig(zombies=zombies, strategy="withhold", loss=0.2, seed=1))
    with pytest.raises(AssertionError):
        assert_completes(flight)
    assert flight.aborted() and not flight.wrong()
