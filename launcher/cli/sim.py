"""`swarm sim DIR`: run a planned mission in the in-process simulator."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from rich.console import Console

from adversary.behaviours import BEHAVIOURS
from launcher.mission_dir import check_writable, load_mission_dir
from launcher.results import plot
from launcher.results.report import print_table, sim_summary
from launcher.results.save import save_results
from launcher.simulation.simulator import SimConfig, simulate
from swarmd.errors import ConfigError
from swarmd.mission import Clue, Manifest, Truth


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mission", type=Path, help="mission directory written by `swarm plan`")
    parser.add_argument("--zombies", type=int, default=0, help="compromised insiders")
    parser.add_argument("--strategy", default="collude", choices=sorted(BEHAVIOURS))
    parser.add_argument("--from-step", type=int, default=0, help="step from which zombies lie")
    parser.add_argument("--loss", type=float, default=0.0, help="message loss rate in [0, 1)")
    parser.add_argument(
        "--burst", type=float, metavar="COPIES", help="lose in bursts this long on average"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print summary.json instead of a table")


def run(args: argparse.Namespace) -> int:
    manifest, clues, truth = load_mission(args.mission)
    config = sim_config(args, manifest)
    check_writable(args.mission / "results", "results directory")
    started = time.perf_counter()
    outcome = simulate(manifest, clues, truth, config)
    summary = sim_summary(outcome, config, time.perf_counter() - started)
    drawing = plot.from_sim(outcome)
    results = args.mission / "results"
    picture = save_results(
        results, summary, lambda path: plot.render(drawing, path), command="swarm sim"
    )
    if args.json:
        json.dump(summary, sys.stdout, indent=1)
        print()
    else:
        print_table(summary, Console())
        print(f"summary: {args.mission / 'results' / 'summary.json'}")
        print(f"plot: {picture or '(none)'}")
    return 0 if summary["success"] else 1


def load_mission(directory: Path) -> tuple[Manifest, list[Clue], Truth]:
    """The mission, every clue checked (`launcher.mission_dir`)."""
    mission = load_mission_dir(directory)
    return mission.manifest, list(mission.clues), mission.truth


def sim_config(args: argparse.Namespace, manifest: Manifest) -> SimConfig:
    if not 0 <= args.zombies <= manifest.drones:
        raise ConfigError(f"--zombies must be in [0, {manifest.drones}]")
    if not 0 <= args.from_step < manifest.waypoints:
        raise ConfigError(f"--from-step must be in [0, {manifest.waypoints - 1}]")
    if not 0 <= args.loss < 1:
        raise ConfigError("--loss must be in [0, 1)")
    if args.burst is not None and not 1 <= args.burst < math.inf:  # also refuses NaN
        raise ConfigError(
            f"--burst must be a finite number of copies, at least 1, got {args.burst}"
        )
    return SimConfig(
        zombies=args.zombies,
        strategy=args.strategy,
        from_step=args.from_step,
        loss=args.loss,
        seed=args.seed,
        burst_copies=args.burst,
    )
