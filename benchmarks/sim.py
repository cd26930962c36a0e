"""Simulator speed and the adversary's success rate, as JSON on stdout.

    python benchmarks/sim.py [--quick] [--missions 30] [--workers 2] [--loss-sweep]

Sections of the document:
- throughput: mission steps per second of the in-process simulator
  (`launcher.simulation.simulator`) for n = 21, d = 3, no liars: every drone a real protocol
  core, every message signed and verified (Ed25519), on the seeded virtual-clock bus.
- targets: the wall time of a 10-step mission of 21 drones (d = 3) against 2 s.
- adversary: for n = 21, d ∈ {2, 3}, strategy ∈ {collude, tangent}, commit-reveal on and
  off, and f ∈ {budget, budget + 1, the paper's bound ⌊(n − d − 1)/2⌋, the majority
  ⌈n/2⌉}, the share of missions that succeeded, that had an honest drone follow a fake
  (a decision further than E from the truth), or that aborted. Each cell is
  `--missions` seeded missions (distinct plans x simulator seeds). The last f is above
  the paper's bound, where no algorithm can win; it is measured, never asserted.
- controls: the same liars against a weakened protocol, to show what holds them off:
  "uncertified" publishes the plan with m* = d (the paper's exact-point budget, so T =
  f + d + 1 and f is the paper's bound), with and without the solver's ambiguity check;
  "no_outlier_bound" keeps the certificate but drops the solver's max_outliers rule.
- liveness_vs_loss (with --loss-sweep): mission success against message loss, at f = 0
  and f = budget with silent liars (the strategy that leaves the least margin) and with
  colluding liars, with each copy lost independently and, at the same mean, in
  Gilbert–Elliott bursts of BURST_COPIES copies of one link, and at a rate of its own
  per directed link (uniform in [0, 2 × the mean], so a pair's two directions differ);
  and, without loss, with one drone cut off from everyone for PARTITION_S at a seeded
  moment of the mission. `--liveness-only` runs this section alone (`--losses` picks the
  loss rates, `--models` the loss models).

Timings are medians over repeated runs on whatever else the machine is doing; the
1-minute load average is recorded beside them.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import json
import math
import os
import random
import resource
import statistics
import sys
import time
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any
from unittest import mock

import swarmd.core.node as node_module
from launcher.planning.plan import PlannedMission, PlanRequest, plan_mission
from launcher.results.provenance import code_state, machine
from launcher.results.report import sim_summary
from launcher.simulation.simulator import SimConfig, simulate
from swarmd.core.geometry import solve
from swarmd.core.messages import DroneId
from swarmd.mission import StepPublic
from swarmd.transport.memory import Partition

Json = dict[str, Any]
DRONES = 21
SIGMA_M = 2.0
TARGET_S = 2.0
TARGET_WAYPOINTS = 10
STRATEGIES = ("collude", "tangent")
LEVELS = ("budget", "budget+1", "paper_bound", "majority")
LOSSES = (0.0, 0.005, 0.01, 0.02, 0.05, 0.1)
OUTCOMES = ("success", "fake", "aborted")
BURST_COPIES = 8.0  # the sweep's burst length, in copies of one link, at each mean loss
MODELS = ("independent", "burst", "asymmetric", "partition")  # how the sweep's links lose
PARTITION_S = 3.0  # how long the partition model cuts one drone off


@dataclasses.dataclass(frozen=True)
class Effort:
    missions: int  # per cell: plans x sims_per_plan
    sims_per_plan: int
    waypoints: int  # steps per mission in the adversary table
    timing_runs: int


FULL = Effort(missions=30, sims_per_plan=3, waypoints=3, timing_runs=3)
QUICK = Effort(missions=1, sims_per_plan=1, waypoints=1, timing_runs=1)


@dataclasses.dataclass(frozen=True)
class Job:
    dim: int
    plan_seed: int
    waypoints: int
    commit_reveal: bool
    strategy: str
    level: str
    sim_seed: int
    loss: float = 0.0
    control: str = ""  # "", "uncertified", "uncertified_no_ambiguity", "no_outlier_bound"
    model: str = "independent"  # how links lose `loss` (MODELS)


@functools.cache
def planned(dim: int, seed: int, waypoints: int, commit_reveal: bool = True) -> PlannedMission:
    """A certified plan at the largest budget; the plain variant is the same mission."""
    if not commit_reveal:
        base = planned(dim, seed, waypoints)
        manifest = dataclasses.replace(base.manifest, commit_reveal=False)
        return dataclasses.replace(base, manifest=manifest.signed_by(base.authority))
    request = PlanRequest(drones=DRONES, dim=dim, seed=seed, waypoints=waypoints, sigma_m=SIGMA_M)
    return plan_mission(request)


@functools.cache
def uncertified(dim: int, seed: int, waypoints: int, commit_reveal: bool) -> PlannedMission:
    """The plan as an uncertified planner would publish it: m* = d at every step."""
    base = planned(dim, seed, waypoints, commit_reveal)
    m = base.manifest
    budget = (m.drones - dim - 1) // 2
    manifest = dataclasses.replace(
        m,
        steps=tuple(StepPublic(s.direction, dim) for s in m.steps),
        m_star=dim,
        fault_budget=budget,
        threshold=budget + dim + 1,
    )
    return dataclasses.replace(base, manifest=manifest.signed_by(base.authority))


@contextlib.contextmanager
def weakened_solver(control: str) -> Iterator[None]:
    """Patch the solver the protocol core calls (benchmark-only; the core is unchanged)."""
    changes: dict[str, object] = {}
    if control == "uncertified_no_ambiguity":
        changes["ambiguity_m"] = math.inf
    if control == "no_outlier_bound":
        changes["max_outliers"] = None
    if not changes:
        yield
        return

    def weak(points_m: Any, direction: Any, **kwargs: Any) -> Any:
        return solve(points_m, direction, **{**kwargs, **changes})

    with mock.patch.object(node_module, "solve", weak):
        yield


def liars_at(level: str, budget: int, dim: int) -> int:
    return {
        "none": 0,
        "budget": budget,
        "budget+1": budget + 1,
        "paper_bound": (DRONES - dim - 1) // 2,
        "majority": (DRONES + 1) // 2,
    }[level]


def link_faults(job: Job, drones: int) -> dict[str, Any]:
    """The SimConfig fields of `job.model` (see the module docstring), seeded by the job.
    Per-link rates and partitions are built here from fields every simulator version
    has, so that benchmarks/compare.py can fly the same links on older code."""
    rng = random.Random(f"{job.plan_seed}/{job.sim_seed}/{job.model}")
    if job.model == "burst":
        return {"burst_copies": BURST_COPIES}
    if job.model == "asymmetric":
        pairs = [(a, b) for a in range(drones) for b in range(drones) if a != b]
        rates = [(DroneId(a), DroneId(b), rng.uniform(0, 2 * job.loss)) for a, b in pairs]
        return {"loss": 0.0, "link_loss": tuple(rates)}
    if job.model == "partition":
        start = rng.uniform(0.0, 120.0)  # a 3-step mission's commitments end near 130 s
        cut = Partition(DroneId(rng.randrange(drones)), start, start + PARTITION_S)
        return {"partitions": (cut,)}
    return {}


def run_job(job: Job) -> tuple[Job, int, str]:
    """One seeded mission: (job, liars, outcome) with outcome in OUTCOMES."""
    plan = planned(job.dim, job.plan_seed, job.waypoints, job.commit_reveal)
    if job.control.startswith("uncertified"):
        plan = uncertified(job.dim, job.plan_seed, job.waypoints, job.commit_reveal)
    zombies = liars_at(job.level, plan.manifest.fault_budget, job.dim)
    config = SimConfig(
        zombies=zombies,
        strategy=job.strategy,
        seed=job.sim_seed,
        **{"loss": job.loss, **link_faults(job, plan.manifest.drones)},
    )
    with weakened_solver(job.control):
        result = simulate(plan.manifest, list(plan.clues), plan.truth, config)
    outcome = sim_summary(result, config, 0)
    verdict = {"success": "success", "wrong_decision": "fake", "aborted": "aborted"}
    return job, zombies, verdict[outcome["outcome"]]


def run_all(jobs: list[Job], workers: int) -> list[tuple[Job, int, str]]:
    # Plans are made here, before the pool forks, so every worker inherits the cache.
    for job in jobs:
        planned(job.dim, job.plan_seed, job.waypoints, job.commit_reveal)
        if job.control.startswith("uncertified"):
            uncertified(job.dim, job.plan_seed, job.waypoints, job.commit_reveal)
    if workers <= 1:
        return [run_job(job) for job in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(run_job, jobs, chunksize=4))


def wilson(hits: int, total: int, z: float = 1.96) -> list[float]:
    """95% Wilson score interval for a proportion."""
    if total == 0:
        return [0.0, 1.0]
    p = hits / total
    centre = (p + z * z / (2 * total)) / (1 + z * z / total)
    half = z * math.sqrt(p * (1 - p) / total + z * z / (4 * total * total)) / (1 + z * z / total)
    return [round(max(0.0, centre - half), 4), round(min(1.0, centre + half), 4)]


def cell_figures(results: Iterable[tuple[Job, int, str]]) -> Json:
    rows = list(results)
    counts = Counter(outcome for _, _, outcome in rows)
    total = len(rows)
    return {
        "f": sorted({zombies for _, zombies, _ in rows}),
        "missions": total,
        "counts": {k: counts[k] for k in OUTCOMES},
        "rates": {k: round(counts[k] / total, 4) for k in OUTCOMES},
        "fake_wilson95": wilson(counts["fake"], total),
    }


def adversary_table(effort: Effort, workers: int) -> list[Json]:
    plans = effort.missions // effort.sims_per_plan
    jobs = [
        Job(dim, plan, effort.waypoints, cr, strategy, level, sim)
        for dim in (2, 3)
        for plan in range(plans)
        for cr in (True, False)
        for strategy in STRATEGIES
        for level in LEVELS
        for sim in range(effort.sims_per_plan)
    ]
    cells: dict[tuple[int, str, bool, str], list[tuple[Job, int, str]]] = {}
    for row in run_all(jobs, workers):
        job = row[0]
        cells.setdefault((job.dim, job.strategy, job.commit_reveal, job.level), []).append(row)
    return [
        {"dim": d, "strategy": s, "commit_reveal": cr, "level": level, **cell_figures(rows)}
        for (d, s, cr, level), rows in sorted(
            cells.items(), key=lambda kv: (kv[0][0], kv[0][1], not kv[0][2], LEVELS.index(kv[0][3]))
        )
    ]


CONTROLS = (
    ("uncertified", "budget"),  # the uncertified budget is the paper's bound
    ("uncertified_no_ambiguity", "budget"),
    ("no_outlier_bound", "budget+1"),
    ("no_outlier_bound", "paper_bound"),
)


def controls_table(effort: Effort, workers: int) -> list[Json]:
    """Rushing colluders (plain broadcast) against the weakened protocols."""
    plans = effort.missions // effort.sims_per_plan
    jobs = [
        Job(dim, plan, effort.waypoints, False, "collude", level, sim, control=control)
        for dim in (2, 3)
        for plan in range(plans)
        for control, level in CONTROLS
        for sim in range(effort.sims_per_plan)
    ]
    cells: dict[tuple[int, str, str], list[tuple[Job, int, str]]] = {}
    for row in run_all(jobs, workers):
        cells.setdefault((row[0].dim, row[0].control, row[0].level), []).append(row)
    return [
        {"dim": d, "control": c, "strategy": "collude", "commit_reveal": False, "level": level}
        | cell_figures(rows)
        for (d, c, level), rows in sorted(cells.items())
    ]


LIVENESS_CELLS = (("none", "withhold"), ("budget", "withhold"), ("budget", "collude"))


def liveness_table(
    effort: Effort, workers: int, losses: Sequence[float] = LOSSES, models: Sequence[str] = MODELS
) -> list[Json]:
    plans = effort.missions // effort.sims_per_plan
    jobs = [
        Job(3, plan, effort.waypoints, True, strategy, level, sim, loss, model=model)
        for plan in range(plans)
        for level, strategy in LIVENESS_CELLS
        for model, loss in _model_losses(models, losses)
        for sim in range(effort.sims_per_plan)
    ]
    cells: dict[tuple[str, str, float, str], list[tuple[Job, int, str]]] = {}
    for row in run_all(jobs, workers):
        job = row[0]
        cells.setdefault((job.level, job.strategy, job.loss, job.model), []).append(row)
    return [
        {
            "dim": 3,
            "strategy": strategy,
            "level": level,
            "loss": loss,
            "loss_model": _model_name(model),
            **cell_figures(rows),
        }
        for (level, strategy, loss, model), rows in sorted(cells.items())
    ]


def _model_losses(models: Sequence[str], losses: Sequence[float]) -> list[tuple[str, float]]:
    """(model, mean loss) cells: a loss of 0 is flown once, the partition without loss."""
    cells = [("independent", 0.0)] if 0.0 in losses and "independent" in models else []
    for model in models:
        if model == "partition":
            cells.append((model, 0.0))
        else:
            cells += [(model, loss) for loss in losses if loss > 0]
    return cells


def _model_name(model: str) -> str:
    if model == "burst":
        return f"burst {BURST_COPIES:g}"
    if model == "partition":
        return f"partition {PARTITION_S:g} s"
    return model


def timed_mission(waypoints: int, zombies: int, runs: int) -> Json:
    """Wall time of one full mission (n = 21, d = 3), median over `runs`."""
    plan = planned(3, 0, waypoints)
    walls, cpus, outcome = [], [], None
    for run in range(runs):
        config = SimConfig(zombies=zombies, strategy="collude", seed=run)
        started, cpu = time.perf_counter(), time.process_time()
        outcome = simulate(plan.manifest, list(plan.clues), plan.truth, config)
        walls.append(time.perf_counter() - started)
        cpus.append(time.process_time() - cpu)
    assert outcome is not None
    wall = statistics.median(walls)
    return {
        "drones": DRONES,
        "dim": 3,
        "waypoints": waypoints,
        "zombies": zombies,
        "runs": runs,
        "wall_s": [round(w, 3) for w in walls],
        "median_wall_s": round(wall, 3),
        "median_cpu_s": round(statistics.median(cpus), 3),  # less disturbed by other load
        "steps_per_s": round(waypoints / wall, 2),
        "messages_per_s": round(outcome.messages_sent / wall),
    }


def speed(effort: Effort) -> tuple[Json, Json]:
    honest = timed_mission(TARGET_WAYPOINTS, 0, effort.timing_runs)
    budget = planned(3, 0, TARGET_WAYPOINTS).manifest.fault_budget
    attacked = timed_mission(TARGET_WAYPOINTS, budget, effort.timing_runs)
    target = {
        "what": "10-step mission, n = 21, d = 3, signatures included, no liars",
        "target_s": TARGET_S,
        "median_wall_s": honest["median_wall_s"],
        "median_cpu_s": honest["median_cpu_s"],
        "met": honest["median_wall_s"] < TARGET_S,
        "with_budget_colluders_median_wall_s": attacked["median_wall_s"],
        "with_budget_colluders_met": attacked["median_wall_s"] < TARGET_S,
    }
    return {"honest": honest, "budget_colluders": attacked}, target


def plans_used(effort: Effort) -> list[Json]:
    plans = effort.missions // effort.sims_per_plan
    out = []
    for dim in (2, 3):
        manifests = [planned(dim, seed, effort.waypoints).manifest for seed in range(plans)]
        out.append(
            {
                "dim": dim,
                "plans": plans,
                "fault_budget": sorted({m.fault_budget for m in manifests}),
                "m_star": sorted({m.m_star for m in manifests}),
                "threshold": sorted({m.threshold for m in manifests}),
                "paper_bound": (DRONES - dim - 1) // 2,
                "majority": (DRONES + 1) // 2,
                "error_bound_m": round(statistics.median(m.error_bound_m for m in manifests), 1),
                "tolerance_m": manifests[0].tolerance_m,
            }
        )
    return out


def run_benchmark(effort: Effort, workers: int, quick: bool, loss_sweep: bool) -> Json:
    started, code = time.perf_counter(), code_state()  # the code imported now is measured
    load = {"start": os.getloadavg()[0]}
    throughput, target = speed(effort)
    load["after_timing"] = os.getloadavg()[0]
    table = adversary_table(effort, workers)
    document: Json = {
        "benchmark": "sim",
        "machine": {**machine(), "load_average_1m": load},
        "code": code,
        "config": {
            "quick": quick,
            "workers": workers,
            "drones": DRONES,
            "sigma_m": SIGMA_M,
            "missions_per_cell": effort.missions,
            "sims_per_plan": effort.sims_per_plan,
            "waypoints_per_mission": effort.waypoints,
            "liars_lie_from_step": 0,
            "loss": 0.0,
            "fake_means": "some honest drone decided a waypoint further than E from the truth",
        },
        "throughput": throughput,
        "targets": {"mission_10_steps_n21_d3": target},
        "plans": plans_used(effort),
        "adversary": table,
        "controls": controls_table(effort, workers),
    }
    if loss_sweep:
        document["liveness_vs_loss"] = liveness_table(effort, workers)
    load["end"] = os.getloadavg()[0]
    document["elapsed_s"] = round(time.perf_counter() - started, 1)
    document["cpu_s"] = round(cpu_seconds(), 1)  # this process and its workers
    return document


def cpu_seconds() -> float:
    own, children = (
        resource.getrusage(who) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
    )
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _losses(text: str) -> tuple[float, ...]:
    """`--losses`: comma-separated rates, each in [0, 1)."""
    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a list of numbers: {text!r}") from None
    if not values or not all(0 <= v < 1 for v in values):  # also refuses NaN
        raise argparse.ArgumentTypeError(f"each loss must be in [0, 1): {text!r}")
    return values


def _models(text: str) -> tuple[str, ...]:
    """`--models`: comma-separated names from MODELS."""
    names = tuple(part.strip() for part in text.split(","))
    unknown = [n for n in names if n not in MODELS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"unknown loss model {unknown}: give {', '.join(MODELS)}")
    return names


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print its JSON document to stdout."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--quick", action="store_true", help="one mission per cell: a smoke run")
    parser.add_argument("--missions", type=int, help="missions per cell (default 30)")
    parser.add_argument("--workers", type=int, help="processes (default: cpus; 1 with --quick)")
    parser.add_argument("--loss-sweep", action="store_true", help="add liveness against loss")
    parser.add_argument("--liveness-only", action="store_true", help="only liveness against loss")
    parser.add_argument(
        "--losses", type=_losses, default=LOSSES, help="comma-separated loss rates in [0, 1)"
    )
    parser.add_argument(
        "--models", type=_models, default=MODELS, help=f"comma-separated: {', '.join(MODELS)}"
    )
    args = parser.parse_args(argv)
    for flag, value in (("--missions", args.missions), ("--workers", args.workers)):
        if value is not None and value < 1:
            parser.error(f"{flag} must be at least 1, not {value}")
    effort = QUICK if args.quick else FULL
    if args.missions is not None:
        effort = dataclasses.replace(effort, missions=max(args.missions, effort.sims_per_plan))
    workers = args.workers or (1 if args.quick else os.cpu_count() or 1)
    if args.liveness_only:
        started, code = time.perf_counter(), code_state()
        figures = {
            "benchmark": "sim_liveness",
            "machine": {**machine(), "load_average_1m": os.getloadavg()[0]},
            "code": code,
            "liveness_vs_loss": liveness_table(effort, workers, args.losses, args.models),
            "elapsed_s": round(time.perf_counter() - started, 1),
        }
    else:
        figures = run_benchmark(effort, workers, args.quick, args.loss_sweep)
    json.dump(figures, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
