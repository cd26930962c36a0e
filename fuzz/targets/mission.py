"""The mission loaders (`swarmd.mission`): manifest, clue and truth files.

An input is a file: its first byte picks the suffix the loader sees ('j': .json,
't': .toml, anything else .json) and the rest is the file. For the manifest, a first
byte 's' means "parse the rest as JSON, build a Manifest from it and sign that with
the mission authority", so that mutations get past the signature to the checks after
it (a planner bug, or a stolen authority key). What loads is then put through what a
drone does with it at start-up (`swarmd.daemon.Daemon`): its protocol parameters, a
`Node` started at the launch point, its `Decoder` and its pairwise MAC keys.

The only errors allowed are `SwarmError`s (`MissionError`, `ConfigError`). The truth
harness also holds `load_truth` to the module's promise that loading is strict: a
loaded truth has one waypoint and one sphere per step, each of the mission's
dimension, with a finite non-negative radius.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fuzz.common import (
    PARSED,
    FuzzMission,
    Harness,
    Scratch,
    expect,
    plan_fixed_mission,
    split_suffix,
)
from swarmd.codec import Decoder
from swarmd.config import from_mapping, to_mapping
from swarmd.core.node import Node
from swarmd.crypto import PairwiseMacs, Signer
from swarmd.errors import SwarmError
from swarmd.mission import (
    Clue,
    Manifest,
    Truth,
    load_clue,
    load_manifest,
    load_truth,
    protocol_params,
)

SIGN = ord("s")


class _Mission:
    def __init__(self, mission: FuzzMission) -> None:
        self.mission = mission
        self.scratch = Scratch("mission")

    def manifest(self, data: bytes) -> str:
        try:
            if data[:1] == bytes([SIGN]):
                path = self._signed(data[1:])
            else:
                suffix, text = split_suffix(data)
                path = self.scratch.write(text, suffix)
            manifest = load_manifest(path)
            _start(manifest, self.mission.signers[0], me=0)
        except SwarmError as err:
            return type(err).__name__
        return PARSED

    def clue(self, data: bytes) -> str:
        suffix, text = split_suffix(data)
        manifest = self.mission.manifest
        try:
            clue = load_clue(self.scratch.write(text, suffix), manifest)
            Signer.from_hex(clue.private_key)
            _start(manifest, None, me=clue.drone_id, clue=clue)
        except SwarmError as err:
            return type(err).__name__
        return PARSED

    def truth(self, data: bytes) -> str:
        suffix, text = split_suffix(data)
        manifest = self.mission.manifest
        try:
            truth = load_truth(self.scratch.write(text, suffix), manifest)
        except SwarmError as err:
            return type(err).__name__
        _check_truth(truth, manifest)
        return PARSED

    def _signed(self, text: bytes) -> Path:
        try:
            data = json.loads(text)
        except (ValueError, RecursionError):
            data = None  # not JSON: from_mapping refuses it below, as load_file would
        manifest = from_mapping(Manifest, data).signed_by(self.mission.authority)
        body = json.dumps(to_mapping(manifest)).encode()
        return self.scratch.write(body, ".json")


def _start(manifest: Manifest, signer: Signer | None, *, me: int, clue: Clue | None = None) -> None:
    """What `Daemon.__init__` and its first turn make of a loaded mission (its MAC keys
    only with a `signer`: for a clue they depend on the fixed manifest alone)."""
    if clue is None:
        offsets = tuple((0.0,) * manifest.dim for _ in manifest.steps)
    else:
        offsets = tuple(step.offset_enu_m for step in clue.steps)
    rng = np.random.default_rng(0)
    node = Node(protocol_params(manifest), me, offsets, rng)  # type: ignore[arg-type]
    node.start(0.0)
    Decoder.from_manifest(manifest)
    if signer is not None:
        PairwiseMacs(signer, manifest.drone_keys, me, manifest.mission_id)


def _check_truth(truth: Truth, manifest: Manifest) -> None:
    dim, steps = manifest.dim, manifest.waypoints
    expect(len(truth.waypoints_enu_m) == steps, "a truth has one waypoint per step")
    expect(len(truth.steps) == steps, "a truth has one sphere per step")
    for q in truth.waypoints_enu_m:
        expect(len(q) == dim, f"a truth waypoint has {dim} components, not {len(q)}")
    for s in truth.steps:
        expect(len(s.centre_enu_m) == dim, f"a truth centre has {dim} components")
        expect(0 <= s.radius_m < float("inf"), "a truth radius is finite and >= 0")


def seeds(mission: FuzzMission, target: str) -> tuple[bytes, ...]:
    name = {"manifest": "manifest.json", "truth": "truth.json", "clue": "clues/drone-1.json"}
    text = mission.text(name[target])
    out = [b"j" + text, b"t" + _toml(json.loads(text))]
    if target == "manifest":
        out.append(bytes([SIGN]) + text)
    return tuple(out)


def _toml(data: object, table: str = "") -> bytes:
    """A TOML rendering of a loaded JSON file (the loaders take both)."""
    lines: list[str] = []
    nested: list[tuple[str, object]] = []
    assert isinstance(data, dict)
    for key, value in data.items():
        if isinstance(value, dict) or (
            isinstance(value, list) and value and all(isinstance(v, dict) for v in value)
        ):
            nested.append((key, value))
        else:
            lines.append(f"{key} = {json.dumps(value)}")
    out = "\n".join(lines) + "\n"
    for key, value in nested:
        name = f"{table}.{key}" if table else key
        if isinstance(value, dict):
            out += f"\n[{name}]\n" + _toml(value, name).decode()
        else:
            for item in value:  # type: ignore[attr-defined]
                out += f"\n[[{name}]]\n" + _toml(item, name).decode()
    return out.encode()


def build(workdir: Path, target: str = "manifest") -> Harness:
    mission = plan_fixed_mission(workdir / "mission")
    harness = _Mission(mission)
    one_input = {"manifest": harness.manifest, "clue": harness.clue, "truth": harness.truth}
    return Harness(one_input[target], seeds(mission, target))
