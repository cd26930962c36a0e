"""The robust solver: exact fits, refit accuracy, degeneracy, bad input, tightness."""

from __future__ import annotations

import numpy as np
import pytest

from swarmd.core.geometry import (
    NoDecision,
    NoDecisionReason,
    Solution,
    fit_algebraic,
    fit_least_squares,
    ransac_trials,
    solve,
    sphere_through,
)
from swarmd.errors import SolverInputError


def unit(vec: list[float]) -> np.ndarray:
    arr = np.array(vec, dtype=float)
    return np.asarray(arr / np.linalg.norm(arr))


def on_sphere(
    centre: np.ndarray, radius: float, count: int, rng: np.random.Generator
) -> np.ndarray:
    dirs = rng.normal(size=(count, len(centre)))
    return np.asarray(centre + radius * dirs / np.linalg.norm(dirs, axis=1, keepdims=True))


@pytest.mark.parametrize("dim", [2, 3])
def test_sphere_through_d_plus_one_points_is_exact(dim: int) -> None:
    rng = np.random.default_rng(1)
    centre = rng.normal(size=dim) * 100
    pts = on_sphere(centre, 37.5, dim + 1, rng)
    sphere = sphere_through(pts)
    assert sphere is not None
    np.testing.assert_allclose(sphere.centre, centre, atol=1e-8)
    assert sphere.radius == pytest.approx(37.5, abs=1e-8)


def test_collinear_and_coplanar_points_are_degenerate_not_divided_by_zero() -> None:
    assert sphere_through([[0, 0], [1, 1], [2, 2]]) is None
    assert sphere_through([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]) is None
    assert sphere_through([[0, 0], [0, 0], [1, 0]]) is None  # repeated point
    line = np.array([[x, 2 * x] for x in range(8)], dtype=float)
    result = solve(line, unit([1, 0]), tolerance_m=0.1, threshold=4)
    assert isinstance(result, NoDecision)
    assert result.reason is NoDecisionReason.DEGENERATE


@pytest.mark.parametrize("dim", [2, 3])
def test_least_squares_refit_beats_exact_fit_and_tracks_sigma(dim: int) -> None:
    rng = np.random.default_rng(7)
    centre, radius = np.zeros(dim), 100.0
    v = unit([1.0] * dim)
    truth = centre + radius * v
    for sigma in (0.5, 2.0):
        errors = []
        for _ in range(40):
            pts = on_sphere(centre, radius, 40, rng) + rng.normal(scale=sigma, size=(40, dim))
            fitted = fit_least_squares(pts)
            assert fitted is not None
            errors.append(np.linalg.norm(fitted.waypoint(v) - truth))
        # A working refit averages the noise of 40 points well below σ.
        assert np.median(errors) < sigma
    algebraic = fit_algebraic(on_sphere(centre, radius, 10, rng))
    assert algebraic is not None and algebraic.radius == pytest.approx(radius)


@pytest.mark.parametrize(("dim", "count"), [(2, 12), (3, 15), (2, 60), (3, 60)])
def test_solve_finds_truth_among_random_liars(dim: int, count: int) -> None:
    rng = np.random.default_rng(count)
    centre, radius, v = rng.normal(size=dim) * 30, 120.0, unit(rng.normal(size=dim).tolist())
    pts = on_sphere(centre, radius, count, rng) + rng.normal(scale=1.0, size=(count, dim))
    liars = count // 3
    pts[:liars] = rng.uniform(-400, 400, size=(liars, dim))
    result = solve(pts, v, tolerance_m=4.0, threshold=count - liars - 2, rng=rng)
    assert isinstance(result, Solution)
    assert np.linalg.norm(result.waypoint - (centre + radius * v)) < 3.0
    assert set(result.outliers) >= set(range(liars))
    assert sorted(result.inliers + result.outliers) == list(range(count))
    assert result.method == ("exhaustive" if count < 20 else "ransac")


@pytest.mark.parametrize(
    ("points", "direction", "kwargs", "message"),
    [
        ([[0, 0], [1, 0], [float("nan"), 1]], [1, 0], {}, "finite"),
        ([[0, 0], [1, 0], [float("inf"), 1]], [1, 0], {}, "finite"),
        ([[0, 0, 0, 0]] * 5, [1, 0, 0, 0], {}, "shape"),
        ([0, 1, 2], [1, 0], {}, "shape"),
        ([[0, 0], [1, 0], [0, 1]], [1, 0, 0], {}, "direction"),
        ([[0, 0], [1, 0], [0, 1]], [2, 0], {}, "unit"),
        ([[0, 0], [1, 0]], [1, 0], {}, "at least"),
        ([[0, 0], [1, 0], [0, 1]], [1, 0], {"tolerance_m": 0.0}, "tolerance"),
        ([[0, 0], [1, 0], [0, 1]], [1, 0], {"tolerance_m": float("nan")}, "tolerance"),
        ([[0, 0], [1, 0], [0, 1]], [1, 0], {"threshold": 2}, "threshold"),
        ([[0, 0], [1, 0], [0, 1]], [1, 0], {"threshold": True}, "integer"),
        ([["a", "b"], [1, 0], [0, 1]], [1, 0], {}, "numeric"),
    ],
)
def test_bad_input_raises_a_clear_error(
    points: object, direction: object, kwargs: dict[str, object], message: str
) -> None:
    options: dict[str, object] = {"tolerance_m": 1.0, "threshold": 3, **kwargs}
    with pytest.raises(SolverInputError, match=message):
        solve(points, direction, **options)  # type: ignore[arg-type]


