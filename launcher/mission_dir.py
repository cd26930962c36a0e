"""A planned mission directory, checked whole before anything flies.

Every front end that flies a mission (`swarm run`, with or without `--containers` or an
autopilot, `swarm sim`, `swarm deploy compose`) loads it through `load_mission_dir`,
which reads and checks every file before a single process starts:

- `manifest.json` parses, is consistent and verifies (`swarmd.mission.load_manifest`);
- every `clues/drone-<i>.json` for i in the roster is readable, parses, belongs to
  this mission and this manifest (`swarmd.mission.load_clue`) and names drone i:
  a clue copied over another drone's file would otherwise fly as that other drone
  (two processes signing as one id: the honest one is excluded for equivocation,
  and the slot's own drone never flies);
- `truth.json` parses and belongs to this mission.

Each failure is one `MissionError` naming the file, so the command exits 2 before
the start. `check_writable` likewise proves, before the start, that a results
directory can be written: a run must not fly and then lose what it found.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from swarmd.errors import ConfigError, MissionError
from swarmd.mission import Clue, Manifest, Truth, load_clue, load_manifest, load_truth


@dataclass(frozen=True)
class MissionDir:
    """A mission directory whose every file was read and checked."""

    path: Path
    manifest: Manifest
    clues: tuple[Clue, ...]  # clues[i] is drone i's
    truth: Truth


def clue_path(directory: Path, drone: int) -> Path:
    return directory / "clues" / f"drone-{drone}.json"


def load_mission_dir(directory: Path) -> MissionDir:
    """Load and check `directory` (module docstring); MissionError names the bad file."""
    if not (directory / "manifest.json").is_file():
        raise MissionError(f"{directory}: no manifest.json (run `swarm plan --out {directory}`)")
    manifest = load_manifest(directory / "manifest.json")
    clues = tuple(load_drone_clue(directory, manifest, i) for i in range(manifest.drones))
    truth = load_truth(directory / "truth.json", manifest)
    return MissionDir(directory, manifest, clues, truth)


def load_drone_clue(directory: Path, manifest: Manifest, drone: int) -> Clue:
    """Drone `drone`'s clue: every `load_clue` check, and that it is drone `drone`'s."""
    path = clue_path(directory, drone)
    if not path.is_file():
        raise MissionError(f"{path}: missing (drone {drone} has no clue)")
    clue = load_clue(path, manifest)
    if clue.drone_id != drone:
        raise MissionError(
            f"{path}: holds drone {clue.drone_id}'s clue, not drone {drone}'s "
            "(a copied or swapped clue file)"
        )
    return clue


def check_writable(directory: Path, what: str) -> None:
    """Create `directory` if need be and prove a file can be written in it, or raise
    ConfigError naming it. (Root ignores mode bits, so the probe writes for real.)"""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-probe.", dir=directory)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise ConfigError(f"{what} {directory}: cannot write there ({reason})") from None


__all__ = ["MissionDir", "check_writable", "clue_path", "load_drone_clue", "load_mission_dir"]
