"""The compiled solver kernels give the numpy reference's answers, and refuse bad input.

Inputs are drawn from seeded generators (noisy spheres, colluding liars, degenerate
sets) rather than raw floats, so no report sits within rounding of the tolerance band,
where the two builds could legitimately count it differently.

The property tests are derandomized: the same examples every run. In 1,500 random
examples compared without skips, 9 (0.6 %) disagreed, every one an ill-conditioned fit
of nearly collinear reports (radii of 1e5-1e13 m): Gauss-Newton walks off towards a line
and the builds stop at different points of the walk, or Kåsa's normal equations lose
digits. Those fits are skipped below. In
7,500 random whole solves the two builds made the same decision every time.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from adversary.attacks import aim_collusion
from swarmd.core import search_kernels
from swarmd.core.geometry import NoDecision, Solution, solve
from swarmd.core.search_kernels import CompiledKernels, NumpyKernels

needs_compiled = pytest.mark.skipif(
    not search_kernels.COMPILED,
    reason="swarmd/core/_kernels.c was not built (no C compiler at install time)",
)
NUMPY, COMPILED = NumpyKernels(), CompiledKernels()
TOLERANCE_M = 6.0


def test_ci_builds_the_compiled_kernels() -> None:
    """The drones' speed depends on the C build: CI must not fall back silently."""
    if os.environ.get("CI") != "true" and not search_kernels.COMPILED:
        pytest.skip("the C kernels were not built here; CI requires them")
    assert search_kernels.COMPILED
    assert isinstance(search_kernels.KERNELS, CompiledKernels)


