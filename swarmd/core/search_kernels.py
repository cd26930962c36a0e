"""The waypoint search's three hot loops, behind one interface, in two builds.

`_Search` in geometry.py decides what to try and what to accept; these kernels do the
arithmetic: the inlier masks of the exact spheres through candidate subsets, the
refit-and-recount loop on one mask, and quick algebraic waypoints for many masks.

- `CompiledKernels` runs swarmd/core/_kernels.c, built by `pip install` where a C
  compiler exists. It is what drones use: a solve drops from hundreds of small numpy
  calls to a handful of C calls (see docs/solver.md for the figures).
- `NumpyKernels` composes the vectorised primitives of spheres.py. It is the fallback
  when the extension did not build, and the reference the tests hold the C code to.

`KERNELS` is the build in use; `COMPILED` says which one it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from swarmd.core.spheres import (
    BoolArray,
    FloatArray,
    IntArray,
    Sphere,
    batched_kasa_waypoints,
    fit_least_squares,
    spheres_through,
    support_mask,
)

try:
    from swarmd.core import _kernels  # type: ignore[attr-defined]
except ImportError:  # no compiler at install time: the numpy build below serves
    _kernels = None


@dataclass(frozen=True)
class Candidates:
    """Distinct inlier masks worth a refit, best supported first."""

    masks: BoolArray  # (r, m)
    best_support: int  # the largest support of any exact sphere tried
    any_well_posed: bool  # False: every subset was collinear or coplanar


@dataclass(frozen=True)
class Refit:
    """A refit that held the threshold (sphere and mask set) or failed (both None)."""

    best_support: int  # the largest support counted along the way
    sphere: Sphere | None
    mask: BoolArray | None


class Kernels(Protocol):
    def candidate_masks(
        self, points: FloatArray, index: IntArray, tol: float, threshold: int, promoted: int
    ) -> Candidates:
        """Inlier masks of the exact spheres through each (d+1)-subset in `index`.

        Distinct masks, ordered by support (ties by the masks' 0/1 sequence). Masks that
        reach the threshold are kept; failing any, the best `promoted` below it, since
        the exact sphere through d + 1 noisy reports can sit well off the true one
        while a refit on its inliers recovers the whole honest set. Of those, masks
        with d + 1 inliers or fewer are dropped unless they reach the threshold."""
        ...

    def refit(
        self, points: FloatArray, mask: BoolArray, tol: float, threshold: int, rounds: int
    ) -> Refit:
        """Least squares on the inliers, recount, and repeat until the inlier set
        settles (at most `rounds` fits). Fails when a fit does or support drops below
        the threshold."""
        ...

    def kasa_waypoints(self, points: FloatArray, masks: BoolArray, unit: FloatArray) -> FloatArray:
        """The algebraic waypoint c + r·v of every mask; NaN rows where ill-posed."""
        ...


class NumpyKernels:
    """The reference build: spheres.py's vectorised primitives."""

    def candidate_masks(
        self, points: FloatArray, index: IntArray, tol: float, threshold: int, promoted: int
    ) -> Candidates:
        m, dim = points.shape
        centres, radii, ok = spheres_through(points[index])
        if not ok.any():
            return Candidates(np.zeros((0, m), dtype=bool), 0, False)
        masks = support_mask(points, centres[ok], radii[ok], tol)
        _, first = np.unique(_row_keys(masks), return_index=True)
        masks = masks[first]
        counts = masks.sum(axis=1)
        order = np.argsort(-counts, kind="stable")
        strong = int((counts >= threshold).sum())
        keep = order[: max(strong, promoted)]
        worth_refit = (counts[keep] >= threshold) | (counts[keep] > dim + 1)
        return Candidates(np.asarray(masks[keep[worth_refit]]), int(counts.max()), True)

    def refit(
        self, points: FloatArray, mask: BoolArray, tol: float, threshold: int, rounds: int
    ) -> Refit:
        best, accepted = 0, None
        for _ in range(rounds):
            sphere = fit_least_squares(points[mask])
            if sphere is None:
                return Refit(best, None, None)
            new_mask = np.abs(sphere.residuals(points)) <= tol
            support = int(new_mask.sum())
            best = max(best, support)
            if support < threshold:
                return Refit(best, None, None)
            settled = np.array_equal(new_mask, mask)
            mask, accepted = new_mask, sphere
            if settled:
                break
        return Refit(best, accepted, mask if accepted is not None else None)

    def kasa_waypoints(self, points: FloatArray, masks: BoolArray, unit: FloatArray) -> FloatArray:
        return batched_kasa_waypoints(points, masks, unit)


class CompiledKernels:
    """The C build (swarmd/core/_kernels.c): same answers, without numpy's per-call cost."""

    def candidate_masks(
        self, points: FloatArray, index: IntArray, tol: float, threshold: int, promoted: int
    ) -> Candidates:
        m, dim = points.shape
        raw, best, well_posed = _kernels.candidate_masks(
            _doubles(points),
            dim,
            np.ascontiguousarray(index, dtype=np.intp),
            tol,
            threshold,
            promoted,
        )
        masks = np.frombuffer(raw, dtype=np.bool_).reshape(-1, m)
        return Candidates(masks, int(best), bool(well_posed))

    def refit(
        self, points: FloatArray, mask: BoolArray, tol: float, threshold: int, rounds: int
    ) -> Refit:
        dim = points.shape[1]
        best, centre, radius, new_mask = _kernels.refit(
            _doubles(points),
            dim,
            np.ascontiguousarray(mask, dtype=np.bool_),
            tol,
            threshold,
            rounds,
        )
        if centre is None:
            return Refit(int(best), None, None)
        sphere = Sphere(np.frombuffer(centre, dtype=np.float64).copy(), float(radius))
        return Refit(int(best), sphere, np.frombuffer(new_mask, dtype=np.bool_))

    def kasa_waypoints(self, points: FloatArray, masks: BoolArray, unit: FloatArray) -> FloatArray:
        dim = points.shape[1]
        raw = _kernels.kasa_waypoints(
            _doubles(points), dim, np.ascontiguousarray(masks, dtype=np.bool_), _doubles(unit)
        )
        return np.frombuffer(raw, dtype=np.float64).reshape(-1, dim)


def _doubles(array: FloatArray) -> FloatArray:
    return np.ascontiguousarray(array, dtype=np.float64)


def _row_keys(masks: BoolArray) -> npt.NDArray[np.void]:
    """One opaque key per mask row, ordered as the rows' bytes: `np.unique` on these is
    `np.unique(..., axis=0)` without its per-column structured dtype (10× slower)."""
    packed = np.ascontiguousarray(np.packbits(masks, axis=1))
    return packed.view(np.dtype((np.void, packed.shape[1]))).ravel()


COMPILED = _kernels is not None
KERNELS: Kernels = CompiledKernels() if COMPILED else NumpyKernels()
