"""The mission compiler (`swarm plan`): trusted and offline.

From the true waypoints it draws, for every step s, a public direction v_s, a secret
radius r_s and centre c_s = Q_s - r_s·v_s, and a well-spread layout of unit vectors
u_{i,s} (randomly rotated, ids permuted). Drone i's clue is the offset
δ_{i,s} = c_s + r_s·u_{i,s} - Q_{s-1} (with Q_{-1} the launch point A).

Each step is certified (`launcher.planning.certificate`): m*_s is the largest catch of a far
fake sphere. The fault budget f must satisfy n > 2f + m* + slack at every step. A
requested f that fails at the smallest radii makes the planner scale the radii up, to
`radius_max_m`; if it still fails, planning stops with a message saying what works.
"""

from __future__ import annotations

import math
import secrets
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from launcher.planning.certificate import certify_step, max_fault_budget
from swarmd.codec_fields import MAX_DRONES
from swarmd.core.geometry import FloatArray
from swarmd.crypto import Signer
from swarmd.errors import PlanningError
from swarmd.mission import (
    CLUE_FORMAT,
    MANIFEST_FORMAT,
    TRUTH_FORMAT,
    Clue,
    ClueStep,
    Manifest,
    Origin,
    StepPublic,
    Timing,
    Truth,
    TruthStep,
    validate_manifest,
)

MAX_WAYPOINTS = 1000  # a mission's steps; each is certified, so the bound keeps a plan finite
RADIUS_GROWTH = 1.5  # factor by which the radii grow when a budget does not certify
RADIUS_DRAW_SPREAD = 1.25  # r_s is drawn in [r, 1.25 r] for the current base radius r
LEG_LENGTH_M = (200.0, 600.0)  # random paths: horizontal leg length range
LEG_CLIMB_M = 30.0
DEADLINE_MARGIN_S = 10.0  # slack on top of the computed arrival spread
DEFAULT_ORIGIN = Origin(
    46.5197, 6.6323, 400.0
)  # random 3-D paths: at most this much climb or descent per leg


@dataclass(frozen=True)
class PlanRequest:
    """What the user asks for. `faults=None` means: the largest certified budget."""

    drones: int
    dim: int
    seed: int
    waypoints: int = 5
    path_enu_m: tuple[tuple[float, ...], ...] | None = None
    sigma_m: float = 2.0
    tolerance_m: float | None = None  # default: 3σ, at least 0.05 m
    faults: int | None = None
    radius_min_m: float = 100.0
    radius_max_m: float = 1000.0
    error_ratio: float = 0.5  # error bound E as a fraction of the largest radius
    elevation_max_deg: float = 45.0
    slack: int = 0
    fault_mode: str = "fixed"
    commit_reveal: bool = True
    launch_enu_m: tuple[float, ...] | None = None
    origin: Origin = DEFAULT_ORIGIN
    timing: Timing = field(default_factory=Timing)


@dataclass(frozen=True)
class StepGeometry:
    direction: FloatArray
    radius_m: float
    centre_m: FloatArray
    points_m: FloatArray  # (n, d): drone i's point P_{i,s}, indexed by drone id


@dataclass(frozen=True)
class PlannedMission:
    manifest: Manifest
    clues: tuple[Clue, ...]
    truth: Truth
    authority: Signer


def plan_mission(request: PlanRequest) -> PlannedMission:
    """Draw, certify and sign a mission. Raises PlanningError when it cannot."""
    _check_request(request)
    rng = np.random.default_rng(request.seed)
    waypoints = _waypoints(request, rng)
    layout_rng = np.random.default_rng(rng.integers(2**63))
    directions = [_random_unit(request.dim, rng) for _ in waypoints]
    draws = rng.uniform(1.0, RADIUS_DRAW_SPREAD, size=len(waypoints))
    base = request.radius_min_m
    while True:
        steps, m_stars, error_bound = _certified_steps(
            request, waypoints, directions, draws * base, layout_rng
        )
        budget = max_fault_budget(request.drones, max(m_stars), request.slack)
        wanted = request.faults if request.faults is not None else budget
        if budget >= max(wanted, 0) and budget >= 0:
            break
        if base * RADIUS_GROWTH * RADIUS_DRAW_SPREAD > request.radius_max_m:
            raise PlanningError(_refusal(request, budget, max(m_stars), base))
        base *= RADIUS_GROWTH
    return _assemble(request, waypoints, steps, m_stars, faults=wanted, error_bound=error_bound)


def write_mission(out_dir: Path, planned: PlannedMission) -> None:
    """Write manifest, clues (mode 0600), truth and the authority key: all of it or,
    if a write fails, nothing (`launcher.planning.output`)."""
    from launcher.planning import output  # it imports this module

    output.write_mission(out_dir, planned)


