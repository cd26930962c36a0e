"""Liveness: with f within the budget and loss within the measured limits, the mission
completes: every honest drone reaches the last waypoint, with no wrong decision.

The limits are measured, not derived (docs/protocol.md §6). A drone needs T_s reports
to decide itself, or matching decisions from more live peers than the paper's bound
P = ⌊(m − d − 1)/2⌋ of liars could forge, to adopt. At the full budget with silent
liars there may be exactly T_s honest drones, so a drone that misses one report cannot
decide itself; it adopts from its P + 1 ≤ T_s − 1 honest peers instead. (With the
stricter rule "adopt on T_s decisions" that case aborted; see the full-budget test.)
Lost messages are recovered (swarmd.core.recovery, docs/protocol.md §8): a reveal whose
commitment was lost counts once f + 1 revealers vouch for the commitment, and missing
reveals and decisions are asked for again, from their owner and from drawn relayers,
whose links are other links than the one losing. Before that the limits were f ≤ budget
with loss ≤ 0.5%, and no liars with loss ≤ 5%.

The stated limits, with commit-reveal (the default): f ≤ budget and loss ≤ 5%, each copy
lost independently, in Gilbert–Elliott bursts, or at a rate of its own per directed link
(mean 5%); no liars and loss ≤ 10%. A drone cut off for 3 s rejoins. Plain
broadcast has no commitments to say who reported, so only decisions are asked for, and
its limits stay 0.5% at the budget and 5% without liars. The sweep's figures (30/30 at
5 % and 10 %, in bursts too) are in docs/protocol.md §6.
The tests are derandomized (the same examples every run); the control, far beyond the
limits, shows the assertion can fail.
"""

from __future__ import annotations

import dataclasses
import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from launcher.planning.plan import PlannedMission
from launcher.simulation.simulator import SimConfig
from swarmd.core.messages import DroneId
from swarmd.mission import Manifest
from swarmd.transport.memory import Partition
from tests.sim.conftest import STRATEGIES, Flight, fly, mission, scenarios

SLOW = [HealthCheck.too_slow, HealthCheck.filter_too_much]
LOSS_AT_BUDGET = 0.05  # independent or in bursts
LOSS_AT_BUDGET_PLAIN = 0.005
LOSS_WITHOUT_LIARS = 0.10
LOSS_WITHOUT_LIARS_PLAIN = 0.05
LOSS_FAR_BEYOND = 0.45  # the control: with recovery, a 21-drone swarm survives 30 % at times


def up_to_the_budget(m: Manifest) -> tuple[int, int]:
    return 0, m.fault_budget


def no_liars(m: Manifest) -> tuple[int, int]:
    return 0, 0


def capped(planned: PlannedMission, config: SimConfig, plain_limit: float) -> SimConfig:
    """`config`, with its loss held to `plain_limit` for a plain-broadcast mission."""
    if planned.manifest.commit_reveal:
        return config
    return dataclasses.replace(config, loss=min(config.loss, plain_limit))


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
    planned, config = data.draw(
        scenarios(up_to_the_budget, strategies=st.just(strategy), loss=losses)
    )
    assert_completes(fly(planned, capped(planned, config, LOSS_AT_BUDGET_PLAIN)))


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=SLOW)
@given(scenarios(no_liars, loss=st.sampled_from((0.02, 0.05, LOSS_WITHOUT_LIARS))))
def test_without_liars_the_mission_survives_some_loss(
    scenario: tuple[PlannedMission, SimConfig],
) -> None:
    planned, config = scenario
    assert_completes(fly(planned, capped(planned, config, LOSS_WITHOUT_LIARS_PLAIN)))


@pytest.mark.parametrize("commit_reveal", [True, False], ids=["commit-reveal", "plain"])
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_every_strategy_at_the_full_budget_n21_d2(strategy: str, commit_reveal: bool) -> None:
    planned = mission(21, 2, 2.0, 1, commit_reveal)
    zombies = planned.manifest.fault_budget
    config = SimConfig(zombies=zombies, strategy=strategy, loss=LOSS_AT_BUDGET, seed=7)
    assert_completes(fly(planned, capped(planned, config, LOSS_AT_BUDGET_PLAIN)))


