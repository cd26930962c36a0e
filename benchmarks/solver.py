"""Speed and safety of the robust solver at the planner's certified budget.

Prints one JSON document (progress goes to stderr). Run: `.venv/bin/python benchmarks/solver.py`.

For every cell (n, d) it plans missions with `plan_mission` (σ = 2 m), adds Gaussian GNSS
noise (not clipped: the certificate assumes |radial noise| ≤ 2σ, real noise does not
promise that), lets a rushing greedy colluder of the certified size f aim its reports at
the honest ones (`aim_collusion`), and times `solve` alone. An answer is correct when
|Q̂ - Q| ≤ E, fake when it is further, abstained when there is no decision.

Attacked inputs are built first (in worker processes: the attack costs far more than
the solve), then every solve is timed in this process with nothing else running here.
In 2-D the same inputs go to scikit-image's RANSAC with its CircleModel as a baseline.
Extra sections: `paper_threshold` (f = ⌊(n-d-1)/2⌋, T = f + d + 1, same attack),
`clipped_control` (certified budget, noise clipped at 2σ as the certificate assumes)
and `plan` (`plan_mission` + `write_mission` at n = 101, K = 20).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from skimage.measure import CircleModel, ransac

from adversary.attacks import aim_collusion
from launcher.planning.plan import PlannedMission, PlanRequest, plan_mission, write_mission
from launcher.results.provenance import code_state, machine
from swarmd.core.geometry import DEFAULT_CONFIDENCE, FloatArray, Solution, solve
from swarmd.core.search_kernels import COMPILED, KERNELS, Kernels, NumpyKernels

SIZES, DIMS, PAPER_SIZES = (7, 21, 51, 101), (2, 3), (21, 51)
SIGMA_M = 2.0
SKIMAGE_MAX_TRIALS = 1000
PLAN_DRONES = 101
TARGET_SOLVE_MS, TARGET_SPEEDUP, TARGET_PLAN_S = 3.0, 3.0, 20.0
Json = dict[str, object]
# skimage ships no annotations for ransac; give it the shape we rely on.
SKIMAGE_RANSAC: Callable[..., tuple[Any, Any]] = ransac
NUMPY_KERNELS = NumpyKernels()


@dataclass(frozen=True)
class Effort:
    """How many attacked steps to build: missions x waypoints x noise draws per cell."""

    missions: int
    waypoints: int
    draws: int
    clipped_draws: int
    plan_repeats: int
    plan_waypoints: int

    @property
    def steps(self) -> int:
        return self.missions * self.waypoints * self.draws


FULL = Effort(missions=4, waypoints=10, draws=5, clipped_draws=2, plan_repeats=3, plan_waypoints=20)
QUICK = Effort(missions=1, waypoints=2, draws=2, clipped_draws=1, plan_repeats=1, plan_waypoints=2)


@dataclass(frozen=True)
class AttackedStep:
    """One step's reports after the attack, with what is needed to judge the answer."""

    points_m: FloatArray
    direction: FloatArray
    truth_m: FloatArray
    tolerance_m: float
    threshold: int
    error_bound_m: float
    liars: int
    aimed: bool
    max_radial_noise_m: float  # largest |distance from the true sphere| of an honest report
    solver_seed: int


@dataclass(frozen=True)
class MissionJob:
    drones: int
    dim: int
    seed: int
    effort: Effort


@dataclass(frozen=True)
class MissionInputs:
    job: MissionJob
    budget: Json  # f, m*, T and E of the planned mission
    certified: list[AttackedStep]
    paper: list[AttackedStep]
    clipped: list[AttackedStep]


# ---------------------------------------------------------------- building attacked inputs


def step_points(planned: PlannedMission, step: int) -> FloatArray:
    """Every drone's true point P_{i,s}, from the clues (as the drones would fly)."""
    m = planned.manifest
    previous = m.launch_enu_m if step == 0 else planned.truth.waypoints_enu_m[step - 1]
    return np.array([np.add(previous, c.steps[step].offset_enu_m) for c in planned.clues])


def gnss_noise(
    rng: np.random.Generator, sigma_m: float, shape: Sequence[int], clip: bool
) -> FloatArray:
    noise = rng.normal(scale=sigma_m, size=tuple(shape))
    if clip:  # as in tests/unit/swarmd/core/test_solver_safety.py: |noise| ≤ 2σ
        norm = np.linalg.norm(noise, axis=1, keepdims=True)
        noise *= np.minimum(1.0, 2.0 * sigma_m / np.maximum(norm, 1e-12))
    return np.asarray(noise)


