"""`swarm plan`: flags -> PlanRequest -> mission directory."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import time
from collections.abc import Callable
from pathlib import Path

from launcher.planning.output import check_out_dir, write_mission
from launcher.planning.plan import PlannedMission, PlanRequest, plan_mission
from swarmd.codec_fields import MAX_DRONES
from swarmd.config import comma_floats
from swarmd.errors import ConfigError
from swarmd.geodesy import geodetic_to_enu
from swarmd.mission import Origin


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, help="mission directory to write")
    parser.add_argument("--drones", type=int, required=True, help="swarm size n")
    parser.add_argument("--dim", type=int, choices=(2, 3), default=3, help="dimension d")
    parser.add_argument("--waypoints", type=int, default=5, help="random path length K")
    parser.add_argument(
        "--path", type=Path, help="JSON file with the true waypoints (ENU or lat/lon/alt)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sigma", type=float, default=2.0, help="GNSS noise σ in metres")
    parser.add_argument("--tolerance", type=float, help="inlier tolerance τ in metres (default 3σ)")
    parser.add_argument(
        "--faults", default="auto", help="fault budget f, or 'auto' for the largest certified"
    )
    parser.add_argument("--fault-mode", choices=("fixed", "roster"), default="fixed")
    parser.add_argument("--slack", type=int, default=0, help="extra honest drones kept in reserve")
    parser.add_argument(
        "--radius-min", type=float, default=100.0, help="smallest sphere radius (m)"
    )
    parser.add_argument(
        "--radius-max", type=float, default=1000.0, help="largest sphere radius (m)"
    )
    parser.add_argument(
        "--error-ratio", type=float, default=0.5, help="error bound E as a fraction of r"
    )
    parser.add_argument(
        "--elevation-max", type=float, default=45.0, help="3-D: elevation band ±deg"
    )
    parser.add_argument("--launch", help="launch point A in ENU metres, e.g. 0,0,0")
    parser.add_argument(
        "--origin", default="46.5197,6.6323,400", help="geodetic origin lat,lon,alt"
    )
    parser.add_argument("--no-commit-reveal", action="store_true", help="paper's plain broadcast")
    parser.add_argument(
        "--force", action="store_true", help="overwrite an existing mission in --out"
    )
    parser.add_argument(
        "--tls", action="store_true", help="also issue the mission PKI into --out/tls"
    )


def run(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    request = request_from_args(args)
    existed = args.out.exists()
    try:
        check_out_dir(args.out, force=args.force)  # before the planning work, not after
        planned = plan_mission(request)
        issue_pki = _issue_certificates(planned) if args.tls else None
        write_mission(args.out, planned, extra=issue_pki)  # all or nothing, the PKI included
    except BaseException:
        if not existed:
            with contextlib.suppress(OSError):
                args.out.rmdir()  # the empty directory the checks made, and only that
        raise
    m = planned.manifest
    print(
        f"planned mission {m.mission_id}: n={m.drones} d={m.dim} K={m.waypoints} "
        f"f={m.fault_budget} m*={m.m_star} T={m.threshold} τ={m.tolerance_m:.2f} m "
        f"E={m.error_bound_m:.1f} m in {time.perf_counter() - started:.1f} s -> {args.out}"
    )
    return 0


def _issue_certificates(planned: PlannedMission) -> Callable[[Path], None]:
    """What issues a fresh CA and certificates (router, launcher, drones) for the new
    mission into its stage's tls/, which then replaces a replaced mission's old PKI;
    emitters and observers get theirs from `swarm deploy certs` or `swarm run --tls`."""

    def issue(stage: Path) -> None:
        from launcher.deploy import pki

        m = planned.manifest
        pki.issue(stage / pki.TLS_DIR, m.mission_id, pki.identities(m.drones))

    return issue


def request_from_args(args: argparse.Namespace) -> PlanRequest:
    if not args.dim + 1 <= args.drones <= MAX_DRONES:  # the wire format's roster cap
        raise ConfigError(
            f"--drones must be in [{args.dim + 1}, {MAX_DRONES}] (at most {MAX_DRONES}: "
            f"the message format numbers drones in one byte), got {args.drones}"
        )
    origin = Origin(*comma_floats("--origin", args.origin, 3))
    path = _read_path(args.path, args.dim, origin) if args.path else None
    launch = comma_floats("--launch", args.launch, args.dim) if args.launch else None
    return PlanRequest(
        drones=args.drones,
        dim=args.dim,
        seed=args.seed,
        waypoints=len(path) if path else args.waypoints,
        path_enu_m=path,
        sigma_m=args.sigma,
        tolerance_m=args.tolerance,
        faults=_faults(args.faults),
        radius_min_m=args.radius_min,
        radius_max_m=args.radius_max,
        error_ratio=args.error_ratio,
        elevation_max_deg=args.elevation_max,
        slack=args.slack,
        fault_mode=args.fault_mode,
        commit_reveal=not args.no_commit_reveal,
        launch_enu_m=launch,
        origin=origin,
    )


def _faults(text: str) -> int | None:
    if text == "auto":
        return None
    try:
        return int(text)
    except ValueError:
        raise ConfigError(f"--faults must be an integer or 'auto', got {text!r}") from None


def _read_path(path: Path, dim: int, origin: Origin) -> tuple[tuple[float, ...], ...]:
    """Waypoints from JSON: {"waypoints_enu_m": [[e, n(, u)], ...]}
    or {"waypoints_geodetic": [[lat, lon, alt], ...]}."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ConfigError(f"--path {path}: cannot read JSON ({err})") from err
    if (
        not isinstance(data, dict)
        or len(data) != 1
        or not data.keys() <= {"waypoints_enu_m", "waypoints_geodetic"}
    ):
        raise ConfigError(f"--path {path}: expected one key, waypoints_enu_m or waypoints_geodetic")
    key, rows = next(iter(data.items()))
    width = 3 if key == "waypoints_geodetic" else dim
    points = [
        _row(row, width, f"--path {path}: {key}[{i}]") for i, row in enumerate(_list(rows, path))
    ]
    if key == "waypoints_geodetic":
        points = [geodetic_to_enu(p[0], p[1], p[2], origin)[:dim] for p in points]
    return tuple(points)


def _list(rows: object, path: Path) -> list[object]:
    if not isinstance(rows, list) or not rows:
        raise ConfigError(f"--path {path}: expected a non-empty list of waypoints")
    return rows


def _row(row: object, width: int, where: str) -> tuple[float, ...]:
    if not isinstance(row, list) or len(row) != width:
        raise ConfigError(f"{where}: expected {width} finite numbers")
    numbers = [x for x in row if isinstance(x, int | float) and not isinstance(x, bool)]
    if len(numbers) != width or not all(math.isfinite(x) for x in numbers):
        raise ConfigError(f"{where}: expected {width} finite numbers")
    return tuple(float(x) for x in numbers)
