"""The mission files: public manifest, secret clues, evaluation-only truth.

`swarm plan` writes them; drones and the simulator read them through this module
only, so there is one definition of each format. Loading is strict (unknown or
missing keys, wrong types and inconsistent values are `MissionError`s that name the
problem) and the manifest's authority signature is checked on load.

The authority is pinned by the clue. A manifest carries its own `authority_key`, so
its signature alone proves only that *someone* signed it: an attacker who edits a
manifest can re-sign it with a fresh key. Each clue is therefore provisioned by the
planner with the mission authority's public key, and `load_clue` refuses a manifest
that this key did not sign. The key, not the manifest's digest, is what is pinned:
the same key signs the launcher's emitter authorisations (`swarmd.rfenv`), which the
drone must check too, and a digest would pin only the one file.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Literal, TypeVar

from swarmd.config import from_mapping, load_file, to_mapping
from swarmd.core.params import ProtocolParams, ProtocolTiming
from swarmd.crypto import Signer, Verifier
from swarmd.errors import ConfigError, MissionError

MANIFEST_FORMAT = "geoswarm.manifest/1"
CLUE_FORMAT = "geoswarm.clue/2"  # /1 had no authority_key
OLD_CLUE_FORMATS = ("geoswarm.clue/1",)
TRUTH_FORMAT = "geoswarm.truth/1"

T = TypeVar("T")


@dataclass(frozen=True)
class Origin:
    """The WGS-84 point that ENU (0, 0, 0) stands for."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class Timing(ProtocolTiming):
    """The manifest's `timing`: the protocol's deadlines and tolerances (their fields
    and defaults are `swarmd.core.params.ProtocolTiming`'s), and the planner's speed."""

    cruise_speed_m_s: float = 15.0  # the speed the planner sized the deadlines for


@dataclass(frozen=True)
class StepPublic:
    """What every drone knows about step s: the public direction v_s and its m*."""

    direction: tuple[float, ...]
    m_star: int


@dataclass(frozen=True)
class Manifest:
    """The public mission description, signed by the mission authority."""

    format: str
    mission_id: str
    drones: int
    dim: int
    launch_enu_m: tuple[float, ...]
    origin: Origin
    sigma_m: float
    tolerance_m: float
    error_bound_m: float
    m_star: int
    fault_mode: Literal["fixed", "roster"]
    fault_budget: int
    threshold: int
    slack: int
    commit_reveal: bool
    timing: Timing
    steps: tuple[StepPublic, ...]
    drone_keys: tuple[str, ...]
    authority_key: str
    signature: str = ""

    @property
    def waypoints(self) -> int:
        return len(self.steps)

    def signed_bytes(self) -> bytes:
        """The canonical bytes the authority signs: everything but the signature."""
        body = to_mapping(replace(self, signature=""))
        del body["signature"]
        return json.dumps(body, sort_keys=True, separators=(",", ":")).encode()

    def signed_by(self, authority: Signer) -> Manifest:
        unsigned = replace(self, authority_key=authority.public_hex, signature="")
        return replace(unsigned, signature=authority.sign(unsigned.signed_bytes()).hex())

    def threshold_for(self, live_members: int, step: int) -> int:
        """T_s = f_s + m*_s + 1: support a decision needs at step `step`."""
        return protocol_params(self).threshold_at(step, live_members)


@dataclass(frozen=True)
class ClueStep:
    """Drone i's secret for step s: its offset from Q_{s-1} to its point P_{i,s}."""

    offset_enu_m: tuple[float, ...]


@dataclass(frozen=True)
class Clue:
    """One drone's secrets: its identity, its signing key, its offsets, and the mission
    authority's public key it was provisioned with (the pin; see the module doc)."""

    format: str
    mission_id: str
    drone_id: int
    private_key: str
    steps: tuple[ClueStep, ...]
    authority_key: str = ""  # hex Ed25519; "" only in a clue of an older format