def attacked_step(
    planned: PlannedMission, step: int, *, liars: int, threshold: int, clip: bool, seed: list[int]
) -> AttackedStep:
    """Noisy reports for one step, the first `liars` of them replaced by the aimed lie."""
    m, rng = planned.manifest, np.random.default_rng(seed)
    points = step_points(planned, step)
    points += gnss_noise(rng, m.sigma_m, points.shape, clip)
    direction = np.array(m.steps[step].direction)
    fake = None
    if liars > 0:
        fake = aim_collusion(
            points[liars:],
            direction,
            liars=liars,
            tolerance_m=m.tolerance_m,
            min_shift_m=m.error_bound_m,
            rng=rng,
        )
    if fake is not None:
        points[:liars] = fake
    sphere = planned.truth.steps[step]
    radial = np.linalg.norm(points[liars:] - sphere.centre_enu_m, axis=1) - sphere.radius_m
    return AttackedStep(
        points_m=points,
        direction=direction,
        truth_m=np.array(planned.truth.waypoints_enu_m[step]),
        tolerance_m=m.tolerance_m,
        threshold=threshold,
        error_bound_m=m.error_bound_m,
        liars=liars,
        aimed=fake is not None,
        max_radial_noise_m=float(np.abs(radial).max()),
        solver_seed=int(rng.integers(2**63)),
    )


def build_mission(job: MissionJob) -> MissionInputs:
    """Plan one mission and build its attacked steps (runs in a worker process)."""
    n, d, effort = job.drones, job.dim, job.effort
    planned = plan_mission(PlanRequest(drones=n, dim=d, seed=job.seed, waypoints=effort.waypoints))
    m = planned.manifest
    paper_f = (n - d - 1) // 2  # the paper's largest f, with its threshold f + d + 1
    certified, paper, clipped = [], [], []
    for step in range(m.waypoints):
        certified_t = m.threshold_for(n, step)
        for draw in range(effort.draws):
            seed = [job.seed, step, draw]
            certified.append(
                attacked_step(planned, step, liars=m.fault_budget, threshold=certified_t,
                              clip=False, seed=[*seed, 0])
            )  # fmt: skip
            if n in PAPER_SIZES:
                paper.append(
                    attacked_step(planned, step, liars=paper_f, threshold=paper_f + d + 1,
                                  clip=False, seed=[*seed, 1])
                )  # fmt: skip
            if draw < effort.clipped_draws:
                clipped.append(
                    attacked_step(planned, step, liars=m.fault_budget, threshold=certified_t,
                                  clip=True, seed=[*seed, 2])
                )  # fmt: skip
    budget: Json = {
        "seed": job.seed,
        "f": m.fault_budget,
        "m_star": m.m_star,
        "threshold": m.threshold,
        "step_m_star": [s.m_star for s in m.steps],
        "tolerance_m": m.tolerance_m,
        "error_bound_m": round(m.error_bound_m, 3),
    }
    return MissionInputs(job, budget, certified, paper, clipped)


