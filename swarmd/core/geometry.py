"""Robust waypoint solver: find the sphere most drones agree on, then Q = c + r·v.

Theory of operation
-------------------
Honest drones report points on one hidden circle (d = 2) or sphere (d = 3); up to f
liars report anything. `solve` looks for a sphere that at least `threshold` reports
lie within `tolerance_m` of. With the planner's certificate (threshold T = f + m* + 1,
where no sphere whose waypoint is far from the truth can hold more than m* honest
points) any such sphere is the true one, so the solver may accept the first it finds.

Search, in both modes, fits the exact sphere through d + 1 reports, counts support,
and refits a candidate by geometric least squares (Gauss-Newton from an algebraic
Kåsa start) on its inliers, then recounts:
- exhaustive: every (d+1)-subset when there are few enough. Every candidate that
  survives refit is compared, and two with waypoints far apart mean NO DECISION
  (ambiguous), never a guess.
- RANSAC: random subsets in growing batches, first accept after refit, with the trial
  count capped by the probability of drawing d + 1 inliers from a sphere holding
  `threshold` of the m reports. Far-apart rivals met along the way still abstain.

The search's arithmetic (candidate masks, refits, quick waypoints) runs in
search_kernels: compiled C where it was built, vectorised numpy otherwise, with the
same answers. This module only decides what to try and what to accept.
"""

from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass
from itertools import combinations

import numpy as np
import numpy.typing as npt

from swarmd.core.randomness import Randomness
from swarmd.core.search_kernels import KERNELS, Kernels
from swarmd.core.spheres import (
    BoolArray,
    FloatArray,
    IntArray,
    Sphere,
    fit_algebraic,
    fit_least_squares,
    refit_geometric,
    sphere_through,
    spheres_through,
    support_mask,
)
from swarmd.errors import SolverInputError

__all__ = [
    "BoolArray",
    "FloatArray",
    "IntArray",
    "NoDecision",
    "NoDecisionReason",
    "Solution",
    "SolveResult",
    "Sphere",
    "fit_algebraic",
    "fit_least_squares",
    "ransac_trials",
    "refit_geometric",
    "solve",
    "sphere_through",
    "spheres_through",
    "support_mask",
]

EXHAUSTIVE_LIMIT = 2_000  # max number of (d+1)-subsets searched exhaustively
DEFAULT_CONFIDENCE = 1.0 - 1e-9  # RANSAC: chance of drawing one all-inlier subset
MAX_RANSAC_TRIALS = 100_000
MIN_RANSAC_TRIALS = 64  # one batch, even when the bound says a single draw would do
UNIT_TOLERANCE = 1e-6
REFIT_ROUNDS = 3
PROMOTED_CANDIDATES = 4  # sub-threshold candidates refitted per batch when none reach it


class NoDecisionReason(enum.StrEnum):
    NOT_ENOUGH_SUPPORT = "not_enough_support"
    AMBIGUOUS = "ambiguous"
    TOO_MANY_OUTLIERS = "too_many_outliers"
    DEGENERATE = "degenerate"


@dataclass(frozen=True)
class Solution:
    """A decision: the sphere, its waypoint, and which reports support it."""

    sphere: Sphere
    waypoint: FloatArray
    inliers: tuple[int, ...]
    outliers: tuple[int, ...]
    rms_residual_m: float
    method: str
    trials: int

    @property
    def centre(self) -> FloatArray:
        return self.sphere.centre

    @property
    def radius(self) -> float:
        return self.sphere.radius


@dataclass(frozen=True)
class NoDecision:
    """No sphere can be trusted: hold and retry, never guess."""

    reason: NoDecisionReason
    best_support: int
    method: str
    trials: int


SolveResult = Solution | NoDecision


def solve(
    points_m: npt.ArrayLike,
    direction: npt.ArrayLike,
    *,
    tolerance_m: float,
    threshold: int,
    rng: Randomness | None = None,
    ambiguity_m: float | None = None,
    max_outliers: int | None = None,
    exhaustive_limit: int = EXHAUSTIVE_LIMIT,
    confidence: float = DEFAULT_CONFIDENCE,
    kernels: Kernels = KERNELS,
) -> SolveResult:
    """Find the waypoint Q = c + r·v from reported points, or refuse to guess.

    `points_m` is an (m, d) array of reports (d = 2 or 3), `direction` the public
    unit vector v. A sphere is accepted only when at least `threshold` reports lie
    within `tolerance_m` of it after a least-squares refit on those reports. Two
    accepted spheres whose waypoints differ by more than `ambiguity_m` (default
    4 × tolerance) give NoDecision(AMBIGUOUS). With `max_outliers` (the fault
    budget f), a sphere that more than f reports disagree with is no decision either
    (TOO_MANY_OUTLIERS): accepting it would mean more faults than assumed, which is
    exactly when a fake can win. `rng` drives RANSAC (seeded default). `kernels` picks
    the arithmetic's build (default: compiled where it was built, see search_kernels).
    Raises SolverInputError for NaN/inf, wrong shapes, a non-unit v or m < d + 1.
    """
    points, unit = _validated(points_m, direction, tolerance_m, threshold)
    if threshold > len(points):
        return NoDecision(NoDecisionReason.NOT_ENOUGH_SUPPORT, 0, "none", 0)
    search = _Search(
        points,
        unit,
        tolerance_m,
        threshold,
        ambiguity_m or 4.0 * tolerance_m,
        max_outliers=max_outliers,
        kernels=kernels,
    )
    if math.comb(len(points), points.shape[1] + 1) <= exhaustive_limit:
        result = search.exhaustive()
    else:
        result = search.ransac(rng or np.random.default_rng(0), confidence)
    if (
        isinstance(result, Solution)
        and max_outliers is not None
        and len(result.outliers) > max_outliers
    ):
        reason = NoDecisionReason.TOO_MANY_OUTLIERS
        return NoDecision(reason, len(result.inliers), result.method, result.trials)
    return result


