"""What the harnesses share: a fixed small mission, scratch files, the harness shape.

The mission is planned by the real planner, then given fixed keys and a fixed id, so
that an input found in one run (a frame with valid tags, say) still means the same
thing in the next: findings replay.
"""

from __future__ import annotations

import functools
import hashlib
import tempfile
import typing
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import swarmd.config
from swarmd.crypto import Signer
from swarmd.mission import Clue, Manifest, Truth, load_clue, load_manifest, load_truth

# Every loader builds its dataclass tree with `swarmd.config.from_mapping`, which asks
# `typing.get_type_hints` for each class on every call: a third of a loader's time. The
# classes never change, so the harnesses' process remembers the answers.
swarmd.config.get_type_hints = functools.cache(typing.get_type_hints)  # type: ignore[attr-defined,assignment]

MISSION_ID = "fuzz-mission"
DRONES = 5
WAYPOINTS = 2

# `one_input` returns what became of the input: "parsed", or the documented
# rejection's name. The runner ignores it; the tests use it to check that every
# seed parses (so the harness really reaches the parser's accepting paths).
OneInput = Callable[[bytes], str]
PARSED = "parsed"


@dataclass(frozen=True)
class Harness:
    """One fuzz target: the function libFuzzer calls and the inputs that seed it."""

    one_input: OneInput
    seeds: tuple[bytes, ...]


@dataclass(frozen=True)
class FuzzMission:
    """The mission every harness fuzzes against, as files and as loaded objects."""

    directory: Path
    manifest: Manifest
    clues: tuple[Clue, ...]
    truth: Truth
    authority: Signer

    @property
    def signers(self) -> tuple[Signer, ...]:
        return tuple(Signer.from_hex(c.private_key) for c in self.clues)

    def text(self, name: str) -> bytes:
        return (self.directory / name).read_bytes()


def fixed_signer(name: str) -> Signer:
    """A key that is the same in every run (and useless anywhere else)."""
    return Signer.from_hex(hashlib.sha256(f"geoswarm-fuzz/{name}".encode()).hexdigest())


def plan_fixed_mission(directory: Path, *, dim: int = 3) -> FuzzMission:
    """Plan a small mission into `directory` with fixed keys and id, and load it back."""
    from launcher.planning.plan import PlannedMission, PlanRequest, plan_mission, write_mission

    planned = plan_mission(PlanRequest(drones=DRONES, dim=dim, waypoints=WAYPOINTS, seed=19))
    authority = fixed_signer("authority")
    signers = [fixed_signer(f"drone-{i}") for i in range(DRONES)]
    manifest = replace(
        planned.manifest, mission_id=MISSION_ID, drone_keys=tuple(s.public_hex for s in signers)
    ).signed_by(authority)
    clues = tuple(
        replace(
            c,
            mission_id=MISSION_ID,
            private_key=signers[c.drone_id].private_hex,
            authority_key=authority.public_hex,  # the pin: this authority signs the manifest
        )
        for c in planned.clues
    )
    truth = replace(planned.truth, mission_id=MISSION_ID)
    write_mission(directory, PlannedMission(manifest, clues, truth, authority))
    loaded = load_manifest(directory / "manifest.json")
    return FuzzMission(
        directory,
        loaded,
        tuple(load_clue(directory / "clues" / f"drone-{i}.json", loaded) for i in range(DRONES)),
        load_truth(directory / "truth.json", loaded),
        authority,
    )


class Scratch:
    """One reusable file per suffix for loaders that take a path (in RAM if possible)."""

    def __init__(self, name: str) -> None:
        shm = Path("/dev/shm")
        base = shm if shm.is_dir() else None
        self.directory = Path(tempfile.mkdtemp(prefix=f"geoswarm-fuzz-{name}-", dir=base))

    def write(self, data: bytes, suffix: str) -> Path:
        path = self.directory / f"input{suffix}"
        path.write_bytes(data)
        return path


# File inputs: the first byte picks the format the loader is told the file has
# (by its suffix), the rest is the file.
SUFFIXES = {ord("j"): ".json", ord("t"): ".toml"}


def split_suffix(data: bytes) -> tuple[str, bytes]:
    """The suffix an input names and the file's bytes (JSON unless it starts with 't')."""
    if not data:
        return ".json", b""
    return SUFFIXES.get(data[0], ".json"), data[1:]


class ContractBrokenError(AssertionError):
    """A parsed value breaks a promise its loader documents: a finding, like a crash."""


def expect(ok: bool, promise: str) -> None:
    """Raise ContractBrokenError(promise) unless `ok` (an assert that -O cannot remove)."""
    if not ok:
        raise ContractBrokenError(promise)
