"""The rows' shape and the ways they damage a copy of a planned mission."""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

DRONES = 7
Damage = Callable[[Path, Path], None]  # (mission dir, scratch dir) -> None
OTHER: list[Path] = []  # another mission of the same shape, for the foreign-file rows


@dataclass(frozen=True)
class Case:
    name: str
    program: str
    argv: tuple[str, ...]  # "{m}": the mission copy, "{t}": the scratch directory
    says: str  # a regular expression the error line must match
    damage: Damage | None = None
    code: int = 2


# ---------------------------------------------------------------- ways to damage files


def truncate(rel: str) -> Damage:
    def damage(m: Path, t: Path) -> None:
        path = m / rel
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])

    return damage


def garbage(rel: str, data: bytes = b"\x00\xffnot json at all") -> Damage:
    def damage(m: Path, t: Path) -> None:
        (m / rel).write_bytes(data)

    return damage


def remove(rel: str) -> Damage:
    def damage(m: Path, t: Path) -> None:
        (m / rel).unlink()

    return damage


def directory_in_place_of(rel: str) -> Damage:
    """An unreadable file: root reads past mode bits, so make it a directory."""

    def damage(m: Path, t: Path) -> None:
        (m / rel).unlink()
        (m / rel).mkdir()

    return damage


def copy(src: str, dst: str) -> Damage:
    def damage(m: Path, t: Path) -> None:
        shutil.copy(m / src, m / dst)

    return damage


def edit_json(rel: str, change: Callable[[dict[str, object]], None]) -> Damage:
    def damage(m: Path, t: Path) -> None:
        data = json.loads((m / rel).read_text())
        change(data)
        (m / rel).write_text(json.dumps(data))

    return damage


def side_file(name: str, content: object) -> Damage:
    """Write scratch file `name`: JSON of `content`, or `content` itself if bytes."""

    def damage(m: Path, t: Path) -> None:
        data = content if isinstance(content, bytes) else json.dumps(content).encode()
        (t / name).write_bytes(data)

    return damage


def other_mission(rel: str) -> Damage:
    """`rel` taken from another mission of the same shape."""

    def damage(m: Path, t: Path) -> None:
        shutil.copy(OTHER[0] / rel, m / rel)

    return damage


def results_is_a_file(m: Path, t: Path) -> None:
    (m / "results").write_text("not a directory")


def chmod_key(mode: int) -> Damage:
    def damage(m: Path, t: Path) -> None:
        os.chmod(m / "tls" / "drone-0.key", mode)

    return damage


def foreign_certificate(m: Path, t: Path) -> None:
    for suffix in (".pem", ".key"):
        shutil.copy(OTHER[0] / "tls" / f"drone-0{suffix}", m / "tls" / f"drone-0{suffix}")


def expired_certificate(m: Path, t: Path) -> None:
    import datetime

    from launcher.deploy import pki

    mission_id = json.loads((m / "manifest.json").read_text())["mission_id"]
    shutil.rmtree(m / "tls")
    long_ago = datetime.datetime.now(datetime.UTC) - datetime.timedelta(days=400)
    pki.issue(m / "tls", mission_id, ["drone-0"], validity_days=30, now=long_ago)


def mission_file(rel: str) -> list[tuple[str, Damage, str]]:
    """The damages every mission file must survive, with what the error must say."""
    name = re.escape(rel.rsplit("/", 1)[-1])
    return [
        ("missing", remove(rel), name),
        ("truncated", truncate(rel), name),
        ("garbage", garbage(rel), name),
        ("empty", garbage(rel, b""), name),
        ("not an object", garbage(rel, b"[1, 2]"), name),
        ("unreadable", directory_in_place_of(rel), name),
    ]


# Argument prefixes the rows share ("{m}": the mission copy, "{t}": scratch).
SWARMD = ("--manifest", "{m}/manifest.json", "--clue", "{m}/clues/drone-0.json")
ZOMBIE = ("zombie", "--strategy", "random", *SWARMD)
EMITTER = ("emitter", "--manifest", "{m}/manifest.json", "--kind", "jam", "--id", "j1")
EMIT_AT = (*EMITTER, "--pos=10,10", "--range", "50")
OUTSIDER = ("outsider", "flood", "--manifest", "{m}/manifest.json")
PLAN = ("plan", "--out", "{t}/new", "--drones", "7", "--dim", "2")
