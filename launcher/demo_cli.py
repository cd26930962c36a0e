"""`swarm demo`: plan a small mission and fly it with two colluding zombies.

d = 3, 9 drones, 5 waypoints. It runs on the built-in simulator with nothing to
install, and prints where the results are.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from launcher import plan_cli, sim_cli

DEMO = {"drones": 9, "dim": 3, "waypoints": 5, "zombies": 2, "strategy": "collude"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("missions/demo"), help="mission directory")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--json", action="store_true", help="print summary.json instead of a table")


def run(args: argparse.Namespace) -> int:
    plan_args = _defaults(plan_cli.add_arguments, ["--out", str(args.out), "--drones", "9"])
    plan_args.dim, plan_args.waypoints, plan_args.seed, plan_args.force = 3, 5, args.seed, True
    plan_args.faults = str(DEMO["zombies"])
    plan_cli.run(plan_args)
    sim_args = _defaults(sim_cli.add_arguments, [str(args.out)])
    sim_args.zombies, sim_args.strategy, sim_args.seed, sim_args.json = (
        2,
        "collude",
        args.seed,
        args.json,
    )
    return sim_cli.run(sim_args)


def _defaults(add: object, argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add(parser)  # type: ignore[operator]
    return parser.parse_args(argv)
