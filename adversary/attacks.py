"""Fake spheres: the geometry of the strongest attacks we know on one step.

Liars win a step when the solver accepts a sphere whose waypoint is far from the
truth. Such a sphere holds the liars' own reports plus every honest report that
happens to lie within the tolerance band of it: its *catch*. This module generates
candidate fake spheres in three families and scores them by catch:

- tangent: a far sphere tangent to the true one at direction w (internally or
  externally, shifted by the band so that it straddles the true surface). Near the
  point opposite v this is the cap attack of DESIGN §5; it needs only the true
  sphere, which any d + 1 colluding insiders know from their own clues.
- greedy: spheres through d honest points (the paper's Fig. 4 attack), scanning the
  one-parameter family of spheres through them.
- shifted: spheres through d + 1 honest points each pushed radially by just under
  the tolerance, which bites where honest points cluster.

The planner uses `best_fake` to certify its layouts (m* = the largest catch of a far
fake); the lying behaviours use it to aim. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmd.core.geometry import (
    FloatArray,
    IntArray,
    fit_least_squares,
    spheres_through,
    support_mask,
)

TANGENT_RADIUS_RATIOS = np.geomspace(0.05, 200.0, 48)
GREEDY_FAMILY_SIZE = 48
FIBONACCI_DIRECTIONS = 256
MAX_SUBSETS = 1500
CHUNK = 4096  # candidates scored per batch, to bound memory at n ≈ 100
SHIFT_FRACTION = 0.98  # "just under" the tolerance


@dataclass(frozen=True)
class FakeSphere:
    """A candidate lie: its sphere, its waypoint and the honest points it catches."""

    centre: FloatArray
    radius: float
    waypoint: FloatArray
    caught: tuple[int, ...]

    @property
    def catch(self) -> int:
        return len(self.caught)


@dataclass(frozen=True)
class Candidates:
    centres: FloatArray
    radii: FloatArray

    @staticmethod
    def join(parts: list[Candidates]) -> Candidates:
        dim = parts[0].centres.shape[1]
        centres = np.vstack([p.centres for p in parts] or [np.zeros((0, dim))])
        return Candidates(centres, np.concatenate([p.radii for p in parts]))


def best_fake(
    honest_m: FloatArray,
    direction: FloatArray,
    candidates: Candidates,
    *,
    band_m: float,
    true_waypoint: FloatArray,
    min_shift_m: float,
) -> FakeSphere | None:
    """The candidate that catches most honest points while moving Q at least
    `min_shift_m` from `true_waypoint`; ties go to the larger shift."""
    ok = np.isfinite(candidates.radii) & (candidates.radii > 0)
    centres, radii = candidates.centres[ok], candidates.radii[ok]
    waypoints = centres + radii[:, None] * direction
    shift = np.linalg.norm(waypoints - true_waypoint, axis=1)
    far = np.flatnonzero(shift >= min_shift_m)
    if far.size == 0:
        return None
    best_i, best_key = -1, (-1, -1.0)
    for start in range(0, far.size, CHUNK):
        chunk = far[start : start + CHUNK]
        counts = support_mask(honest_m, centres[chunk], radii[chunk], band_m).sum(axis=1)
        i = int(np.lexsort((shift[chunk], counts))[-1])
        key = (int(counts[i]), float(shift[chunk][i]))
        if key > best_key:
            best_i, best_key = int(chunk[i]), key
    mask = support_mask(honest_m, centres[best_i : best_i + 1], radii[best_i : best_i + 1], band_m)
    caught = tuple(int(j) for j in np.flatnonzero(mask[0]))
    return FakeSphere(centres[best_i], float(radii[best_i]), waypoints[best_i], caught)


def tangent_candidates(
    centre: FloatArray, radius: float, band_m: float, directions: FloatArray
) -> Candidates:
    """Spheres tangent to the true one at each direction, straddling it by ±band."""
    ratios = TANGENT_RADIUS_RATIOS * radius
    w = directions[:, None, None, :]  # (W, 1, 1, d)
    fake_r = ratios[None, :, None]  # (1, R, 1)
    offset = np.array([-band_m, band_m])[None, None, :]  # (1, 1, 2)
    parts = []
    for side in (-1.0, 1.0):  # internal tangency (centres on the same side) or external
        touch = radius + offset
        centres = centre + (touch - side * fake_r)[..., None] * w  # (W, R, 2, d)
        radii = np.broadcast_to(fake_r, centres.shape[:-1])
        parts.append(Candidates(centres.reshape(-1, len(centre)), radii.ravel()))
    return Candidates.join(parts)


def greedy_candidates(honest_m: FloatArray, subsets: IntArray) -> Candidates:
    """For each d-subset of honest points, a fan of spheres through exactly them."""
    pts = honest_m[subsets]  # (S, d, d)
    dim = honest_m.shape[1]
    if dim == 2:
        mid = pts.mean(axis=1)
        chord = pts[:, 1] - pts[:, 0]
        axis = np.stack([-chord[:, 1], chord[:, 0]], axis=1)
        half = 0.5 * np.linalg.norm(chord, axis=1)
        foot = mid
    else:
        foot, half, axis = _circumcircles(pts)
    norm = np.linalg.norm(axis, axis=1)
    good = (norm > 0) & np.isfinite(half) & (half > 0)
    axis = axis[good] / norm[good, None]
    foot, half = foot[good], half[good]
    angles = np.linspace(-0.5 * np.pi, 0.5 * np.pi, GREEDY_FAMILY_SIZE + 2)[1:-1]
    offsets = half[:, None] * np.tan(angles)[None, :]  # centre distance along the axis
    centres = foot[:, None, :] + offsets[..., None] * axis[:, None, :]
    radii = np.hypot(half[:, None], offsets)
    return Candidates(centres.reshape(-1, dim), radii.ravel())


def shifted_candidates(
    honest_m: FloatArray, subsets: IntArray, centre: FloatArray, shift_m: float
) -> Candidates:
    """Spheres through d + 1 honest points, each pushed radially by ±shift_m."""
    dim = honest_m.shape[1]
    k = dim + 1
    signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * k, indexing="ij")).reshape(k, -1).T  # (2^k, k)
    pts = honest_m[subsets]  # (S, k, d)
    radial = pts - centre
    radial /= np.linalg.norm(radial, axis=2, keepdims=True)
    moved = pts[:, None] + (SHIFT_FRACTION * shift_m * signs)[None, :, :, None] * radial[:, None]
    centres, radii, _ = spheres_through(moved.reshape(-1, k, dim))
    return Candidates(centres, radii)


def neighbour_subsets(points_m: FloatArray, size: int, rng: np.random.Generator) -> IntArray:
    """Subsets of `size` points: each point with its nearest neighbours, plus random ones."""
    m = len(points_m)
    if m < size:
        return np.zeros((0, size), dtype=np.intp)
    dist = np.linalg.norm(points_m[:, None] - points_m[None, :], axis=2)
    nearest = np.argsort(dist, axis=1)[:, : min(m, size + 2)]
    local = [
        np.sort(row[[0, *pick]]) for row in nearest for pick in _neighbour_picks(len(row), size)
    ]
    random_count = max(0, MAX_SUBSETS - len(local))
    randoms = [np.sort(rng.choice(m, size=size, replace=False)) for _ in range(random_count)]
    return np.unique(np.array(local + randoms, dtype=np.intp), axis=0)


def _neighbour_picks(row_len: int, size: int) -> list[list[int]]:
    """Which of a point's nearest neighbours to combine with it (a few patterns)."""
    if size == 1:
        return [[]]
    spare = list(range(1, row_len))
    picks = [spare[: size - 1]]
    if len(spare) >= size:
        picks.append(spare[1:size])
        picks.append([spare[0], *spare[2:size]])
    return picks