def test_full_budget_silent_liars_without_loss_completes() -> None:
    planned = mission(11, 3, 2.0, 0, commit_reveal=False)  # n - f_s = T_s exactly
    m = planned.manifest
    assert m.drones - m.fault_budget == m.threshold
    config = SimConfig(zombies=m.fault_budget, strategy="withhold", seed=0)
    assert_completes(fly(planned, config))


@settings(max_examples=8, deadline=None, derandomize=True, suppress_health_check=SLOW)
@given(
    scenarios(up_to_the_budget, loss=st.just(LOSS_AT_BUDGET_PLAIN)),
    st.sampled_from((4.0, 16.0)),
)
def test_burst_loss_at_the_loss_limit_still_completes(
    scenario: tuple[PlannedMission, SimConfig], burst_copies: float
) -> None:
    """The same mean loss in Gilbert–Elliott bursts: whole runs of a link's copies."""
    planned, config = scenario
    assert_completes(fly(planned, dataclasses.replace(config, burst_copies=burst_copies)))


# Without relays (recovery.RELAYS_PER_ASK = 0) each of these aborted: the answers to a
# drone's asks travelled the link whose burst had lost the message.
@pytest.mark.parametrize(("plan_seed", "seed"), [(0, 1), (1, 0), (2, 1)])
def test_long_bursts_at_the_budget_are_recovered_through_relays(plan_seed: int, seed: int) -> None:
    planned = mission(21, 3, 2.0, plan_seed)
    zombies = planned.manifest.fault_budget
    bursts = SimConfig(zombies=zombies, strategy="withhold", loss=0.10, seed=seed, burst_copies=8.0)
    flight = fly(planned, bursts)
    assert_completes(flight)
    assert flight.outcome.recovery["copies_relayed"] > 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_asymmetric_links_at_the_budget_complete(seed: int) -> None:
    """Every directed link loses at a rate of its own, uniform in [0, 2 × 5 %]: a drone
    may hear a peer well and be heard by it badly."""
    planned = mission(21, 3, 2.0, seed)
    rng = random.Random(seed)
    n = planned.manifest.drones
    links = tuple(
        (DroneId(a), DroneId(b), rng.uniform(0, 2 * LOSS_AT_BUDGET))
        for a in range(n)
        for b in range(n)
        if a != b
    )
    zombies = planned.manifest.fault_budget
    config = SimConfig(zombies=zombies, strategy="withhold", seed=seed, link_loss=links)
    flight = fly(planned, config)
    assert flight.outcome.messages_lost > 0
    assert_completes(flight)


# Each step's commitments and reveals of this plan fall around 28, 78 and 124 s.
@pytest.mark.parametrize(("seed", "start_s"), [(0, 26.0), (1, 76.0), (2, 122.0)])
def test_a_drone_cut_off_for_three_seconds_rejoins_and_finishes(seed: int, start_s: float) -> None:
    planned = mission(21, 3, 2.0, 0)
    cut = Partition(DroneId(seed), start_s=start_s, end_s=start_s + 3.0)
    flight = fly(planned, SimConfig(seed=seed, partitions=(cut,)))
    assert flight.outcome.messages_lost > 0  # the partition did cut copies
    assert_completes(flight)


def test_control_far_beyond_the_loss_limit_the_mission_aborts_safely() -> None:
    planned = mission(21, 3, 2.0, 0)
    zombies = planned.manifest.fault_budget
    config = SimConfig(zombies=zombies, strategy="withhold", loss=LOSS_FAR_BEYOND, seed=1)
    flight = fly(planned, config)
    with pytest.raises(AssertionError):
        assert_completes(flight)
    assert flight.aborted() and not flight.wrong()
