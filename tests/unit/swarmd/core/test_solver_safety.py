"""Safety of the solver at the planner's certified budget, against a rushing colluder.

The colluders see the honest reports and put all their own reports on the far fake
sphere that catches the most of them (`adversary.attacks.aim_collusion`). With the
fault budget and threshold the planner certified, the solver must never output a
waypoint further than the error bound from the truth, and (liveness) must decide.

The certificate assumes each honest report lies within 2σ of its true point
(launcher.planning.certificate.noise_band_m); the noise here is Gaussian clipped to that.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from adversary.attacks import aim_collusion
from launcher.planning.plan import PlannedMission, PlanRequest, plan_mission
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


MISSIONS = dict(
    dim=st.sampled_from([2, 3]),
    drones=st.integers(min_value=7, max_value=30),
    sigma=st.sampled_from([0.5, 1.0, 2.0]),
    seed=st.integers(min_value=0, max_value=2**31),
)


def errors(dim: int, drones: int, sigma: float, seed: int) -> tuple[list[float], float]:
    """Each step's waypoint error under attack (inf: no decision), and the bound E."""
    planned = plan_mission(
        PlanRequest(drones=drones, dim=dim, seed=seed, waypoints=2, sigma_m=sigma)
    )
    steps = range(planned.manifest.waypoints)
    found = [attack_and_solve(planned, step, seed + step)[0] for step in steps]
    return found, planned.manifest.error_bound_m


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**MISSIONS)
def test_certified_budget_never_yields_a_far_waypoint(
    dim: int, drones: int, sigma: float, seed: int
) -> None:
    found, bound = errors(dim, drones, sigma, seed)
    assert all(e <= bound or e == float("inf") for e in found), "the liars moved the waypoint"


# Liveness on a fixed set of missions (derandomized): new random ones can meet the known
# gap below, which is a missed decision, never a wrong one.
@settings(
    max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(**MISSIONS)
def test_certified_budget_decides(dim: int, drones: int, sigma: float, seed: int) -> None:
    found, bound = errors(dim, drones, sigma, seed)
    assert all(e <= bound for e in found), "honest majority within budget must decide"


@pytest.mark.xfail(strict=True, reason="known liveness gap (docs/solver.md, Known gaps)")
def test_known_gap_four_reports_on_a_short_arc_hide_the_fifth() -> None:
    # Found by hypothesis: four honest reports on a short arc fit a circle that misses
    # the fifth by just over τ, while the fit of all five keeps each within 1 m. Refitting
    # on every report within 2τ fixed it and let a fake win beyond the budget
    # (tests/sim/test_beyond_budget.py), so it stays open. Strict: a fix shows up here.
    found, bound = errors(dim=2, drones=7, sigma=0.5, seed=586)
    assert all(e <= bound for e in found)


def test_seeded_sweep_at_larger_swarms() -> None:
    aimed = 0
    for seed, (dim, drones) in enumerate([(2, 51), (3, 51), (3, 101), (2, 101)]):
        planned = plan_mission(PlanRequest(drones=drones, dim=dim, seed=seed, waypoints=2))
        for step in range(2):
            error, did_aim = attack_and_solve(planned, step, seed * 10 + step)
            aimed += did_aim
            assert error <= planned.manifest.error_bound_m
    assert aimed > 0  # the attack really ran
