"""Spheres and fits: the numerical primitives under the waypoint solver.

Exact spheres through d + 1 points (vectorised, degeneracy-safe), the algebraic Kåsa
fit, geometric least squares (Gauss-Newton), and support counting. Pure numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

# |det| / product of row norms below this means collinear or coplanar points.
DEGENERACY_RATIO = 1e-9
GAUSS_NEWTON_STEPS = 25


@dataclass(frozen=True)
class Sphere:
    """A circle (d = 2) or sphere (d = 3)."""

    centre: FloatArray
    radius: float

    def residuals(self, points_m: FloatArray) -> FloatArray:
        """Signed distance of each point from the surface (positive outside)."""
        return np.asarray(np.linalg.norm(points_m - self.centre, axis=1) - self.radius)

    def waypoint(self, direction: FloatArray) -> FloatArray:
        return np.asarray(self.centre + self.radius * direction)


def spheres_through(subsets_m: FloatArray) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Exact spheres through each set of d + 1 points, vectorised.

    `subsets_m` has shape (N, d+1, d). Returns centres (N, d), radii (N,) and a mask
    of the subsets that were well-posed (not collinear or coplanar); the centres and
    radii of the others are NaN.
    """
    anchor = subsets_m[:, 0, :]
    rel = subsets_m[:, 1:, :] - anchor[:, None, :]  # rows a_i; solve a_i·x = |a_i|²/2
    half_sq = 0.5 * np.einsum("nij,nij->ni", rel, rel)
    # Cramer's rule in closed form: far faster than batched LAPACK for 2x2 and 3x3.
    if rel.shape[1] == 2:
        a, b = rel[:, 0], rel[:, 1]
        det = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        numer = np.stack(
            [
                half_sq[:, 0] * b[:, 1] - half_sq[:, 1] * a[:, 1],
                half_sq[:, 1] * a[:, 0] - half_sq[:, 0] * b[:, 0],
            ],
            axis=1,
        )
    else:
        # Rows b×c, c×a, a×b of every subset at once (the adjugate's columns).
        crosses = _cross(rel[:, _NEXT], rel[:, _AFTER_NEXT])
        det = np.einsum("ni,ni->n", rel[:, 0], crosses[:, 0])
        numer = np.einsum("ni,nij->nj", half_sq, crosses)
    scale = np.prod(np.linalg.norm(rel, axis=2), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ok = np.abs(det) > DEGENERACY_RATIO * scale
        offset = numer / np.where(ok, det, np.nan)[:, None]
    ok &= np.all(np.isfinite(offset), axis=1)
    centres = np.where(ok[:, None], anchor + offset, np.nan)
    radii = np.where(ok, np.sqrt(np.einsum("ni,ni->n", offset, offset)), np.nan)
    return centres, radii, ok


_NEXT, _AFTER_NEXT = [1, 2, 0], [2, 0, 1]


def _cross(u: FloatArray, w: FloatArray) -> FloatArray:
    """u × w along the last axis (np.cross spends most of its time on axis checks)."""
    return np.asarray(u[..., _NEXT] * w[..., _AFTER_NEXT] - u[..., _AFTER_NEXT] * w[..., _NEXT])


def sphere_through(points_m: npt.ArrayLike) -> Sphere | None:
    """The exact sphere through d + 1 points, or None when they are degenerate."""
    subset = np.asarray(points_m, dtype=np.float64)[None, ...]
    centres, radii, ok = spheres_through(subset)
    return Sphere(centres[0], float(radii[0])) if ok[0] else None


def fit_algebraic(points_m: FloatArray) -> Sphere | None:
    """Kåsa fit: least squares on |p|² = 2p·c + k, on centred and scaled points."""
    if len(points_m) < points_m.shape[1] + 1:
        return None  # fewer than d + 1 points fix no sphere
    mean = points_m.mean(axis=0)
    scale = float(np.abs(points_m - mean).max()) or 1.0
    local = (points_m - mean) / scale
    design = np.hstack([2.0 * local, np.ones((len(local), 1))])
    target = np.einsum("ij,ij->i", local, local)
    solution, _, rank, _ = np.linalg.lstsq(design, target, rcond=None)
    if rank < design.shape[1]:
        return None
    centre_local = solution[:-1]
    radius_sq = solution[-1] + centre_local @ centre_local
    if radius_sq <= 0:
        return None
    return Sphere(mean + scale * centre_local, scale * math.sqrt(radius_sq))


def refit_geometric(points_m: FloatArray, start: Sphere) -> Sphere:
    """Geometric least squares (Gauss-Newton on |p - c| - r) from `start`."""
    centre, radius = start.centre.copy(), start.radius
    # One Jacobian buffer for every step: its last column (d residual / d r) is -1.
    jacobian = np.empty((len(points_m), points_m.shape[1] + 1))
    jacobian[:, -1] = -1.0
    for _ in range(GAUSS_NEWTON_STEPS):
        diff = centre - points_m  # minus (p - c): d residual / d c = -(p - c) / |p - c|
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        if not dist.all():
            break
        np.divide(diff, dist[:, None], out=jacobian[:, :-1])
        # The normal equations of a (d + 1)-column Jacobian: one small solve instead of
        # an SVD. They are singular only when the points are (nearly) degenerate, and
        # then the step is left to least squares, as before.
        residual = radius - dist
        try:
            step = np.linalg.solve(jacobian.T @ jacobian, jacobian.T @ residual)
        except np.linalg.LinAlgError:
            step = np.linalg.lstsq(jacobian, residual, rcond=None)[0]
        centre, radius = centre + step[:-1], radius + float(step[-1])
        if math.sqrt(float(step @ step)) < 1e-9 * max(1.0, abs(radius)):
            break
    return Sphere(centre, abs(radius))


def fit_least_squares(points_m: FloatArray, start: Sphere | None = None) -> Sphere | None:
    """Best-fit sphere: algebraic start (unless given), then geometric refinement."""
    initial = start or fit_algebraic(points_m)
    if initial is None or len(points_m) < points_m.shape[1] + 1:
        return initial
    refined = refit_geometric(points_m, initial)
    return refined if np.all(np.isfinite(refined.centre)) else initial


def support_mask(
    points_m: FloatArray, centres: FloatArray, radii: FloatArray, tol: float
) -> BoolArray:
    """(N, m) mask: report j lies within `tol` of candidate sphere i."""
    # |p - c|² from one matrix product; compare squared distances with (r ± tol)².
    dist_sq = (
        np.einsum("ij,ij->i", points_m, points_m)[None, :]
        - 2.0 * centres @ points_m.T
        + np.einsum("ij,ij->i", centres, centres)[:, None]
    )
    inner = np.maximum(radii - tol, 0.0) ** 2
    outer = (radii + tol) ** 2
    return np.asarray((dist_sq >= inner[:, None]) & (dist_sq <= outer[:, None]))


def batched_kasa_waypoints(points: FloatArray, masks: BoolArray, unit: FloatArray) -> FloatArray:
    """Algebraic (Kåsa) waypoint of every mask at once; NaN where ill-posed."""
    mean = points.mean(axis=0)
    scale = float(np.abs(points - mean).max()) or 1.0
    local = (points - mean) / scale
    design = np.hstack([2.0 * local, np.ones((len(local), 1))])
    target = np.einsum("ij,ij->i", local, local)
    weights = masks.astype(np.float64)
    # Every mask's normal equations at once, as two matrix products (einsum over three
    # operands does not reach BLAS and was most of this function's time).
    size = design.shape[1]
    outer = (design[:, :, None] * design[:, None, :]).reshape(len(design), size * size)
    normal = (weights @ outer).reshape(len(masks), size, size)
    rhs = weights @ (design * target[:, None])
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.abs(np.linalg.det(normal)) > 1e-12
        safe = np.where(ok[:, None, None], normal, np.eye(normal.shape[1]))
        sol = np.linalg.solve(safe, rhs[..., None])[..., 0]
        centre = sol[:, :-1]
        radius = np.sqrt(sol[:, -1] + np.einsum("ka,ka->k", centre, centre))
    waypoint = mean + scale * (centre + radius[:, None] * unit)
    return np.where(ok[:, None], waypoint, np.nan)
