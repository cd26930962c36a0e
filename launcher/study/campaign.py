"""The paper's §V campaign (Fig. 9): zombies and captives along a K-waypoint mission.

Theory of operation
-------------------
A swarm of n drones flies from A through K waypoints to B. On arrival at every waypoint the
adversary turns Z ~ Poisson(λ1) honest drones into zombies, and each zombie captures Poisson(λ2)
of the remaining honest drones. The swarm is compact, so every drone is every zombie's
neighbour, and the captures at one waypoint total C ~ Poisson(λ2·Z). Zombies are capped at the
honest drones present and captures at the honest drones left after that. The losses take effect
before the swarm solves the localization problem at that waypoint: the roster that solves step
s is the swarm after the attack at waypoint s. Captured drones never come back.

Criteria (what makes one mission a success), see `Criterion`:

- paper: at least one honest drone reaches B (the paper's Fig. 9).
- protocol-leave: zombies leave too (the paper's scenario), so nobody lies, and at every step
  the roster m_s must reach the quorum, m_s >= m* + 1 + slack.
- protocol-stay: zombies stay in the swarm and lie at every later step; captives leave. The
  derived fault budget of DESIGN §4.5, f_s = floor((m_s - m* - 1 - slack) / 2), must cover the
  z_s zombies present, i.e. m_s >= 2 z_s + m* + 1 + slack with m_s = h_s + z_s.

Because m* >= d (d honest points and one liar always fix a sphere), each quorum also implies
m_s >= d + 1. The solve at A (n honest drones) is implied by the solve at waypoint 1.

Exact model. The honest count h is a Markov chain on {0..n}: one waypoint removes
min(Z, h) + min(C, h - min(Z, h)) = min(Z + C, h) drones, so h' = max(h - L, 0) with the
uncapped loss L = Z + C. Under "stay" the state is (h, z), but the step test reads only the
margin D = h - z, which falls by 2Z + C; every capped transition ends at h = 0 and D <= 0, a
failure under every criterion, so the margin clamped at 0 is itself a Markov chain of the same
form. All three criteria are thus "a clamped walk x' = max(x - X, 0) with i.i.d. decrements ends
at or above c"; x never rises, so passing the test at the last step means passing it at every
step. The transition matrix is lower-triangular Toeplitz plus an absorbing column, so it is
applied as a convolution, backwards from the final test, giving every starting n at once.

The Monte Carlo (`launcher.study.campaign_mc`) follows the dynamics literally (capped draws of h and
z, the quorum tested at every step), so it checks those reductions independently.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from swarmd.errors import ConfigError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

# Probability mass we are willing to drop from a Poisson tail (it is folded into "lose all").
TAIL_MASS = 1e-15
# Bounds that keep the pmf tables small; far beyond anything Fig. 9 asks for.
MAX_RATE = 100.0
MAX_DRONES = 10_000
MAX_WAYPOINTS = 1_000


class Criterion(enum.Enum):
    """What counts as a successful mission."""

    PAPER = "paper"
    PROTOCOL_LEAVE = "protocol-leave"
    PROTOCOL_STAY = "protocol-stay"


@dataclass(frozen=True)
class Attack:
    """The adversary of Fig. 9: λ1 zombies per waypoint, λ2 captives per zombie (means)."""

    zombie_rate: float
    capture_rate: float

    def __post_init__(self) -> None:
        for name, rate in (("λ1", self.zombie_rate), ("λ2", self.capture_rate)):
            if not math.isfinite(rate) or not 0.0 <= rate <= MAX_RATE:
                raise ConfigError(f"{name} must be finite and in [0, {MAX_RATE:g}], got {rate}")

    @property
    def label(self) -> str:
        """Legend text, e.g. `λ1=2, λ2=5`."""
        return f"λ1={self.zombie_rate:g}, λ2={self.capture_rate:g}"


@dataclass(frozen=True)
class Quorum:
    """When the localization can decide a step (DESIGN §4.5): dimension, m* and slack."""

    dim: int = 2
    m_star: int = 2
    slack: int = 0

    def __post_init__(self) -> None:
        if self.dim not in (2, 3):
            raise ConfigError(f"dimension must be 2 or 3, got {self.dim}")
        if self.m_star < self.dim:
            # d honest points plus one liar always fix a sphere, so no planner can certify less.
            raise ConfigError(f"m* must be at least d = {self.dim}, got {self.m_star}")
        if self.slack < 0:
            raise ConfigError(f"slack must be >= 0, got {self.slack}")

    @property
    def honest_margin(self) -> int:
        """The least m_s - 2 z_s with which a step decides: m* + 1 + slack."""
        return self.m_star + 1 + self.slack

    def decides(self, roster: IntArray, liars: IntArray) -> BoolArray:
        """Whether a roster of `roster` live drones, `liars` of them lying, can decide."""
        # The derived budget floor((m - m* - 1 - slack) / 2) covers the liars exactly when
        # m - 2 * liars >= m* + 1 + slack; d + 1 points are needed to fix any sphere at all.
        enough_points = roster >= self.dim + 1
        return enough_points & (roster - 2 * liars >= self.honest_margin)


def _threshold_and_weight(criterion: Criterion, quorum: Quorum) -> tuple[int, int]:
    # (least final value of the clamped walk, zombies' weight in its decrement)
    if criterion is Criterion.PAPER:
        return 1, 1
    if criterion is Criterion.PROTOCOL_LEAVE:
        return quorum.honest_margin, 1
    return quorum.honest_margin, 2


# ---------------------------------------------------------------- Poisson pmfs, numpy only


def _log_factorials(count: int) -> FloatArray:
    """log(k!) for k = 0..count-1."""
    # lgamma is accurate to an ulp; a running sum of logs drifts by ~1e-13 at k ~ 100.
    return np.array([math.lgamma(k + 1.0) for k in range(count)], dtype=np.float64)


def poisson_pmf(means: FloatArray, support: int) -> FloatArray:
    """P(Poisson(mean) = k) for each mean (rows) and k = 0..support-1 (columns), in log space."""
    counts = np.arange(support, dtype=np.float64)
    column = np.asarray(means, dtype=np.float64)[:, None]
    # log(0) is avoided (k * log 0 would be nan); rows with mean 0 are a point mass at k = 0.
    safe_log = np.log(np.where(column > 0.0, column, 1.0))
    pmf = np.exp(counts * safe_log - column - _log_factorials(support))
    point_mass = (counts == 0).astype(np.float64)
    result: FloatArray = np.where(column > 0.0, pmf, point_mass)
    return result


def zombie_pmf(rate: float) -> FloatArray:
    """P(Z = z) for z = 0..z_max, where P(Z > z_max) < TAIL_MASS."""
    # Chernoff puts the tail beyond this bound far below 1e-15 for every rate <= MAX_RATE.
    bound = math.ceil(rate + 12.0 * math.sqrt(rate) + 40.0)
    pmf: FloatArray = poisson_pmf(np.array([rate]), bound)[0]
    upper_tail = np.cumsum(pmf[::-1])[::-1] - pmf  # P(Z > z), summed small-first for accuracy
    last = int(np.argmax(upper_tail < TAIL_MASS))
    return pmf[: last + 1]


def step_loss_pmf(attack: Attack, zombie_weight: int, size: int) -> tuple[FloatArray, float]:
    """Distribution of one waypoint's decrement X = w·Z + C, with C | Z ~ Poisson(λ2·Z).

    Returns (P(X = k) for k = 0..size, P(X > size)). w = 1 gives the drones lost; w = 2 the fall
    of the honest-minus-zombies margin when zombies stay. Mass dropped by truncation is counted
    in the second value, so the two always sum to 1.
    """
    zombies = zombie_pmf(attack.zombie_rate)
    zombies = zombies[: size // zombie_weight + 1]  # more zombies always exceed `size`
    counts = np.arange(len(zombies))
    captures = poisson_pmf(attack.capture_rate * counts.astype(np.float64), size + 1)
    # Loss k = w·z + c: gather captures[z, k - w·z] for every (z, k) at once.
    offset = np.arange(size + 1)[None, :] - zombie_weight * counts[:, None]
    shifted = np.where(offset >= 0, captures[counts[:, None], np.maximum(offset, 0)], 0.0)
    pmf = zombies @ shifted
    return pmf, max(0.0, 1.0 - float(pmf.sum()))


def _fold_negligible_tail(pmf: FloatArray, tail: float) -> tuple[FloatArray, float]:
    # Dropping the last entries whose total is below TAIL_MASS keeps each convolution short.
    upper_tail = np.cumsum(pmf[::-1])[::-1]
    keep = max(1, int(np.count_nonzero(upper_tail >= TAIL_MASS)))
    return pmf[:keep], tail + float(pmf[keep:].sum())


# ---------------------------------------------------------------------------- exact model


def clamped_walk_success(
    pmf: FloatArray, tail: float, threshold: int, steps: int, size: int
) -> FloatArray:
    """P(x_steps >= threshold | x_0 = x) for x = 0..size, where x' = max(x - X, 0).

    `pmf[k]` = P(X = k) and `tail` = P(X >= len(pmf)). Backward recursion V' = T V with the
    Toeplitz transition matrix T applied as a convolution; column 0 of T absorbs overshoots.
    """
    pmf, tail = _fold_negligible_tail(pmf, tail)
    overshoot = tail + np.concatenate((np.cumsum(pmf[::-1])[::-1][1:], [0.0]))  # P(X > x)
    overshoot = np.concatenate((overshoot, np.full(max(0, size + 1 - len(pmf)), tail)))
    values = (np.arange(size + 1) >= threshold).astype(np.float64)
    for _ in range(steps):
        values = np.convolve(values, pmf)[: size + 1] + overshoot[: size + 1] * values[0]
    return np.clip(values, 0.0, 1.0)


def success_curve(
    attack: Attack, criterion: Criterion, quorum: Quorum, waypoints: int, max_drones: int
) -> FloatArray:
    """Exact P(mission succeeds) for every initial swarm size n = 0..max_drones (index n)."""
    threshold, weight = _threshold_and_weight(criterion, quorum)
    pmf, tail = step_loss_pmf(attack, weight, max_drones)
    return clamped_walk_success(pmf, tail, threshold, waypoints, max_drones)
