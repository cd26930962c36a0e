"""The geometry certificate: how many honest points can a far fake sphere catch?

For one step the planner knows everything: the true sphere, every drone's point, v.
It attacks its own layout with the strongest fakes it knows (`adversary.attacks`),
counting an honest point as caught when it lies within the band b = τ + 2σ of the
fake (τ is the solver's tolerance; 2σ covers the GNSS noise that moves a report).
A fake counts only if it moves the waypoint by more than the error bound E.

m* is the largest catch found, and never less than d (d honest points always lie on
some far sphere). The solver's threshold T = f + m* + 1 then guarantees that any
sphere it accepts holds at least m* + 1 honest points, so its waypoint is within E.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adversary.attacks import all_candidates, best_fake
from swarmd.core.geometry import FloatArray


@dataclass(frozen=True)
class StepCertificate:
    m_star: int
    radius_m: float


def noise_band_m(tolerance_m: float, sigma_m: float) -> float:
    """The band around a fake sphere inside which a noisy honest report may fall."""
    return tolerance_m + 2.0 * sigma_m


def certify_step(
    points_m: FloatArray,
    centre_m: FloatArray,
    radius_m: float,
    direction: FloatArray,
    *,
    tolerance_m: float,
    sigma_m: float,
    error_bound_m: float,
    rng: np.random.Generator,
) -> StepCertificate:
    """m* for one step's layout: the best catch of any fake moving Q beyond E."""
    band = noise_band_m(tolerance_m, sigma_m)
    candidates = all_candidates(
        points_m, centre_m, radius_m, direction, band_m=band, shift_m=band, rng=rng
    )
    true_waypoint = centre_m + radius_m * direction
    fake = best_fake(
        points_m,
        direction,
        candidates,
        band_m=band,
        true_waypoint=true_waypoint,
        min_shift_m=error_bound_m,
    )
    dim = points_m.shape[1]
    m_star = max(dim, fake.catch if fake is not None else 0)
    return StepCertificate(m_star=m_star, radius_m=radius_m)


def max_fault_budget(drones: int, m_star: int, slack: int) -> int:
    """The largest f with drones > 2f + m* + slack (negative when none exists)."""
    return (drones - m_star - 1 - slack) // 2
