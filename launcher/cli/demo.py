"""`swarm demo`: plan a small mission and fly it, with two colluding zombies.

d = 3, 9 drones, 5 waypoints, fault budget 2. By default it flies as real processes
over Zenoh on this machine (`swarm run`: a router, 7 `swarmd` drones and 2
`swarm-adversary zombie`s) at `--time-scale` 10, which takes about 40 s; `--sim`
uses the in-process simulator instead (about a second). Either way it prints the
per-step table and where the summary, the plot and the logs are.

`--vehicle ardupilot --sitl PATH` flies it on ArduCopter SITL instances instead of
the built-in kinematic vehicle, one per drone (`swarm run`'s vehicle flags, in
`launcher.cli.run_vehicle`, all apply): the drones then wait for each other until
every autopilot is airborne, which takes a while, and the run's deadline grows by it.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
from collections.abc import Callable
from pathlib import Path

from launcher.cli import plan as plan_cli
from launcher.cli import run as run_cli
from launcher.cli import run_vehicle
from launcher.cli import sim as sim_cli
from swarmd.errors import ConfigError

DEMO = {"drones": 9, "dim": 3, "waypoints": 5, "zombies": 2, "strategy": "collude"}
DEMO_TIME_SCALE = 10.0  # 5 steps of about 60 mission s each: under 40 s wall here


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("missions/demo"), help="mission directory")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--sim", action="store_true", help="use the in-process simulator")
    parser.add_argument(
        "--time-scale", type=float, default=DEMO_TIME_SCALE, help="mission s per wall s"
    )
    parser.add_argument("--json", action="store_true", help="print summary.json instead of a table")
    run_vehicle.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    if args.sim and (args.vehicle != "kinematic" or args.gcs is not None):
        raise ConfigError("--sim flies no vehicle and sends no telemetry: drop --vehicle, --gcs")
    if not 0 < args.time_scale < math.inf:  # refused before the plan overwrites --out
        raise ConfigError(f"--time-scale must be a positive number, got {args.time_scale}")
    plan_args = _defaults(plan_cli.add_arguments, ["--out", str(args.out), "--drones", "9"])
    plan_args.dim, plan_args.waypoints, plan_args.seed, plan_args.force = 3, 5, args.seed, True
    plan_args.faults = str(DEMO["zombies"])
    # With --json, stdout must hold the summary only.
    quiet = contextlib.redirect_stdout(io.StringIO()) if args.json else contextlib.nullcontext()
    with quiet:
        plan_cli.run(plan_args)
    if args.sim:
        sim_args = _defaults(sim_cli.add_arguments, [str(args.out)])
    else:
        sim_args = _defaults(run_cli.add_arguments, [str(args.out)])
        sim_args.time_scale = args.time_scale
        for name in run_vehicle.DESTS:
            setattr(sim_args, name, getattr(args, name))
    sim_args.zombies, sim_args.strategy, sim_args.seed, sim_args.json = (
        DEMO["zombies"],
        DEMO["strategy"],
        args.seed,
        args.json,
    )
    return sim_cli.run(sim_args) if args.sim else run_cli.run(sim_args)


def _defaults(
    add: Callable[[argparse.ArgumentParser], None], argv: list[str]
) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add(parser)
    return parser.parse_args(argv)