def _certified_steps(
    request: PlanRequest,
    waypoints: list[FloatArray],
    directions: list[FloatArray],
    radii: FloatArray,
    rng: np.random.Generator,
) -> tuple[list[StepGeometry], list[int], float]:
    tolerance = _tolerance(request)
    error_bound = request.error_ratio * float(radii.max())
    steps, m_stars = [], []
    for waypoint, direction, radius in zip(waypoints, directions, radii, strict=True):
        geometry = _step_geometry(request, waypoint, direction, float(radius), rng)
        certificate = certify_step(
            geometry.points_m,
            geometry.centre_m,
            geometry.radius_m,
            direction,
            tolerance_m=tolerance,
            sigma_m=request.sigma_m,
            error_bound_m=error_bound,
            rng=rng,
        )
        steps.append(geometry)
        m_stars.append(certificate.m_star)
    return steps, m_stars, error_bound


def _step_geometry(
    request: PlanRequest,
    waypoint: FloatArray,
    direction: FloatArray,
    radius: float,
    rng: np.random.Generator,
) -> StepGeometry:
    centre = waypoint - radius * direction
    units = spread_units(request.drones, request.dim, request.elevation_max_deg, rng)
    units = units[rng.permutation(request.drones)]
    return StepGeometry(direction, radius, centre, centre + radius * units)


def spread_units(
    count: int, dim: int, elevation_max_deg: float, rng: np.random.Generator
) -> FloatArray:
    """Well-spread unit vectors with a random rotation.

    2-D: evenly spaced on the full circle. 3-D: a Fibonacci lattice over the band of
    elevations within ±elevation_max_deg (never a single ring), rotated about the
    vertical so the band stays level.
    """
    offset = rng.uniform(0.0, 2.0 * math.pi)
    i = np.arange(count) + 0.5
    if dim == 2:
        angle = 2.0 * math.pi * i / count + offset
        return np.stack([np.cos(angle), np.sin(angle)], axis=1)
    z_max = math.sin(math.radians(elevation_max_deg))
    z = z_max * (1.0 - 2.0 * i / count)
    azimuth = math.pi * (1.0 + math.sqrt(5.0)) * i + offset
    ring = np.sqrt(1.0 - z**2)
    return np.stack([ring * np.cos(azimuth), ring * np.sin(azimuth), z], axis=1)


def _assemble(
    request: PlanRequest,
    waypoints: list[FloatArray],
    steps: list[StepGeometry],
    m_stars: list[int],
    *,
    faults: int,
    error_bound: float,
) -> PlannedMission:
    authority = Signer.generate()
    signers = [Signer.generate() for _ in range(request.drones)]
    mission_id = secrets.token_hex(8)
    launch = _launch(request)
    m_star = max(m_stars)
    timing = _timing(request.timing, launch, steps)
    manifest = Manifest(
        format=MANIFEST_FORMAT,
        mission_id=mission_id,
        drones=request.drones,
        dim=request.dim,
        launch_enu_m=_floats(launch),
        origin=request.origin,
        sigma_m=request.sigma_m,
        tolerance_m=_tolerance(request),
        error_bound_m=error_bound,
        m_star=m_star,
        fault_mode="roster" if request.fault_mode == "roster" else "fixed",
        fault_budget=faults,
        threshold=faults + m_star + 1,
        slack=request.slack,
        commit_reveal=request.commit_reveal,
        timing=timing,
        steps=tuple(
            StepPublic(_floats(s.direction), m) for s, m in zip(steps, m_stars, strict=True)
        ),
        drone_keys=tuple(s.public_hex for s in signers),
        authority_key=authority.public_hex,
    ).signed_by(authority)
    validate_manifest(manifest)
    previous = [launch, *waypoints[:-1]]
    clues = tuple(
        Clue(
            format=CLUE_FORMAT,
            mission_id=mission_id,
            drone_id=i,
            private_key=signer.private_hex,
            steps=tuple(
                ClueStep(_floats(s.points_m[i] - q)) for s, q in zip(steps, previous, strict=True)
            ),
            authority_key=authority.public_hex,
        )
        for i, signer in enumerate(signers)
    )
    truth = Truth(
        format=TRUTH_FORMAT,
        mission_id=mission_id,
        waypoints_enu_m=tuple(_floats(q) for q in waypoints),
        steps=tuple(TruthStep(_floats(s.centre_m), s.radius_m) for s in steps),
    )
    return PlannedMission(manifest, clues, truth, authority)


