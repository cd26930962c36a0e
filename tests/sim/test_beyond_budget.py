"""Beyond the budget: with budget < f ≤ ⌊(n − d − 1)/2⌋, the swarm aborts or holds, but
never follows a fake.

The regime is bounded above by the paper's bound on purpose. With n ≤ 2f + d no
algorithm can tell the fake sphere from the true one (the paper's Theorem 1, part 1),
and with f ≥ n/2 the liars simply are the majority; what happens there is measured in
`benchmarks/sim.py`, not asserted.

What keeps this regime safe is not a theorem. A fake needs T = f_s + m* + 1 supporters
and at most f_s outliers (the solver's `max_outliers`), with f_s the planned budget. The
certificate alone proves it only while f + f_s < n − m* and no honest report is lost (a
fake that catches m* honest reports then leaves more than f_s outliers): at most one liar
over the budget, and none when n − m* − 1 − slack is even. Beyond that it rests on the
certificate's margin (m* is counted in a band of τ + 2σ around the fake, a real catch in
τ), which these tests measure for the strategies we have. At the paper's bound that margin
is one report: without `max_outliers`, rushing colluders win 1/30 (d = 2) and 6/30 (d = 3)
missions there (`benchmarks/sim.py`, controls).

Forged decisions are covered too: a drone adopts a waypoint only on matching decisions from
more peers than the paper's bound P of liars (P + 1 ≥ f_s + 1), so a coalition of f_s + 1
forging matching decisions is not followed (`test_forged_...`; with the design's f_s + 1
it was, by every honest drone).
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
    beyond_budget,
    fly,
    mission,
    paper_bound,
    scenarios,
)

SLOW = [HealthCheck.too_slow, HealthCheck.filter_too_much]


def assert_holds_or_aborts_never_follows(flight: Flight) -> None:
    assert flight.wrong() == [], flight.describe()
    assert flight.summary["outcome"] in ("success", "aborted"), flight.describe()
    logs = flight.outcome.logs
    for drone in flight.honest:  # every honest drone ends: finished, or back to launch
        assert logs[drone].finished or logs[drone].aborted is not None, flight.describe()


@pytest.mark.parametrize("strategy", STRATEGIES)
@settings(max_examples=8, deadline=None, suppress_health_check=SLOW)
@given(data=st.data())
def test_over_the_budget_the_swarm_never_follows_a_fake(strategy: str, data: st.DataObject) -> None:
    scenario = data.draw(scenarios(beyond_budget, strategies=st.just(strategy)))
    assert_holds_or_aborts_never_follows(fly(*scenario))


@pytest.mark.parametrize("commit_reveal", [True, False], ids=["commit-reveal", "plain"])
@pytest.mark.parametrize("strategy", ["collude", "tangent"])
@pytest.mark.parametrize("dim", [2, 3])
def test_aimed_fakes_one_over_the_budget_and_at_the_paper_bound(
    dim: int, strategy: str, commit_reveal: bool
) -> None:
    planned = mission(21, dim, 2.0, 0, commit_reveal)
    budget = planned.manifest.fault_budget
    for zombies in sorted({budget + 1, paper_bound(21, dim)}):
        flight = fly(planned, SimConfig(zombies=zombies, strategy=strategy, seed=5))
        assert_holds_or_aborts_never_follows(flight)


# ---- the known hole: forged decisions -------------------------------------------------------


def test_forged_decisions_one_over_the_budget_are_not_followed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(behaviours.BEHAVIOURS, ForgedDecisions.name, ForgedDecisions)
    planned = mission(21, 2, 2.0, 0)
    config = SimConfig(
        zombies=planned.manifest.fault_budget + 1, strategy=ForgedDecisions.name, seed=2
    )
    assert_holds_or_aborts_never_follows(fly(planned, config))
