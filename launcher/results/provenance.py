"""What a benchmark's JSON records about where its figures came from.

One place for it, so that every script in `benchmarks/` names the commit it measured,
the files that differed from it, and the machine, in the same shape.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
MEASURED_CODE = ("swarmd", "launcher", "adversary")


def code_state() -> dict[str, Any]:
    """The commit measured, and which files of the measured packages differed from it
    (None for the commit outside a git checkout)."""

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", *args], cwd=ROOT, capture_output=True, text=True, check=True
            )
        except (OSError, subprocess.CalledProcessError):
            return None
        return done.stdout.strip()

    dirty = git("status", "--porcelain", "--", *MEASURED_CODE)
    return {"commit": git("rev-parse", "HEAD"), "uncommitted": dirty.splitlines() if dirty else []}


def machine(*packages: str) -> dict[str, Any]:
    """The interpreter, CPUs, memory, kernel and CPU model, the versions of `packages`,
    and the date (UTC)."""
    info: dict[str, Any] = {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "cpu_model": _cpu_model(),
        "memory_gib": _memory_gib(),
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M"),
    }
    for name in packages:
        try:
            info[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            info[name] = None
    return info


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def _memory_gib() -> float | None:
    try:
        kib = int(Path("/proc/meminfo").read_text().split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return round(kib / 2**20, 1)