def _timing(timing: Timing, launch: FloatArray, steps: list[StepGeometry]) -> Timing:
    """Size the commit window to the spread of arrival times, and the flight deadline
    to the longest leg, at the swarm's cruise speed: drones that fly further must not
    be left out of the step just for arriving last."""
    previous = np.broadcast_to(launch, steps[0].points_m.shape)
    spread_s, longest_s = 0.0, 0.0
    for step in steps:
        legs_s = np.linalg.norm(step.points_m - previous, axis=1) / timing.cruise_speed_m_s
        spread_s = max(spread_s, float(legs_s.max() - legs_s.min()))
        longest_s = max(longest_s, float(legs_s.max()))
        previous = step.points_m
    commit = max(timing.commit_timeout_s, math.ceil(spread_s + DEADLINE_MARGIN_S))
    fly = max(timing.fly_timeout_s, math.ceil(2 * longest_s + DEADLINE_MARGIN_S))
    return replace(timing, commit_timeout_s=float(commit), fly_timeout_s=float(fly))


def _waypoints(request: PlanRequest, rng: np.random.Generator) -> list[FloatArray]:
    if request.path_enu_m is not None:
        return [np.array(p, dtype=np.float64) for p in request.path_enu_m]
    here = _launch(request)
    path = []
    for _ in range(request.waypoints):
        heading = rng.uniform(0.0, 2.0 * math.pi)
        length = rng.uniform(*LEG_LENGTH_M)
        leg = [length * math.cos(heading), length * math.sin(heading)]
        if request.dim == 3:
            leg.append(rng.uniform(-LEG_CLIMB_M, LEG_CLIMB_M))
        here = here + np.array(leg)
        path.append(here)
    return path


def _launch(request: PlanRequest) -> FloatArray:
    if request.launch_enu_m is not None:
        return np.array(request.launch_enu_m, dtype=np.float64)
    return np.zeros(request.dim)


def _tolerance(request: PlanRequest) -> float:
    if request.tolerance_m is not None:
        return request.tolerance_m
    return max(3.0 * request.sigma_m, 0.05)


def _random_unit(dim: int, rng: np.random.Generator) -> FloatArray:
    vec = rng.normal(size=dim)
    return np.asarray(vec / np.linalg.norm(vec))


def _floats(vec: FloatArray) -> tuple[float, ...]:
    return tuple(float(x) for x in vec)


def _refusal(request: PlanRequest, budget: int, m_star: int, radius: float) -> str:
    need = 2 * (request.faults or 0) + m_star + request.slack + 1
    best = f"the largest certified budget is f = {budget}" if budget >= 0 else "no budget certifies"
    return (
        f"cannot certify {_asked(request.faults)} with {request.drones} drones in {request.dim}-D: "
        f"at radius {radius:.0f} m a far fake sphere catches m* = {m_star} honest points, so "
        f"n > 2f + m* + slack needs at least {need} drones; {best}. Use --faults {max(budget, 0)}, "
        f"add drones, raise --radius-max, lower --sigma, or raise --error-ratio."
    )


def _asked(faults: int | None) -> str:
    return "any fault budget" if faults is None else f"{faults} faults"


def _check_request(request: PlanRequest) -> None:
    problems = []
    if request.dim not in (2, 3):
        problems.append(f"--dim must be 2 or 3, got {request.dim}")
    if not request.dim + 1 <= request.drones <= MAX_DRONES:  # not one array sized first
        problems.append(f"--drones must be in [d + 1, {MAX_DRONES}] (the roster's format cap)")
    if not 1 <= request.waypoints <= MAX_WAYPOINTS:
        problems.append(f"--waypoints (or the --path length) must be in [1, {MAX_WAYPOINTS}]")
    if request.path_enu_m is not None and any(len(p) != request.dim for p in request.path_enu_m):
        problems.append(f"every path point must have {request.dim} coordinates")
    if not 0 < request.radius_min_m <= request.radius_max_m < math.inf:  # NaN too
        problems.append("radius limits must satisfy 0 < --radius-min <= --radius-max < inf")
    tolerance = request.tolerance_m
    if not 0 <= request.sigma_m < math.inf or not (tolerance is None or 0 < tolerance < math.inf):
        problems.append("--sigma must be finite and >= 0, and --tolerance finite and > 0")
    if request.seed < 0:
        problems.append(f"--seed must be >= 0, got {request.seed}")
    origin = request.origin
    if not (-90 <= origin.lat_deg <= 90 and -180 <= origin.lon_deg <= 180):
        problems.append("--origin must be a latitude in [-90, 90] and a longitude in [-180, 180]")
    if request.faults is not None and request.faults < 0:
        problems.append("--faults must be >= 0 or 'auto'")
    if not 0 < request.error_ratio <= 10 or not 0 < request.elevation_max_deg <= 90:
        problems.append("--error-ratio must be in (0, 10] and --elevation-max in (0, 90]")
    if request.slack < 0:
        problems.append("--slack must be >= 0")
    if problems:
        raise PlanningError("; ".join(problems))


__all__ = ["PlanRequest", "PlannedMission", "plan_mission", "spread_units", "write_mission"]
