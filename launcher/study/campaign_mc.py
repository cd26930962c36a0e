"""Monte-Carlo estimate of the campaign's success rates (see `launcher.study.campaign`).

Every mission is flown literally: at each waypoint draw (Z, C), cap the zombies at the honest
drones and the captives at those left, keep the zombies' running total, and test the quorum at
every step. Nothing here uses the reductions the exact model relies on (loss = min(Z + C, h),
the margin h - z, "last step decides"), so agreement between the two checks them.

All trials of a chunk advance together, one waypoint at a time. One waypoint's (Z, C) pair
comes from a single 64-bit draw by inverse CDF over a table of (z, c) cells with a guide table
(Chen and Asau's indexed search), several times faster than numpy's Poisson sampler on arrays
of means; the table is exact up to the 1e-15 tails of `launcher.study.campaign`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np
import numpy.typing as npt

from launcher.study.campaign import (
    Attack,
    BoolArray,
    Criterion,
    FloatArray,
    IntArray,
    Quorum,
    poisson_pmf,
    zombie_pmf,
)
from swarmd.errors import ConfigError

UIntArray = npt.NDArray[np.uint64]

# Trials simulated at once: large enough to amortise numpy calls, small enough for the cache.
DEFAULT_CHUNK = 1 << 16


@dataclass(frozen=True)
class WaypointSampler:
    """Draws one waypoint's (zombies, captives) for many trials at once.

    Counts above `cap` are lumped into the cell at `cap`. A swarm that starts with `cap` drones
    never has more than `cap` honest ones, so the capped losses min(Z, h) and min(C, h) are
    the same as with the full Poisson tails.
    """

    cdf_bits: UIntArray  # P(cell <= k) scaled to 2**64, so raw 64-bit draws compare directly
    guide: IntArray  # guide[j]: first cell whose cdf exceeds j / len(guide)
    guide_shift: np.uint64  # a raw draw's top bits index the guide
    zombies: IntArray
    captives: IntArray

    @classmethod
    def build(cls, attack: Attack, cap: int) -> WaypointSampler:
        """Tabulate P(Z = z, C = c) for z, c = 0..cap and build the guide table."""
        zombie_weights = _lumped(zombie_pmf(attack.zombie_rate), cap)
        rows = [_capture_row(attack.capture_rate * z, cap) for z in range(len(zombie_weights))]
        weights = np.concatenate([w * row for w, row in zip(zombie_weights, rows, strict=True)])
        cdf = np.cumsum(weights)
        cdf /= cdf[-1]  # monotone, and exactly 1.0 at the end
        cdf_bits = np.where(cdf < 1.0, cdf * 2.0**64, 0.0).astype(np.uint64)
        cdf_bits[cdf >= 1.0] = np.iinfo(np.uint64).max  # every draw lands in some cell
        # A guide about twice the table's length leaves most draws no search at all.
        guide_bits = max(1, (2 * len(cdf) - 1).bit_length())
        shift = np.uint64(64 - guide_bits)
        starts = np.arange(1 << guide_bits, dtype=np.uint64) << shift
        return cls(
            cdf_bits=cdf_bits,
            guide=np.searchsorted(cdf_bits, starts, side="right").astype(np.int64),
            guide_shift=shift,
            zombies=np.repeat(np.arange(len(rows), dtype=np.int64), [len(r) for r in rows]),
            captives=np.concatenate([np.arange(len(r), dtype=np.int64) for r in rows]),
        )

    def draw(self, rng: np.random.Generator, size: int) -> tuple[IntArray, IntArray]:
        """(zombies, captives) for `size` independent waypoints, before capping."""
        # Raw 64-bit words, not rng.random(): converting floats to indices costs more than
        # the draw, and 64-bit words resolve every cell the float64 cdf can tell apart.
        raw: UIntArray = rng.bit_generator.random_raw(size)
        cell = np.take(self.guide, (raw >> self.guide_shift).astype(np.int64))
        # The guide's cell is right for most draws; the rest get a binary search (a walk would
        # crawl through the many tiny tail cells that share the last guide bucket).
        behind = np.flatnonzero(np.take(self.cdf_bits, cell) <= raw)
        found = np.searchsorted(self.cdf_bits, raw[behind], side="right")
        cell[behind] = np.minimum(found, len(self.cdf_bits) - 1)
        return np.take(self.zombies, cell), np.take(self.captives, cell)


def _lumped(pmf: FloatArray, cap: int) -> FloatArray:
    # Keep k = 0..cap and give the last kept cell everything above it, so the row sums to 1.
    kept = pmf[: cap + 1].copy()
    kept[-1] = max(0.0, 1.0 - float(kept[:-1].sum()))
    return kept


def _capture_row(mean: float, cap: int) -> FloatArray:
    # Beyond this bound a Poisson(mean) tail is far below 1e-15 (as in `zombie_pmf`).
    support = min(cap, math.ceil(mean + 12.0 * math.sqrt(mean) + 40.0)) + 1
    return _lumped(poisson_pmf(np.array([mean]), support)[0], cap)


def simulate_missions(
    attack: Attack,
    quorum: Quorum,
    *,
    waypoints: int,
    drones: int,
    trials: int,
    rng: np.random.Generator,
    chunk: int = DEFAULT_CHUNK,
) -> dict[Criterion, int]:
    """Fly `trials` missions of `drones` drones; count the successes under every criterion."""
    sampler = WaypointSampler.build(attack, drones)
    successes = dict.fromkeys(Criterion, 0)
    for size in _chunk_sizes(trials, chunk):
        outcome = _simulate_chunk(sampler, quorum, waypoints, np.full(size, drones), rng)
        for criterion, passed in outcome.items():
            successes[criterion] += int(np.count_nonzero(passed))
    return successes


def _chunk_sizes(total: int, chunk: int) -> Iterator[int]:
    full, rest = divmod(total, chunk)
    yield from [chunk] * full
    if rest:
        yield rest


def _simulate_chunk(
    sampler: WaypointSampler,
    quorum: Quorum,
    waypoints: int,
    honest: IntArray,
    rng: np.random.Generator,
) -> dict[Criterion, BoolArray]:
    zombies_total = np.zeros_like(honest)
    no_liars = np.zeros_like(honest)
    leave_ok = np.ones(honest.shape, dtype=np.bool_)
    stay_ok = np.ones(honest.shape, dtype=np.bool_)
    for _ in range(waypoints):
        zombies, captives = sampler.draw(rng, len(honest))
        zombies = np.minimum(zombies, honest)  # no more zombies than honest drones
        honest -= zombies
        honest -= np.minimum(captives, honest)  # and no more captives than are left
        zombies_total += zombies
        leave_ok &= quorum.decides(honest, no_liars)
        stay_ok &= quorum.decides(honest + zombies_total, zombies_total)
    return {
        Criterion.PAPER: honest >= 1,
        Criterion.PROTOCOL_LEAVE: leave_ok,
        Criterion.PROTOCOL_STAY: stay_ok,
    }


def wilson_interval(
    successes: IntArray, trials: int, confidence: float = 0.95
) -> tuple[FloatArray, FloatArray]:
    """Wilson score interval for binomial proportions (element-wise), as (lower, upper)."""
    if trials < 1 or not 0.0 < confidence < 1.0:
        raise ConfigError(f"need trials >= 1 and 0 < confidence < 1, got {trials}, {confidence}")
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    rate = np.asarray(successes, dtype=np.float64) / trials
    denominator = 1.0 + z * z / trials
    centre = (rate + z * z / (2.0 * trials)) / denominator
    half = z * np.sqrt(rate * (1.0 - rate) / trials + z * z / (4.0 * trials**2)) / denominator
    # At 0 or `trials` successes the bound is exactly 0 or 1; rounding would leave ~1e-17.
    lower = np.where(rate <= 0.0, 0.0, np.clip(centre - half, 0.0, 1.0))
    upper = np.where(rate >= 1.0, 1.0, np.clip(centre + half, 0.0, 1.0))
    return lower, upper
