"""Writing a planned mission directory: all of it, or nothing.

A mission directory holds secrets (the clues, mode 0600, and the authority key), so a
half-written one is worse than none: `swarm plan` on a full disk used to leave the
clue files behind with no manifest. `write_mission` therefore stages the whole
mission in a fresh directory inside `out_dir` (same filesystem, mode 0700), each file
written atomically, and only once every byte is on disk moves the pieces into place
by rename (which needs no new space): the clues directory (and a tls/ the caller
staged, `swarm plan --tls`) first, the manifest last, whose presence marks a complete
mission. If anything fails before the moves, the
staging directory is removed and `out_dir` is as it was (an older mission kept under
`--force` included). The stage lives inside `out_dir`, not beside it, so that `out_dir`
may be a mount point or a volume.

`check_out_dir` refuses, before any planning work, an `--out` that is a file, that
already holds a mission (without `force`), or that cannot be written.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from launcher.mission_dir import check_writable
from launcher.planning.plan import PlannedMission
from swarmd.config import to_mapping, write_json_atomic
from swarmd.errors import ConfigError

SECRET_MODE = 0o600
CLUES_DIR_MODE = 0o755  # as before: each clue file itself is 0600
STAGE_PREFIX = ".plan-"


class MissionNotWrittenError(ConfigError):
    """The mission directory could not be written; nothing of it was left behind."""


def check_out_dir(out_dir: Path, *, force: bool) -> None:
    """ConfigError unless `out_dir` can receive a new mission (module docstring)."""
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out {out_dir}: exists and is not a directory")
    if (out_dir / "manifest.json").exists() and not force:
        raise ConfigError(f"{out_dir} already holds a mission; pass --force to overwrite it")
    check_writable(out_dir, "--out")


def write_mission(
    out_dir: Path, planned: PlannedMission, *, extra: Callable[[Path], None] | None = None
) -> None:
    """Write manifest, clues (0600), truth and the authority key (0600), all or none.
    `extra(stage)` may add directories of its own to the stage (the mission's PKI,
    tls/), which then replace their namesakes in `out_dir` with the rest."""
    out_dir.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=STAGE_PREFIX, dir=out_dir))
    try:
        _write_all(stage, planned)
        if extra is not None:
            extra(stage)
        _move_into_place(stage, out_dir)
    except OSError as err:
        raise MissionNotWrittenError(
            f"cannot write the mission to {out_dir}: {err.strerror or err}; nothing was left"
        ) from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _write_all(stage: Path, planned: PlannedMission) -> None:
    write_json_atomic(stage / "manifest.json", to_mapping(planned.manifest))
    write_json_atomic(stage / "truth.json", to_mapping(planned.truth))
    authority = {"format": "geoswarm.authority/1", "private_key": planned.authority.private_hex}
    write_json_atomic(stage / "authority.json", authority, mode=SECRET_MODE)
    clues = stage / "clues"
    clues.mkdir()
    for clue in planned.clues:
        path = clues / f"drone-{clue.drone_id}.json"
        write_json_atomic(path, to_mapping(clue), mode=SECRET_MODE)
    clues.chmod(CLUES_DIR_MODE)


def _move_into_place(stage: Path, out_dir: Path) -> None:
    """Renames only. An older mission's manifest goes first, so that the directory
    never looks complete while its clues and manifest disagree."""
    (out_dir / "manifest.json").unlink(missing_ok=True)
    files = ("truth.json", "authority.json", "manifest.json")
    for new in sorted(p for p in stage.iterdir() if p.name not in files):
        old = out_dir / new.name
        if old.is_dir() and not old.is_symlink():
            old.rename(stage / f"old-{new.name}")  # removed with the stage
        elif old.exists() or old.is_symlink():
            old.unlink()
        new.rename(old)
    for name in files:
        (stage / name).replace(out_dir / name)


__all__ = ["MissionNotWrittenError", "check_out_dir", "write_mission"]