def test_threshold_above_point_count_is_no_decision() -> None:
    result = solve([[1, 0], [0, 1], [-1, 0]], [1, 0], tolerance_m=0.1, threshold=4)
    assert isinstance(result, NoDecision) and result.reason is NoDecisionReason.NOT_ENOUGH_SUPPORT


def test_ransac_trial_bound_is_capped_and_monotone() -> None:
    assert ransac_trials(101, 51, 3, 1 - 1e-9) < ransac_trials(101, 40, 3, 1 - 1e-9)
    assert ransac_trials(101, 101, 3, 1 - 1e-9) == 1
    assert ransac_trials(101, 30, 3, 1 - 1e-9) <= 100_000


def figure4(
    faults: int, dim: int, extra_honest: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's Fig. 4: f liars on a fake sphere through d honest points (σ = 0)."""
    centre, radius = np.zeros(dim), 100.0
    v = unit([0.3, 1.0, 0.2][:dim])
    honest = on_sphere(centre, radius, faults + dim + extra_honest, rng)
    anchors = honest[:dim]
    # Centres equidistant from the d anchors form a line through the true centre;
    # slide along it to get a different sphere through exactly those anchors.
    axis = np.linalg.svd(anchors[1:] - anchors[0])[2][-1]
    fake_centre = centre + 150.0 * axis
    fake_radius = float(np.linalg.norm(anchors[0] - fake_centre))
    liars = on_sphere(fake_centre, fake_radius, faults, rng)
    fake_q = fake_centre + fake_radius * v
    truth = centre + radius * v
    assert np.linalg.norm(fake_q - truth) > 50.0
    return np.vstack([honest, liars]), v, truth


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("faults", [1, 2, 3, 5])
@pytest.mark.parametrize("limit", [20_000, 0])  # exhaustive, then forced RANSAC
def test_theorem_is_tight_with_exact_points(dim: int, faults: int, limit: int) -> None:
    rng = np.random.default_rng(100 * dim + faults)
    threshold = faults + dim + 1  # T = f + m* + 1 with m* = d for exact points
    # n = 2f + d: the fake and the truth both hold f + d points -> no decision.
    pts, v, truth = figure4(faults, dim, 0, rng)
    assert len(pts) == 2 * faults + dim
    result = solve(pts, v, tolerance_m=1e-6, threshold=threshold, exhaustive_limit=limit, rng=rng)
    assert isinstance(result, NoDecision)
    tie = solve(pts, v, tolerance_m=1e-6, threshold=faults + dim, exhaustive_limit=limit, rng=rng)
    assert isinstance(tie, NoDecision)
    if limit:  # exhaustive sees both spheres and calls it ambiguous
        assert tie.reason is NoDecisionReason.AMBIGUOUS
    # n = 2f + d + 1: the truth holds f + d + 1 points and wins.
    pts, v, truth = figure4(faults, dim, 1, rng)
    result = solve(pts, v, tolerance_m=1e-6, threshold=threshold, exhaustive_limit=limit, rng=rng)
    assert isinstance(result, Solution)
    assert np.linalg.norm(result.waypoint - truth) < 1e-6
    assert set(result.outliers) == set(range(len(pts) - faults, len(pts)))


def test_a_sphere_that_fits_every_report_is_found_even_if_no_exact_fit_holds_all() -> None:
    # Every exact sphere through 4 of these 6 noisy reports leaves one out by > 9 m,
    # yet a least-squares sphere holds all six within 4 m.
    pts = [
        [-570.014, 392.109, -69.748],
        [-416.047, 404.129, -118.726],
        [-509.326, 383.581, -193.502],
        [-411.256, 499.552, -45.785],
        [-514.041, 603.255, -99.071],
        [-618.621, 482.9, -142.369],
    ]
    v = [0.7844166762835242, -0.4464069270620437, 0.43059416326667954]
    result = solve(pts, v, tolerance_m=6.0, threshold=6)
    assert isinstance(result, Solution) and result.outliers == ()


def test_ransac_decides_when_every_report_must_be_an_inlier() -> None:
    # Liars going silent leave T equal to the number of reports: the trial bound then
    # says one draw suffices, which noisy exact fits cannot honour.
    rng = np.random.default_rng(5)
    centre, radius = np.zeros(3), 300.0
    for seed in range(20):
        noise = rng.normal(scale=2.0, size=(71, 3))
        noise *= np.minimum(1.0, 4.0 / np.linalg.norm(noise, axis=1, keepdims=True))
        pts = on_sphere(centre, radius, 71, rng) + noise
        result = solve(
            pts, unit([0, 0, 1]), tolerance_m=6.0, threshold=71, rng=np.random.default_rng(seed)
        )
        assert isinstance(result, Solution), (seed, result)


def test_a_subset_fit_with_an_outlier_does_not_hide_a_fit_of_everyone() -> None:
    # Five honest noisy 2-D reports (from a real swarm run, f = 0): the exact circle
    # through three of them, refitted, leaves one report 6+ m out, while the
    # least-squares circle of all five keeps every report within 3.5 m. The solver
    # used to accept the first and then refuse it as having too many outliers.
    points = np.array(
        [
            [159.06868454657285, -46.86386513944893],
            [220.8089959954501, 68.02957088047052],
            [32.20370645444323, -21.844784907983733],
            [23.02935925872051, 110.3864932285605],
            [138.07554534216163, 164.92106645970824],
        ]
    )
    direction = np.array([-0.0748536998556823, 0.9971945264680886])
    result = solve(points, direction, tolerance_m=6.0, threshold=3, max_outliers=0)
    assert isinstance(result, Solution)
    assert result.inliers == (0, 1, 2, 3, 4) and result.outliers == ()
    truth = np.array([106.31811369373642, 162.999631746362])
    assert float(np.linalg.norm(result.waypoint - truth)) < 2.0
