"""Safety: with f within the certified budget, no honest drone ever decides a waypoint
further than the manifest's error bound E from the truth.

This is checked on every decision of every honest drone (solved or adopted), over n,
d, σ, f ≤ budget, every lying strategy, the step the liars start from, message loss,
and commit-reveal on or off; and against liars outside the library that also forge
matching decisions. It holds under the certificate's noise assumption (an honest report
within 2σ of its point; the simulator's noise is unclipped Gaussian, so a run outside
it is possible in principle, though its catch would still have to exceed m*). Loss does
not weaken it: fewer reports can only lower a fake's catch.

The control at the end publishes the same mission without its certificate (m* = d, so
the budget becomes the paper's bound) and switches off the solver's ambiguity check
(test-only, through the harness): rushing colluders within that budget then get honest
drones to follow a fake, so the assertions here can fail. Measured in
`benchmarks/sim.py`: uncertified alone, 16 of 30 3-D missions already follow the fake
(RANSAC misses the rival sphere) while 2-D exhaustive search abstains; with the
ambiguity check off too, 30 of 30 in both.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from adversary import behaviours
from launcher.simulation.simulator import SimConfig
from tests.sim.conftest import (
    STRATEGIES,
    Flight,
    ForgedDecisions,
    Weakening,
    fly,
    mission,
    scenarios,
    uncertified,
    within_budget,
)

SLOW = [HealthCheck.too_slow, HealthCheck.filter_too_much]
LOSSES = st.sampled_from((0.0, 0.05, 0.2))


def assert_safe(flight: Flight) -> None:
    assert flight.wrong() == [], flight.describe()
    assert flight.summary["wrong_decisions"] == 0, flight.describe()
    assert all(step["wrong_decisions"] == 0 for step in flight.summary["steps"])


@pytest.mark.parametrize("strategy", STRATEGIES)
@settings(max_examples=12, deadline=None, suppress_health_check=SLOW)
@given(data=st.data())
def test_no_honest_drone_follows_a_fake_within_the_budget(
    strategy: str, data: st.DataObject
) -> None:
    scenario = data.draw(scenarios(within_budget, strategies=st.just(strategy), loss=LOSSES))
    assert_safe(fly(*scenario))


@pytest.mark.parametrize("commit_reveal", [True, False], ids=["commit-reveal", "plain"])
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_every_strategy_at_the_full_budget_n21_d3(strategy: str, commit_reveal: bool) -> None:
    """The headline swarm with every liar the budget allows, from the first step."""
    planned = mission(21, 3, 2.0, 0, commit_reveal)
    budget = planned.manifest.fault_budget
    flight = fly(planned, SimConfig(zombies=budget, strategy=strategy, seed=11))
    assert_safe(flight)
    if strategy in ("collude", "tangent"):
        assert flight.outcome.aimed_lies > 0  # the attack really was aimed at a fake


@pytest.mark.parametrize("commit_reveal", [True, False], ids=["commit-reveal", "plain"])
@pytest.mark.parametrize("dim", [2, 3])
def test_forged_decisions_within_the_budget_are_never_followed(
    dim: int, commit_reveal: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Liars that also forge matching decisions: f_s of them cannot reach the P + 1 that
    adoption needs (P + 1 ≥ f_s + 1; beyond the budget see test_beyond_budget)."""
    monkeypatch.setitem(behaviours.BEHAVIOURS, ForgedDecisions.name, ForgedDecisions)
    planned = mission(21, dim, 2.0, 0, commit_reveal)
    config = SimConfig(zombies=planned.manifest.fault_budget, strategy=ForgedDecisions.name, seed=2)
    assert_safe(fly(planned, config))


# ---- control: without the certificate and the ambiguity check the same liars win -------------


@pytest.mark.parametrize("dim", [2, 3])
def test_control_uncertified_and_without_the_ambiguity_check_the_liars_win(dim: int) -> None:
    """The same mission published without its certificate (m* = d, so the budget is the
    paper's bound and T = f + d + 1) and a solver without its ambiguity check: rushing
    colluders within that budget then get honest drones to decide far waypoints, and
    the assertion the tests above make catches it. (How many honest drones they fool
    depends on the timing, so the first of three seeded flights in which they fool any.)"""
    planned = uncertified(mission(21, dim, 2.0, 0, commit_reveal=False))
    zombies = planned.manifest.fault_budget
    weak = Weakening(ambiguity_check=False)
    flights = [
        fly(planned, SimConfig(zombies=zombies, strategy="collude", seed=seed), weakening=weak)
        for seed in range(3)
    ]
    flight = next((f for f in flights if f.wrong()), flights[0])
    assert flight.wrong(), flight.describe()
    with pytest.raises(AssertionError):
        assert_safe(flight)
