"""The vehicle flags of `swarm run` and `swarm demo`: which autopilots the drones fly.

  --vehicle kinematic|ardupilot
  --sitl PATH             start one arducopter SITL per drone (default $GEOSWARM_ARDUCOPTER)
  --sitl-defaults FILE    instead of the copter.parm of the binary's source tree
  --mavlink-base URL      attach to running instances: tcp:HOST:PORT + 10·i
  --mavlink-map FILE      JSON {"<drone id>": "URL", ...}: real vehicles, odd layouts
  --on-finish land|rtl|hold, --altitude-m M, --ready-timeout S   (autopilots only)
  --gcs udpout:HOST:PORT  every drone's own MAVLink telemetry, with any vehicle

With `--vehicle ardupilot`, one of --sitl, --mavlink-base and --mavlink-map says where
the autopilots are (the environment's GEOSWARM_ARDUCOPTER stands in for --sitl when
none is given). Everything is checked before anything starts: a bad combination, a
bad file, a missing binary or a busy SITL port is a ConfigError (one line, exit 2).
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Mapping
from pathlib import Path

from launcher.runner.sitl import SITLPlan, ground_up_m
from launcher.runner.vehicles import (
    READY_TIMEOUT_S,
    VehicleSetup,
    base_urls,
    load_mavlink_map,
    sitl_urls,
)
from swarmd.errors import ConfigError
from swarmd.mission import Manifest, Truth
from swarmd.observers import check_gcs_url
from swarmd.vehicle.autopilot import MIN_ALTITUDE_M, ON_FINISH

ENV_BINARY = "GEOSWARM_ARDUCOPTER"
VEHICLES = ("kinematic", "ardupilot")
SOURCES = ("sitl", "mavlink_base", "mavlink_map")
AUTOPILOT_ONLY = (*SOURCES, "sitl_defaults", "on_finish", "altitude_m", "ready_timeout")
DESTS = ("vehicle", *AUTOPILOT_ONLY, "gcs")  # every flag this module adds, by its dest


def add_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("vehicles (docs/autopilot.md)")
    group.add_argument("--vehicle", choices=VEHICLES, default="kinematic")
    group.add_argument(
        "--sitl", type=Path, metavar="PATH", help=f"arducopter SITL binary (or ${ENV_BINARY})"
    )
    group.add_argument("--sitl-defaults", type=Path, metavar="FILE", help="SITL defaults file")
    group.add_argument("--mavlink-base", metavar="URL", help="tcp:HOST:PORT of drone 0, +10·i")
    group.add_argument("--mavlink-map", type=Path, metavar="FILE", help='{"<id>": "URL"} JSON')
    group.add_argument("--on-finish", choices=ON_FINISH, help="at the end (default land)")
    group.add_argument("--altitude-m", type=float, help="above home: take-off and 2-D missions")
    group.add_argument("--ready-timeout", type=float, help="wall s to get each vehicle airborne")
    group.add_argument("--gcs", metavar="URL", help="MAVLink telemetry out: udpout:HOST:PORT")


def flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def vehicle_setup(
    args: argparse.Namespace,
    manifest: Manifest,
    truth: Truth,
    mission: Path,
    env: Mapping[str, str] = os.environ,
) -> VehicleSetup:
    """The run's vehicles from the flags (module docstring); ConfigError if bad."""
    if args.gcs is not None:
        check_gcs_url(args.gcs)
    if args.vehicle == "kinematic":
        given = [flag(n) for n in AUTOPILOT_ONLY if getattr(args, n) is not None]
        if given:
            raise ConfigError(f"{given[0]} needs --vehicle ardupilot")
        return VehicleSetup(gcs=args.gcs)
    _check_numbers(args)
    sitl, urls = _autopilots(args, manifest, truth, mission, env)
    return VehicleSetup(
        vehicle=args.vehicle,
        urls=urls,
        on_finish=args.on_finish or "land",
        altitude_m=args.altitude_m,
        ready_timeout_s=READY_TIMEOUT_S if args.ready_timeout is None else args.ready_timeout,
        gcs=args.gcs,
        sitl=sitl,
    )


def _autopilots(
    args: argparse.Namespace,
    manifest: Manifest,
    truth: Truth,
    mission: Path,
    env: Mapping[str, str],
) -> tuple[SITLPlan | None, tuple[str, ...]]:
    given = [name for name in SOURCES if getattr(args, name) is not None]
    if len(given) > 1:
        raise ConfigError(f"{flag(given[0])} and {flag(given[1])} exclude each other")
    if args.sitl_defaults is not None and given and given != ["sitl"]:
        raise ConfigError(f"--sitl-defaults goes with --sitl, not {flag(given[0])}")
    n = manifest.drones
    if args.mavlink_base is not None:
        return None, base_urls(args.mavlink_base, n)
    if args.mavlink_map is not None:
        return None, load_mavlink_map(args.mavlink_map, n)
    binary = args.sitl or (Path(env[ENV_BINARY]) if env.get(ENV_BINARY) else None)
    if binary is None:
        raise ConfigError(
            f"--vehicle ardupilot needs --sitl PATH (or ${ENV_BINARY}), "
            "--mavlink-base URL or --mavlink-map FILE"
        )
    ground_m = ground_up_m(manifest, truth, mission / "clues")
    work = mission / "results" / "sitl"
    plan = SITLPlan.check(
        binary, args.sitl_defaults, manifest, args.time_scale, work, ground_m=ground_m
    )
    return plan, sitl_urls(n)


def _check_numbers(args: argparse.Namespace) -> None:
    altitude = args.altitude_m
    if altitude is not None and not (math.isfinite(altitude) and altitude >= MIN_ALTITUDE_M):
        raise ConfigError(f"--altitude-m must be at least {MIN_ALTITUDE_M} m, got {altitude}")
    timeout = args.ready_timeout
    if timeout is not None and not (math.isfinite(timeout) and timeout > 0):
        raise ConfigError(f"--ready-timeout must be a positive number, got {timeout}")


__all__ = ["DESTS", "ENV_BINARY", "add_arguments", "vehicle_setup"]