def ransac_trials(points: int, threshold: int, dim: int, confidence: float) -> int:
    """Trials so that, if `threshold` of `points` reports share a sphere, some draw of
    d + 1 distinct reports comes only from them with probability `confidence`."""
    k = dim + 1
    if threshold < k or points < k:
        return 0
    p_all_in = math.comb(threshold, k) / math.comb(points, k)
    if p_all_in >= 1.0:
        return 1
    return min(MAX_RANSAC_TRIALS, math.ceil(math.log(1 - confidence) / math.log(1 - p_all_in)))


class _Search:
    """One solve: the points, the rules, and what the search has met so far."""

    def __init__(
        self,
        points: FloatArray,
        unit: FloatArray,
        tol: float,
        threshold: int,
        ambiguity_m: float,
        *,
        max_outliers: int | None = None,
        kernels: Kernels = KERNELS,
    ) -> None:
        # Work relative to the centroid: keeps squared distances well conditioned.
        self.origin = points.mean(axis=0)
        self.points, self.unit, self.tol = points - self.origin, unit, tol
        self.threshold, self.ambiguity_m = threshold, ambiguity_m
        self.max_outliers = max_outliers
        self.kernels = kernels
        self.best_support = 0
        self.any_well_posed = False

    def exhaustive(self) -> SolveResult:
        m, dim = self.points.shape
        index = _all_subsets(m, dim + 1)
        masks = np.vstack([self._candidate_masks(index), self._everyone()])
        return self._settle(masks, masks, "exhaustive", len(index))

    def ransac(self, rng: Randomness, confidence: float) -> SolveResult:
        m, dim = self.points.shape
        # Draws are with replacement (fast); duplicates come out degenerate, so the
        # budget is divided by the chance that d + 1 draws are distinct.
        distinct = math.prod((m - i) / m for i in range(dim + 1))
        trials = ransac_trials(m, self.threshold, dim, confidence)
        budget = max(MIN_RANSAC_TRIALS, math.ceil(trials / distinct))
        done, batch, seen = 0, MIN_RANSAC_TRIALS, np.zeros((0, m), dtype=bool)
        best: Solution | None = None
        while done < budget:
            size = min(batch, budget - done)
            fresh = self._candidate_masks(rng.integers(0, m, size=(size, dim + 1)))
            if done == 0:
                fresh = np.vstack([fresh, self._everyone()])
            seen = np.vstack([seen, fresh])
            done, batch = done + size, batch * 2
            result = self._settle(fresh, seen, "ransac", done)
            if isinstance(result, Solution):
                if self._within_budget(len(result.outliers)):
                    return result
                best = result  # more outliers than the budget: a later batch may do better
            elif result.reason == NoDecisionReason.AMBIGUOUS:
                return result
        return best if best is not None else self._no_decision("ransac", done)

    def _everyone(self) -> BoolArray:
        """The candidate 'all reports agree': the exact spheres through d + 1 noisy
        reports can each miss one report that a least-squares fit of all of them keeps."""
        return np.ones((1, len(self.points)), dtype=bool)

    def _candidate_masks(self, index: IntArray) -> BoolArray:
        """Distinct inlier masks of the exact spheres through each subset, best first
        (which ones are kept: `Kernels.candidate_masks`)."""
        found = self.kernels.candidate_masks(
            self.points, index, self.tol, self.threshold, PROMOTED_CANDIDATES
        )
        self.any_well_posed |= found.any_well_posed
        self.best_support = max(self.best_support, found.best_support)
        return found.masks

    def _settle(self, fresh: BoolArray, seen: BoolArray, method: str, trials: int) -> SolveResult:
        """Accept the first fresh candidate that survives refit with no more outliers
        than the budget (failing that, the survivor with the most inliers), unless a far
        rival among all candidates seen survives too.

        Only rivals whose quick algebraic waypoint is far from the accepted one are
        refitted, so an unattacked solve refits about once. Which candidate is accepted
        does not matter for safety: any far survivor makes the solve ambiguous.
        """
        accepted: _Accepted | None = None
        for candidate in map(self._refit, fresh):
            if candidate is None:
                continue
            if self._within_budget(int((~candidate.mask).sum())):
                accepted = candidate
                break
            # An exact fit through d + 1 noisy reports can settle on a subset and leave an
            # honest report just outside; the all-reports candidate may still keep it.
            if accepted is None or candidate.mask.sum() > accepted.mask.sum():
                accepted = candidate
        if accepted is None:
            return self._no_decision(method, trials)
        quick = self.kernels.kasa_waypoints(self.points, seen, self.unit)
        distance = np.linalg.norm(quick - accepted.waypoint, axis=1)
        for j in np.flatnonzero(~(distance <= self.ambiguity_m)):  # NaN counts as far
            rival = self._refit(seen[j])
            if rival is not None and self._far(rival.waypoint, accepted.waypoint):
                return NoDecision(NoDecisionReason.AMBIGUOUS, self.best_support, method, trials)
        return accepted.solution(self.points, self.origin, method, trials)

    def _refit(self, mask: BoolArray) -> _Accepted | None:
        """Refit on the inliers and recount until the inlier set settles."""
        refit = self.kernels.refit(self.points, mask, self.tol, self.threshold, REFIT_ROUNDS)
        self.best_support = max(self.best_support, refit.best_support)
        if refit.sphere is None or refit.mask is None:
            return None
        return _Accepted(refit.sphere, refit.mask, refit.sphere.waypoint(self.unit))

    def _within_budget(self, outliers: int) -> bool:
        return self.max_outliers is None or outliers <= self.max_outliers

    def _far(self, a: FloatArray, b: FloatArray) -> bool:
        return not bool(np.linalg.norm(a - b) <= self.ambiguity_m)  # NaN counts as far

    def _no_decision(self, method: str, trials: int) -> NoDecision:
        reason = NoDecisionReason.NOT_ENOUGH_SUPPORT
        if not self.any_well_posed:
            reason = NoDecisionReason.DEGENERATE
        return NoDecision(reason, self.best_support, method, trials)


