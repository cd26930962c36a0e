"""Saving a finished mission's results: the summary first, the plot last.

`summary.json` is what a mission found, so it is written before anything optional.
The plot comes last: if it cannot be written (a full disk, a read-only volume), the
summary already on disk stays, says `"plot": null`, and one warning line says why,
while the command still exits as the mission did. If the summary itself cannot be
written, `ResultsNotSavedError` (one line, exit 1: the run has nothing to show) is raised.
Every file goes through `swarmd.config.write_bytes_atomic`, so a reader never sees a
half-written one, and a failed write leaves the previous file or none.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from swarmd.config import write_json_atomic
from swarmd.errors import SwarmError

EXIT_NOT_SAVED = 1


class ResultsNotSavedError(SwarmError):
    """summary.json (or another result the mission must keep) could not be written."""

    exit_code = EXIT_NOT_SAVED  # not bad input: the run went, its record did not


def save_results(
    results: Path,
    summary: dict[str, Any],
    render_plot: Callable[[Path], Path],
    *,
    data: Mapping[str, object] | None = None,
    warn: Callable[[str], None] | None = None,
    command: str = "swarm",
) -> Path | None:
    """Write `summary` (with its `plot` entry), then each of `data` (name -> JSON), then
    the plot; the plot's path, or None if it could not be written (module docstring)."""
    picture = results / "mission.png"
    summary["plot"] = str(picture)
    _write(results / "summary.json", summary)
    for name, document in (data or {}).items():
        _write(results / name, document)
    try:
        return render_plot(picture)
    except OSError as err:
        summary["plot"] = None
        (warn or _stderr)(f"{command}: warning: no plot: {picture}: {_reason(err)}")
    # The summary written above stands if this fails too; only its plot path is stale.
    with contextlib.suppress(OSError):
        write_json_atomic(results / "summary.json", summary)  # now saying "plot": null
    return None


def _write(path: Path, document: object) -> None:
    try:
        write_json_atomic(path, document)
    except OSError as err:
        raise ResultsNotSavedError(f"cannot write {path}: {_reason(err)}") from None


def _reason(err: OSError) -> str:
    return err.strerror or type(err).__name__


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


__all__ = ["EXIT_NOT_SAVED", "ResultsNotSavedError", "save_results"]
