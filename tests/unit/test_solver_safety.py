"""Safety of the solver at the planner's certified budget, against a rushing colluder.

The colluders see the honest reports and put all their own reports on the far fake
sphere that catches the most of them (`adversary.attacks.aim_collusion`). With the
fault budget and threshold the planner certified, the solver must never output a
waypoint further than the error bound from the truth, and (liveness) must decide.

The certificate assumes each honest report lies within 2σ of its true point
(launcher.certificate.noise_band_m); the noise here is Gaussian clipped to that.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from adversary.attacks import aim_collusion
from launcher.plan import PlannedMission, PlanRequest, plan_mission
from swarmd.core.geometry import Solution, solve


def clipped_noise(rng: np.random.Generator, sigma: float, shape: tuple[int, int]) -> np.ndarray:
    noise = rng.normal(scale=sigma, size=shape)
    norm = np.linalg.norm(noise, axis=1, keepdims=True)
    return np.asarray(noise * np.minimum(1.0, 2.0 * sigma / np.maximum(norm, 1e-12)))


def step_points(planned: PlannedMission, step: int) -> np.ndarray:
    previous = (
        planned.manifest.launch_enu_m if step == 0 else planned.truth.waypoints_enu_m[step - 1]
    )
    return np.array([np.add(previous, c.steps[step].offset_enu_m) for c in planned.clues])


def attack_and_solve(planned: PlannedMission, step: int, seed: int) -> tuple[float, bool]:
    """The decided waypoint's error (inf for no decision) and whether liars aimed."""
    m = planned.manifest
    rng = np.random.default_rng(seed)
    points = step_points(planned, step) + clipped_noise(rng, m.sigma_m, (m.drones, m.dim))
    liars = m.fault_budget
    honest = points[liars:]
    direction = np.array(m.steps[step].direction)
    fake = aim_collusion(
        honest,
        direction,
        liars=liars,
        tolerance_m=m.tolerance_m,
        min_shift_m=m.error_bound_m,
        rng=rng,
    )
    if fake is not None:
        points[:liars] = fake
    result = solve(
        points,
        direction,
        tolerance_m=m.tolerance_m,
        threshold=m.threshold_for(m.drones, step),
        rng=rng,
    )
    if not isinstance(result, Solution):
        return float("inf"), fake is not None
    truth = np.array(planned.truth.waypoints_enu_m[step])
    return float(np.linalg.norm(result.waypoint - truth)), fake is not None


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    dim=st.sampled_from([2, 3]),
    drones=st.integers(min_value=7, max_value=30),
    sigma=st.sampled_from([0.5, 1.0, 2.0]),
    seed=st.integers(min_value=0, max_value=2**31),
)
# Found by this test: four of five honest reports on a short arc fit a circle that
# misses the fifth by just over τ (the solver's widened refit takes all five).
@example(dim=2, drones=7, sigma=0.5, seed=586)
def test_certified_budget_never_yields_a_far_waypoint(
    dim: int, drones: int, sigma: float, seed: int
) -> None:
    planned = plan_mission(
        PlanRequest(drones=drones, dim=dim, seed=seed, waypoints=2, sigma_m=sigma)
    )
    for step in range(planned.manifest.waypoints):
        error, _ = attack_and_solve(planned, step, seed + step)
        assert error <= planned.manifest.error_bound_m, "the liars moved the waypoint"
        assert error < float("inf"), "honest majority within budget must decide"


def test_seeded_sweep_at_larger_swarms() -> None:
    aimed = 0
    for seed, (dim, drones) in enumerate([(2, 51), (3, 51), (3, 101), (2, 101)]):
        planned = plan_mission(PlanRequest(drones=drones, dim=dim, seed=seed, waypoints=2))
        for step in range(2):
            error, did_aim = attack_and_solve(planned, step, seed * 10 + step)
            aimed += did_aim
            assert error <= planned.manifest.error_bound_m
    assert aimed > 0  # the attack really ran