@functools.lru_cache(maxsize=64)
def _all_subsets(m: int, k: int) -> IntArray:
    index = np.fromiter(
        (i for combo in combinations(range(m), k) for i in combo),
        dtype=np.intp,
        count=math.comb(m, k) * k,
    )
    index.setflags(write=False)
    return index.reshape(-1, k)


@dataclass(frozen=True)
class _Accepted:
    sphere: Sphere
    mask: BoolArray
    waypoint: FloatArray

    def rms(self, points: FloatArray) -> float:
        return float(np.sqrt(np.mean(self.sphere.residuals(points[self.mask]) ** 2)))

    def solution(
        self, points: FloatArray, origin: FloatArray, method: str, trials: int
    ) -> Solution:
        inliers = tuple(int(i) for i in np.flatnonzero(self.mask))
        outliers = tuple(int(i) for i in np.flatnonzero(~self.mask))
        sphere = Sphere(self.sphere.centre + origin, self.sphere.radius)
        waypoint = self.waypoint + origin
        return Solution(sphere, waypoint, inliers, outliers, self.rms(points), method, trials)


def _validated(
    points_m: npt.ArrayLike, direction: npt.ArrayLike, tolerance_m: float, threshold: int
) -> tuple[FloatArray, FloatArray]:
    try:
        points = np.asarray(points_m, dtype=np.float64)
        unit = np.asarray(direction, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise SolverInputError(f"points and direction must be numeric arrays: {err}") from err
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise SolverInputError(f"points_m must have shape (m, 2) or (m, 3), got {points.shape}")
    dim = points.shape[1]
    if unit.shape != (dim,):
        raise SolverInputError(f"direction must have shape ({dim},), got {unit.shape}")
    if not (np.all(np.isfinite(points)) and np.all(np.isfinite(unit))):
        raise SolverInputError("points and direction must be finite (no NaN or inf)")
    if abs(float(np.linalg.norm(unit)) - 1.0) > UNIT_TOLERANCE:
        raise SolverInputError(f"direction must be a unit vector, |v| = {np.linalg.norm(unit)}")
    if len(points) < dim + 1:
        raise SolverInputError(f"need at least d + 1 = {dim + 1} points, got {len(points)}")
    if not (math.isfinite(tolerance_m) and tolerance_m > 0):
        raise SolverInputError(f"tolerance_m must be positive and finite, got {tolerance_m}")
    if isinstance(threshold, bool) or not isinstance(threshold, int | np.integer):
        raise SolverInputError(f"threshold must be an integer, got {threshold!r}")
    if threshold < dim + 1:
        raise SolverInputError(f"threshold must be at least d + 1 = {dim + 1}, got {threshold}")
    return points, unit