def fibonacci_directions(dim: int, count: int = FIBONACCI_DIRECTIONS) -> FloatArray:
    """Evenly spread unit vectors: on the circle (d = 2) or the sphere (d = 3)."""
    i = np.arange(count) + 0.5
    if dim == 2:
        angle = 2 * np.pi * i / count
        return np.stack([np.cos(angle), np.sin(angle)], axis=1)
    z = 1 - 2 * i / count
    azimuth = np.pi * (1 + 5**0.5) * i
    ring = np.sqrt(1 - z**2)
    return np.stack([ring * np.cos(azimuth), ring * np.sin(azimuth), z], axis=1)


def all_candidates(
    honest_m: FloatArray,
    centre: FloatArray,
    radius: float,
    direction: FloatArray,
    *,
    band_m: float,
    shift_m: float,
    rng: np.random.Generator,
) -> Candidates:
    """Every family at once, aimed at one true sphere and its honest points."""
    dim = honest_m.shape[1]
    units = (honest_m - centre) / radius
    directions = np.vstack([fibonacci_directions(dim), -direction, units])
    parts = [tangent_candidates(centre, radius, band_m, directions)]
    parts.append(greedy_candidates(honest_m, neighbour_subsets(honest_m, dim, rng)))
    parts.append(
        shifted_candidates(honest_m, neighbour_subsets(honest_m, dim + 1, rng), centre, shift_m)
    )
    return Candidates.join(parts)


def _circumcircles(tri: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Centre, radius and plane normal of the circle through each triple of 3-D points."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac = b - a, c - a
    normal = np.cross(ab, ac)
    denom = 2.0 * np.einsum("ni,ni->n", normal, normal)
    with np.errstate(divide="ignore", invalid="ignore"):
        term = (
            np.einsum("ni,ni->n", ac, ac)[:, None] * np.cross(normal, ab)
            + np.einsum("ni,ni->n", ab, ab)[:, None] * np.cross(ac, normal)
        ) / denom[:, None]
    return a + term, np.linalg.norm(term, axis=1), normal


def aim_collusion(
    honest_reports_m: FloatArray,
    direction: FloatArray,
    *,
    liars: int,
    tolerance_m: float,
    min_shift_m: float,
    rng: np.random.Generator,
) -> FloatArray | None:
    """Reports for `liars` colluders who have seen the honest reports (a rushing
    adversary): all on the fake sphere that catches the most honest reports while
    moving Q at least `min_shift_m` from the honest fit. None if no such fake exists."""
    estimate = fit_least_squares(honest_reports_m)
    if estimate is None:
        return None
    band = SHIFT_FRACTION * tolerance_m  # stay just inside the solver's tolerance
    candidates = all_candidates(
        honest_reports_m,
        estimate.centre,
        estimate.radius,
        direction,
        band_m=band,
        shift_m=band,
        rng=rng,
    )
    fake = best_fake(
        honest_reports_m,
        direction,
        candidates,
        band_m=band,
        true_waypoint=estimate.waypoint(direction),
        min_shift_m=min_shift_m,
    )
    if fake is None:
        return None
    return points_on(fake.centre, fake.radius, liars, rng)


def points_on(
    centre: FloatArray, radius: float, count: int, rng: np.random.Generator
) -> FloatArray:
    """`count` distinct, well-spread points on a sphere, randomly rotated."""
    dim = len(centre)
    dirs = fibonacci_directions(dim, max(count, 1))[:count]
    rotation = np.linalg.qr(rng.normal(size=(dim, dim)))[0]
    return np.asarray(centre + radius * dirs @ rotation.T)