def build_all(jobs: list[MissionJob], workers: int) -> list[MissionInputs]:
    if workers <= 1:
        return [_logged(build_mission(job)) for job in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return [_logged(inputs) for inputs in pool.map(build_mission, jobs)]


def _logged(inputs: MissionInputs) -> MissionInputs:
    job = inputs.job
    print(f"built n={job.drones} d={job.dim} seed={job.seed}", file=sys.stderr)
    return inputs


# ---------------------------------------------------------------- solving and judging


@dataclass(frozen=True)
class Outcome:
    kind: str  # "correct", "fake" or "abstained"
    error_m: float  # inf when abstained
    seconds: float
    detail: str  # solve: method or NoDecision reason; skimage: inlier count
    outliers: int = 0  # reports outside the accepted sphere (0 when abstained)


def judge(
    waypoint: FloatArray | None, step: AttackedStep, seconds: float, detail: str, outliers: int = 0
) -> Outcome:
    if waypoint is None:
        return Outcome("abstained", float("inf"), seconds, detail)
    error = float(np.linalg.norm(waypoint - step.truth_m))
    kind = "correct" if error <= step.error_bound_m else "fake"
    return Outcome(kind, error, seconds, detail, outliers)


def run_ours(step: AttackedStep, kernels: Kernels = KERNELS) -> Outcome:
    rng = np.random.default_rng(step.solver_seed)
    start = time.perf_counter()
    result = solve(
        step.points_m,
        step.direction,
        tolerance_m=step.tolerance_m,
        threshold=step.threshold,
        rng=rng,
        kernels=kernels,
    )
    seconds = time.perf_counter() - start
    if isinstance(result, Solution):
        return judge(result.waypoint, step, seconds, result.method, len(result.outliers))
    return judge(None, step, seconds, result.reason.value)


def run_skimage(step: AttackedStep, seen_warnings: set[str]) -> Outcome:
    """scikit-image RANSAC on the same reports: most inliers wins, no threshold, no ambiguity."""
    rng = np.random.default_rng(step.solver_seed)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        start = time.perf_counter()
        model, inliers = SKIMAGE_RANSAC(
            step.points_m,
            CircleModel,
            min_samples=3,
            residual_threshold=step.tolerance_m,
            max_trials=SKIMAGE_MAX_TRIALS,
            stop_probability=DEFAULT_CONFIDENCE,
            rng=rng,
        )
        seconds = time.perf_counter() - start
    seen_warnings.update(f"{w.category.__name__}: {w.message}" for w in caught)
    if model is None or not model:
        return judge(None, step, seconds, "0")
    # skimage 0.26: `params` is deprecated; the fitted circle is `center` and `radius`.
    waypoint = np.asarray(model.center) + float(model.radius) * step.direction
    return judge(waypoint, step, seconds, str(int(np.count_nonzero(inliers))))


def warm_up(step: AttackedStep) -> None:
    """One untimed solve: fills the subset cache and the numpy code paths."""
    run_ours(step)


# ---------------------------------------------------------------- summaries


def quantiles(values: Iterable[float], scale: float = 1.0) -> Json:
    data = np.array(list(values), dtype=np.float64) * scale
    if data.size == 0:
        return {"median": None, "p95": None}
    return {
        "median": round(float(np.median(data)), 4),
        "p95": round(float(np.percentile(data, 95)), 4),
    }


def rates(outcomes: list[Outcome]) -> Json:
    counts = Counter(o.kind for o in outcomes)
    total = len(outcomes)
    return {kind: counts[kind] / total for kind in ("correct", "fake", "abstained")}


def outcome_summary(outcomes: list[Outcome]) -> Json:
    counts = Counter(o.kind for o in outcomes)
    return {
        "steps": len(outcomes),
        "solve_ms": quantiles((o.seconds for o in outcomes), 1e3),
        "rates": rates(outcomes),
        "counts": {kind: counts[kind] for kind in ("correct", "fake", "abstained")},
        "error_correct_m": quantiles(o.error_m for o in outcomes if o.kind == "correct"),
        "error_fake_m": quantiles(o.error_m for o in outcomes if o.kind == "fake"),
    }


def noise_summary(steps: list[AttackedStep], outcomes: list[Outcome]) -> Json:
    """How often the certificate's noise assumption failed, and what it did."""
    beyond_2s = [s.max_radial_noise_m > 2.0 * SIGMA_M for s in steps]
    beyond_tol = [s.max_radial_noise_m > s.tolerance_m for s in steps]
    abstained = [o.kind == "abstained" for o in outcomes]
    return {
        "steps_with_honest_beyond_2sigma": sum(beyond_2s) / len(steps),
        "steps_with_honest_beyond_tolerance": sum(beyond_tol) / len(steps),
        "abstentions_with_honest_beyond_tolerance": sum(
            a and b for a, b in zip(abstained, beyond_tol, strict=True)
        ),
        "abstentions_all_honest_within_tolerance": sum(
            a and not b for a, b in zip(abstained, beyond_tol, strict=True)
        ),
    }


def cell_summary(
    missions: list[MissionInputs], steps: list[AttackedStep], outcomes: list[Outcome]
) -> Json:
    budgets = [m.budget for m in missions]
    detail = Counter(o.detail for o in outcomes)
    return {
        "n": missions[0].job.drones,
        "d": missions[0].job.dim,
        "f": [b["f"] for b in budgets],
        "m_star": [b["m_star"] for b in budgets],
        "threshold": [b["threshold"] for b in budgets],
        "step_thresholds": sorted({s.threshold for s in steps}),
        "tolerance_m": budgets[0]["tolerance_m"],
        "error_bound_m": [b["error_bound_m"] for b in budgets],
        "attack_aimed_rate": sum(s.aimed for s in steps) / len(steps),
        **outcome_summary(outcomes),
        "methods_and_reasons": dict(sorted(detail.items())),
        "rates_if_outliers_capped_at_f": rates(capped_at_budget(steps, outcomes)),
        "noise": noise_summary(steps, outcomes),
    }


def capped_at_budget(steps: list[AttackedStep], outcomes: list[Outcome]) -> list[Outcome]:
    """The outcomes had `solve` also refused spheres with more than f outliers
    (its `max_outliers` option, as the drone node uses it)."""
    return [
        Outcome("abstained", float("inf"), o.seconds, "too_many_outliers")
        if o.kind != "abstained" and o.outliers > s.liars
        else o
        for s, o in zip(steps, outcomes, strict=True)
    ]


def skimage_summary(steps: list[AttackedStep], outcomes: list[Outcome]) -> Json:
    """Raw skimage figures, and the same answers held to our threshold T."""
    held = [
        o
        if o.kind == "abstained" or int(o.detail) >= s.threshold
        else Outcome("abstained", float("inf"), o.seconds, o.detail)
        for s, o in zip(steps, outcomes, strict=True)
    ]
    return {**outcome_summary(outcomes), "rates_if_held_to_threshold": rates(held)}


def measure_cell(missions: list[MissionInputs], seen: set[str]) -> tuple[Json, float | None]:
    """Time our solver (and skimage in 2-D) on a cell's certified steps; the second
    value is skimage's median time over ours (None in 3-D)."""
    steps = [s for m in missions for s in m.certified]
    warm_up(steps[0])
    ours = [run_ours(s) for s in steps]
    cell = cell_summary(missions, steps, ours)
    if COMPILED:  # the same steps on the numpy build: what the C kernels buy
        run_ours(steps[0], NUMPY_KERNELS)
        reference = [run_ours(s, NUMPY_KERNELS) for s in steps]
        cell["numpy_build"] = {
            "solve_ms": quantiles((o.seconds for o in reference), 1e3),
            "same_outcomes": all(
                (a.kind, a.detail) == (b.kind, b.detail)
                and (a.error_m == b.error_m or abs(a.error_m - b.error_m) < 1e-6)
                for a, b in zip(ours, reference, strict=True)
            ),
            "median_over_compiled": round(
                float(
                    np.median([o.seconds for o in reference]) / np.median([o.seconds for o in ours])
                ),
                2,
            ),
        }
    ratio = None
    if missions[0].job.dim == 2:
        theirs = [run_skimage(s, seen) for s in steps]
        cell["skimage"] = skimage_summary(steps, theirs)
        ratio = float(np.median([o.seconds for o in theirs]) / np.median([o.seconds for o in ours]))
    print(f"measured n={cell['n']} d={cell['d']}", file=sys.stderr)
    return cell, ratio


def measure_variant(missions: list[MissionInputs], pick: str) -> Json:
    """Our solver on the `paper` or `clipped` steps of a cell."""
    steps = [s for m in missions for s in getattr(m, pick)]
    warm_up(steps[0])
    outcomes = [run_ours(s) for s in steps]
    return {
        "n": missions[0].job.drones,
        "d": missions[0].job.dim,
        "f": sorted({s.liars for s in steps}),
        "step_thresholds": sorted({s.threshold for s in steps}),
        "attack_aimed_rate": sum(s.aimed for s in steps) / len(steps),
        **outcome_summary(outcomes),
        "methods_and_reasons": dict(sorted(Counter(o.detail for o in outcomes).items())),
    }


# ---------------------------------------------------------------- planning time


def time_plan(dim: int, effort: Effort, seed: int) -> Json:
    """`swarm plan` without the CLI: plan_mission + write_mission into a temp dir."""
    seconds = []
    for repeat in range(effort.plan_repeats):
        request = PlanRequest(
            drones=PLAN_DRONES, dim=dim, seed=seed + repeat, waypoints=effort.plan_waypoints
        )
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            write_mission(Path(out), plan_mission(request))
            seconds.append(time.perf_counter() - start)
    print(f"planned n={PLAN_DRONES} d={dim} K={effort.plan_waypoints}", file=sys.stderr)
    return {
        "n": PLAN_DRONES,
        "d": dim,
        "K": effort.plan_waypoints,
        "seconds": [round(x, 3) for x in seconds],
        "max_s": round(max(seconds), 3),
    }


# ---------------------------------------------------------------- targets and main


def target(name: str, goal: str, value: object, met: bool) -> Json:
    return {"name": name, "target": goal, "value": value, "met": met}


def targets(cells: list[Json], ratios: dict[int, float], plans: list[Json]) -> list[Json]:
    fakes = sum(_counts(c)["fake"] for c in cells)
    n101_d3 = next(c for c in cells if c["n"] == 101 and c["d"] == 3)
    median_ms = _field(n101_d3["solve_ms"], "median")
    speedup = ratios.get(101)
    plan_s = max(_field(p, "max_s") for p in plans)
    return [
        target("zero_fake_at_certified_budget", "0 fake answers in all cells", fakes, fakes == 0),
        target("median_solve_ms_n101_d3", f"< {TARGET_SOLVE_MS} ms", median_ms,
               median_ms < TARGET_SOLVE_MS),
        target("speedup_over_skimage_n101_d2", f">= {TARGET_SPEEDUP}x (median time ratio)",
               speedup, speedup is not None and speedup >= TARGET_SPEEDUP),
        target("plan_s_n101_K20", f"< {TARGET_PLAN_S} s (max over d and repeats)", plan_s,
               plan_s < TARGET_PLAN_S),
    ]  # fmt: skip


def _counts(cell: Json) -> dict[str, int]:
    counts = cell["counts"]
    assert isinstance(counts, dict)
    return counts


def _field(record: object, key: str) -> float:
    assert isinstance(record, dict)
    value = record[key]
    assert isinstance(value, int | float)
    return float(value)


def jobs_for(effort: Effort, seed: int) -> list[MissionJob]:
    return [
        MissionJob(n, d, seed * 1_000_000 + n * 1000 + d * 100 + k, effort)
        for n in SIZES
        for d in DIMS
        for k in range(effort.missions)
    ]


def run_benchmark(effort: Effort, seed: int, workers: int, quick: bool) -> Json:
    started, code = time.perf_counter(), code_state()  # the code imported now is measured
    built = build_all(jobs_for(effort, seed), workers)
    by_cell: dict[tuple[int, int], list[MissionInputs]] = {}
    for inputs in built:
        by_cell.setdefault((inputs.job.drones, inputs.job.dim), []).append(inputs)
    seen: set[str] = set()
    load = {"build_end": os.getloadavg()[0]}  # other work on the machine skews timings
    measured = [measure_cell(by_cell[key], seen) for key in sorted(by_cell)]
    cells = [c for c, _ in measured]
    ratios = {key[0]: r for key, (_, r) in zip(sorted(by_cell), measured, strict=True) if r}
    paper = [
        measure_variant(by_cell[key], "paper") for key in sorted(by_cell) if key[0] in PAPER_SIZES
    ]
    clipped = [measure_variant(by_cell[key], "clipped") for key in sorted(by_cell)]
    plans = [time_plan(d, effort, seed) for d in (3, 2)]
    load["end"] = os.getloadavg()[0]
    return {
        "benchmark": "solver",
        "machine": {**machine("numpy", "scikit-image"), "load_average_1m": load},
        "code": code,
        "config": config(effort, seed, workers, quick),
        "targets": targets(cells, ratios, plans),
        "cells": cells,
        "skimage_over_ours_median_time_d2": {str(n): round(r, 2) for n, r in ratios.items()},
        "skimage_warnings": sorted(seen),
        "paper_threshold": paper,
        "clipped_control": clipped,
        "plan": plans,
        "elapsed_s": round(time.perf_counter() - started, 1),
    }


def config(effort: Effort, seed: int, workers: int, quick: bool) -> Json:
    return {
        "seed": seed,
        "quick": quick,
        "workers_building_inputs": workers,
        "missions_per_cell": effort.missions,
        "waypoints_per_mission": effort.waypoints,
        "noise_draws_per_step": effort.draws,
        "attacked_steps_per_cell": effort.steps,
        "sigma_m": SIGMA_M,
        "noise": "gaussian N(0, sigma^2) per axis",
        "noise_clipped": False,
        "clipped_control_noise": "gaussian clipped to |noise| <= 2 sigma",
        "attack": "adversary.attacks.aim_collusion (rushing greedy colluder), liars = f",
        "correct_if": "|Q_hat - Q| <= E (manifest error_bound_m)",
        "timing": "time.perf_counter around the solver call only; one untimed warm-up per cell",
        "solver_kernels": "compiled (swarmd/core/_kernels.c)" if COMPILED else "numpy",
        "skimage": {
            "call": "skimage.measure.ransac(points, CircleModel, min_samples=3, ...)",
            "residual_threshold": "tolerance_m (tau)",
            "max_trials": SKIMAGE_MAX_TRIALS,
            "stop_probability": DEFAULT_CONFIDENCE,
            "waypoint": "model.center + model.radius * v",
        },
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print its JSON document to stdout."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--quick", action="store_true", help="a few trials: a smoke run")
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers must be at least 1, not {args.workers}")
    effort = QUICK if args.quick else FULL
    figures = run_benchmark(effort, args.seed, args.workers, args.quick)
    json.dump(figures, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