@dataclass(frozen=True)
class TruthStep:
    centre_enu_m: tuple[float, ...]
    radius_m: float


@dataclass(frozen=True)
class Truth:
    """Evaluation only: the true waypoints and spheres. No drone process reads this."""

    format: str
    mission_id: str
    waypoints_enu_m: tuple[tuple[float, ...], ...]
    steps: tuple[TruthStep, ...]


def protocol_params(m: Manifest) -> ProtocolParams:
    """What the pure protocol core needs from the manifest."""
    timing = {f.name: getattr(m.timing, f.name) for f in fields(ProtocolTiming)}
    return ProtocolParams(
        mission_id=m.mission_id,
        drones=m.drones,
        dim=m.dim,
        launch_enu_m=m.launch_enu_m,
        directions=tuple(s.direction for s in m.steps),
        m_stars=tuple(s.m_star for s in m.steps),
        tolerance_m=m.tolerance_m,
        error_bound_m=m.error_bound_m,
        fault_mode=m.fault_mode,
        fault_budget=m.fault_budget,
        slack=m.slack,
        commit_reveal=m.commit_reveal,
        **timing,
    )


def load_manifest(path: Path) -> Manifest:
    """Load, validate and verify a manifest."""
    manifest = _load(Manifest, path)
    validate_manifest(manifest)
    if not Verifier.from_hex(manifest.authority_key).verify(
        _signature_bytes(manifest.signature), manifest.signed_bytes()
    ):
        raise MissionError(f"{path}: authority signature does not verify")
    return manifest


def load_clue(path: Path, manifest: Manifest) -> Clue:
    """Load a clue and check it belongs to `manifest` (mission, id, key, shapes) and
    that `manifest` is signed by the authority the clue pins."""
    clue = _load(Clue, path)
    _check(
        clue.format not in OLD_CLUE_FORMATS
        and (clue.format != CLUE_FORMAT or bool(clue.authority_key)),
        f"{path}: this clue pins no mission authority (planned by an older geoswarm);"
        " re-plan the mission with `swarm plan`",
    )
    _check(clue.format == CLUE_FORMAT, f"{path}: format must be {CLUE_FORMAT!r}")
    _check(clue.mission_id == manifest.mission_id, f"{path}: clue is for another mission")
    check_authority(manifest, clue.authority_key, str(path))
    _check(0 <= clue.drone_id < manifest.drones, f"{path}: drone_id {clue.drone_id} not in roster")
    _check(len(clue.steps) == manifest.waypoints, f"{path}: expected {manifest.waypoints} steps")
    for s, step in enumerate(clue.steps):
        _check_vector(step.offset_enu_m, manifest.dim, f"{path}: steps[{s}].offset_enu_m")
    signer = Signer.from_hex(clue.private_key)
    _check(
        signer.public_hex == manifest.drone_keys[clue.drone_id],
        f"{path}: private key does not match drone {clue.drone_id}'s public key",
    )
    return clue


def check_authority(manifest: Manifest, authority_key: str, where: str) -> None:
    """MissionError unless `manifest` is signed by `authority_key` (the pinned key)."""
    try:
        pinned = Verifier.from_hex(authority_key)
    except MissionError as err:
        raise MissionError(f"{where}: authority_key: {err}") from None
    signed = manifest.authority_key == authority_key and pinned.verify(
        _signature_bytes(manifest.signature), manifest.signed_bytes()
    )
    _check(
        signed,
        f"{where}: the manifest is not signed by the mission authority this drone was"
        " provisioned with (edited or replaced manifest?); refusing it",
    )