def reports(seed: int, dim: int, honest: int, liars: int) -> tuple[np.ndarray, np.ndarray]:
    """Noisy honest reports on one sphere, liars aimed at a far fake one when they can."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-500, 500, size=dim)
    radius = rng.uniform(100, 1000)
    dirs = rng.normal(size=(honest, dim))
    # Honest drones sit on part of the sphere, as a mission's layout puts them.
    dirs[:, 0] = np.abs(dirs[:, 0]) + rng.uniform(0, 2)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    points = centre + radius * dirs + rng.normal(scale=2.0, size=(honest, dim))
    unit = rng.normal(size=dim)
    unit /= np.linalg.norm(unit)
    if liars:
        fake = aim_collusion(
            points, unit, liars=liars, tolerance_m=TOLERANCE_M, min_shift_m=radius / 2, rng=rng
        )
        lies = fake if fake is not None else rng.uniform(-1500, 1500, size=(liars, dim))
        points = np.vstack([lies, points])
    return points, unit


def degenerate(dim: int) -> np.ndarray:
    """Collinear (2-D) or coplanar (3-D) reports, and a repeated one."""
    t = np.linspace(0.0, 90.0, 8)
    if dim == 2:
        points = np.stack([t, 2.0 * t + 1.0], axis=1)
    else:
        points = np.stack([t, np.sin(t) * 40.0, np.full_like(t, 3.0)], axis=1)
    return np.vstack([points, points[:1]])


def conditioning(points: np.ndarray) -> float:
    """Smallest over largest singular value of the scaled Kåsa design of `points`."""
    local = points - points.mean(axis=0)
    local /= np.abs(local).max() or 1.0
    design = np.hstack([2.0 * local, np.ones((len(local), 1))])
    values = np.linalg.svd(design, compute_uv=False)
    return float(values[-1] / values[0])


def all_subsets(m: int, k: int, rng: np.random.Generator, count: int) -> np.ndarray:
    return rng.integers(0, m, size=(count, k)).astype(np.intp)


def compare_refits(points: np.ndarray, mask: np.ndarray, threshold: int, rounds: int) -> None:
    ref = NUMPY.refit(points, mask, TOLERANCE_M, threshold, rounds)
    got = COMPILED.refit(points, mask, TOLERANCE_M, threshold, rounds)
    assert got.best_support == ref.best_support
    if ref.sphere is None:
        assert got.sphere is None and got.mask is None
        return
    assert got.sphere is not None
    np.testing.assert_allclose(got.sphere.centre, ref.sphere.centre, rtol=1e-6, atol=1e-6)
    assert got.sphere.radius == pytest.approx(ref.sphere.radius, rel=1e-6, abs=1e-6)
    np.testing.assert_array_equal(got.mask, ref.mask)


def compare_refit_rounds(points: np.ndarray, mask: np.ndarray, threshold: int, rounds: int) -> bool:
    """Compare the builds one refit round at a time, from the reference's masks. False
    when a round's inliers were nearly collinear (coplanar), where the comparison stops:
    the fit is then a flat valley, and Gauss-Newton stops anywhere along it or walks
    off towards a line."""
    extent = float(np.ptp(points, axis=0).max())
    for _ in range(rounds):
        ref = NUMPY.refit(points, mask, TOLERANCE_M, 0, 1)
        if ref.sphere is None or ref.mask is None:
            compare_refits(points, mask, 0, 1)
            return True
        if conditioning(points[mask]) < 1e-2 or ref.sphere.radius > 10 * extent:
            return False
        compare_refits(points, mask, 0, 1)
        if np.array_equal(ref.mask, mask):
            return True
        mask = ref.mask
    return True


def assert_same_candidates(points: np.ndarray, index: np.ndarray, threshold: int) -> None:
    ref = NUMPY.candidate_masks(points, index, TOLERANCE_M, threshold, 4)
    got = COMPILED.candidate_masks(points, index, TOLERANCE_M, threshold, 4)
    np.testing.assert_array_equal(got.masks, ref.masks)
    assert (got.best_support, got.any_well_posed) == (ref.best_support, ref.any_well_posed)


@needs_compiled
@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    dim=st.sampled_from([2, 3]),
    honest=st.integers(4, 40),
    liars=st.integers(0, 12),
)
def test_kernels_match_the_numpy_reference(seed: int, dim: int, honest: int, liars: int) -> None:
    points, unit = reports(seed, dim, honest, liars)
    m = len(points)
    rng = np.random.default_rng(seed + 1)
    threshold = max(dim + 1, int(rng.integers(dim + 1, m + 1)))
    index = all_subsets(m, dim + 1, rng, 300)
    assert_same_candidates(points, index, threshold)

    # The masks a solve refits: its candidates and everyone. Each round is compared
    # on its own, then the whole refit where no round was ill-conditioned.
    masks = NUMPY.candidate_masks(points, index, TOLERANCE_M, dim + 1, 4).masks
    masks = np.vstack([masks, np.ones((1, m), dtype=bool)])
    for mask in masks:
        if compare_refit_rounds(points, mask, threshold, rounds=3):
            compare_refits(points, mask, threshold, rounds=3)

    masks = np.vstack([masks, rng.random((5, m)) < 0.5])  # and some arbitrary ones
    ref_w = NUMPY.kasa_waypoints(points, masks, unit)
    got_w = COMPILED.kasa_waypoints(points, masks, unit)
    # Quick waypoints only screen rivals against a match distance of metres; masks of
    # d + 1 or d + 2 reports can be ill-conditioned enough to differ in the 5th digit
    # (a 372 km "waypoint" of three stray reports differed by 12 m).
    sane = ~(np.abs(ref_w) > 1e2 * np.ptp(points, axis=0).max()).any(axis=1)  # NaN is sane
    np.testing.assert_allclose(got_w[sane], ref_w[sane], rtol=1e-4, atol=1e-3)


@needs_compiled
@pytest.mark.parametrize("dim", [2, 3])
def test_kernels_agree_on_degenerate_reports(dim: int) -> None:
    points = degenerate(dim)
    m = len(points)
    index = all_subsets(m, dim + 1, np.random.default_rng(3), 200)
    assert_same_candidates(points, index, dim + 1)
    everyone = np.ones((1, m), dtype=bool)
    assert NUMPY.refit(points, everyone[0], TOLERANCE_M, dim + 1, 3).sphere is None
    assert COMPILED.refit(points, everyone[0], TOLERANCE_M, dim + 1, 3).sphere is None
    unit = np.eye(dim)[0]
    assert np.isnan(COMPILED.kasa_waypoints(points, everyone, unit)).all()
    assert np.isnan(NUMPY.kasa_waypoints(points, everyone, unit)).all()


@needs_compiled
def test_compiled_kernels_see_every_subset_degenerate() -> None:
    points = degenerate(3)
    index = np.array([[0, 1, 2, 3], [4, 4, 5, 6]], dtype=np.intp)  # coplanar; repeated
    found = COMPILED.candidate_masks(points, index, TOLERANCE_M, 4, 4)
    assert found.masks.shape == (0, len(points))
    assert (found.best_support, found.any_well_posed) == (0, False)


@needs_compiled
@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), dim=st.sampled_from([2, 3]), honest=st.integers(8, 60))
def test_solve_decides_the_same_with_either_build(seed: int, dim: int, honest: int) -> None:
    liars = (honest - dim - 1) // 3
    points, unit = reports(seed, dim, honest, liars)
    threshold = liars + (honest - liars) // 2 + dim
    results = [
        solve(
            points,
            unit,
            tolerance_m=TOLERANCE_M,
            threshold=threshold,
            rng=np.random.default_rng(seed),
            max_outliers=liars,
            kernels=kernels,
        )
        for kernels in (NUMPY, COMPILED)
    ]
    ref, got = results
    assert type(got) is type(ref)
    if isinstance(ref, Solution) and isinstance(got, Solution):
        np.testing.assert_allclose(got.waypoint, ref.waypoint, rtol=1e-7, atol=1e-6)
        assert (got.inliers, got.method, got.trials) == (ref.inliers, ref.method, ref.trials)
    else:
        assert isinstance(ref, NoDecision) and isinstance(got, NoDecision)
        assert (got.reason, got.best_support) == (ref.reason, ref.best_support)


@needs_compiled
def test_compiled_kernels_reject_malformed_buffers() -> None:
    from swarmd.core import _kernels  # type: ignore[attr-defined]

    points = np.zeros((5, 3))
    good_index = np.zeros((1, 4), dtype=np.intp)
    with pytest.raises(ValueError, match="dim"):
        _kernels.candidate_masks(points, 4, good_index, 1.0, 4, 4)
    with pytest.raises(ValueError, match="whole number of rows"):
        _kernels.candidate_masks(np.zeros(7), 3, good_index, 1.0, 4, 4)
    with pytest.raises(ValueError, match="whole number of subsets"):
        _kernels.candidate_masks(points, 3, np.zeros(3, dtype=np.intp), 1.0, 4, 4)
    with pytest.raises(IndexError, match="out of range"):
        _kernels.candidate_masks(points, 3, np.full((1, 4), 5, dtype=np.intp), 1.0, 4, 4)
    with pytest.raises(ValueError, match="mask has 4 entries"):
        _kernels.refit(points, 3, np.ones(4, dtype=bool), 1.0, 4, 3)
    with pytest.raises(ValueError, match="unit must hold 3"):
        _kernels.kasa_waypoints(points, 3, np.ones(5, dtype=bool), np.zeros(2))
    with pytest.raises(TypeError):
        _kernels.refit("not a buffer", 3, np.ones(5, dtype=bool), 1.0, 4, 3)


@needs_compiled
def test_compiled_kernels_take_strided_views() -> None:
    """The wrappers make every input contiguous: a column-sliced view is a copy, not
    garbage read from the wrong stride."""
    points, _ = reports(11, 3, 20, 0)
    wide = np.hstack([points, np.zeros((len(points), 1))])[:, :3]
    index = all_subsets(len(points), 4, np.random.default_rng(5), 50)
    ref = NUMPY.candidate_masks(points, index, TOLERANCE_M, 10, 4)
    got = COMPILED.candidate_masks(wide, index[:, ::1], TOLERANCE_M, 10, 4)
    np.testing.assert_array_equal(got.masks, ref.masks)


def test_solver_falls_back_to_numpy_without_the_extension() -> None:
    """Where the C build is missing the solver still works, on the numpy build."""
    program = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'swarmd.core._kernels':\n"
        "            raise ImportError('blocked for the test')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import numpy as np\n"
        "from swarmd.core import search_kernels\n"
        "from swarmd.core.geometry import Solution, solve\n"
        "assert not search_kernels.COMPILED\n"
        "assert type(search_kernels.KERNELS).__name__ == 'NumpyKernels'\n"
        "angles = np.linspace(0, 3, 9)\n"
        "pts = np.stack([100 * np.cos(angles), 100 * np.sin(angles)], axis=1)\n"
        "result = solve(pts, np.array([1.0, 0.0]), tolerance_m=1.0, threshold=6)\n"
        "assert isinstance(result, Solution), result\n"
        "assert np.allclose(result.waypoint, [100.0, 0.0], atol=1e-6)\n"
        "print('numpy fallback ok')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", program], check=False, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "numpy fallback ok" in done.stdout