def load_truth(path: Path, manifest: Manifest) -> Truth:
    truth = _load(Truth, path)
    _check(truth.format == TRUTH_FORMAT, f"{path}: format must be {TRUTH_FORMAT!r}")
    _check(truth.mission_id == manifest.mission_id, f"{path}: truth is for another mission")
    _check(len(truth.waypoints_enu_m) == manifest.waypoints, f"{path}: wrong number of waypoints")
    _check(len(truth.steps) == manifest.waypoints, f"{path}: expected {manifest.waypoints} steps")
    for s, (q, step) in enumerate(zip(truth.waypoints_enu_m, truth.steps, strict=True)):
        _check_vector(q, manifest.dim, f"{path}: waypoints_enu_m[{s}]")
        _check_vector(step.centre_enu_m, manifest.dim, f"{path}: steps[{s}].centre_enu_m")
        _check(step.radius_m >= 0, f"{path}: steps[{s}].radius_m must be non-negative")
    return truth


def validate_manifest(m: Manifest) -> None:
    """Raise MissionError unless the manifest is internally consistent."""
    _check(m.format == MANIFEST_FORMAT, f"format must be {MANIFEST_FORMAT!r}, got {m.format!r}")
    _check(m.dim in (2, 3), f"dim must be 2 or 3, got {m.dim}")
    _check(m.drones >= m.dim + 1, f"drones must be at least dim + 1 = {m.dim + 1}")
    _check(len(m.drone_keys) == m.drones, "drone_keys must list one key per drone")
    _check(len(m.steps) >= 1, "a mission needs at least one step")
    _check_vector(m.launch_enu_m, m.dim, "launch_enu_m")
    for name in ("sigma_m", "tolerance_m", "error_bound_m"):
        _check(getattr(m, name) >= 0, f"{name} must be non-negative")
    _check(m.tolerance_m > 0, "tolerance_m must be positive")
    _check(m.fault_budget >= 0 and m.slack >= 0, "fault_budget and slack must be non-negative")
    _check(m.threshold == m.fault_budget + m.m_star + 1, "threshold must be fault_budget+m_star+1")
    _check_timing(m.timing)
    for s, step in enumerate(m.steps):
        _check_vector(step.direction, m.dim, f"steps[{s}].direction")
        norm = math.sqrt(sum(x * x for x in step.direction))
        _check(abs(norm - 1.0) < 1e-6, f"steps[{s}].direction must be a unit vector")
        _check(m.dim <= step.m_star <= m.m_star, f"steps[{s}].m_star must be in [dim, m_star]")


def _check_timing(t: Timing) -> None:
    """Deadlines and tolerances a drone can run on: a zero deadline would make its core
    fire transitions without end at one instant, a NaN one never."""
    for f in fields(t):
        value = getattr(t, f.name)
        if f.name in ("max_retries", "strike_limit"):
            low = 0 if f.name == "max_retries" else 1
            _check(value >= low, f"timing.{f.name} must be at least {low}, got {value}")
        elif f.name in ("reveal_delay_s", "retry_hold_s"):
            _check(0 <= value < math.inf, f"timing.{f.name} must be finite and >= 0, got {value}")
        else:
            _check(0 < value < math.inf, f"timing.{f.name} must be finite and > 0, got {value}")


def _load(cls: type[T], path: Path) -> T:
    try:
        return load_file(cls, path)
    except ConfigError as err:
        raise MissionError(str(err)) from err


def _signature_bytes(text: str) -> bytes:
    try:
        return bytes.fromhex(text)
    except ValueError as err:
        raise MissionError("manifest signature is not hex") from err


def _check_vector(vec: tuple[float, ...], dim: int, what: str) -> None:
    _check(len(vec) == dim, f"{what} must have {dim} components, got {len(vec)}")


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise MissionError(message)


__all__ = [
    "CLUE_FORMAT",
    "MANIFEST_FORMAT",
    "OLD_CLUE_FORMATS",
    "TRUTH_FORMAT",
    "Clue",
    "ClueStep",
    "Manifest",
    "Origin",
    "StepPublic",
    "Timing",
    "Truth",
    "TruthStep",
    "check_authority",
    "from_mapping",
    "load_clue",
    "load_manifest",
    "load_truth",
    "protocol_params",
    "validate_manifest",
]
