"""Saving results: the summary before the plot, and a lost plot never loses it."""

from __future__ import annotations

import errno
import json
from pathlib import Path

import pytest

from launcher.results import save
from launcher.results.save import ResultsNotSavedError, save_results


def _no_space(path: Path) -> Path:
    raise OSError(errno.ENOSPC, "No space left on device", str(path))


def _draw(path: Path) -> Path:
    path.write_bytes(b"png")
    return path


def test_the_summary_goes_before_the_plot(tmp_path: Path) -> None:
    seen: list[bool] = []

    def draw(path: Path) -> Path:
        seen.append((tmp_path / "summary.json").is_file())
        return _draw(path)

    summary: dict[str, object] = {"success": True}
    picture = save_results(tmp_path, summary, draw, data={"tracks.json": {"0": []}})
    assert seen == [True]
    assert picture == tmp_path / "mission.png"
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["plot"] == str(picture)
    assert json.loads((tmp_path / "tracks.json").read_text()) == {"0": []}


def test_a_full_disk_at_plot_time_keeps_the_summary(tmp_path: Path) -> None:
    warnings: list[str] = []
    picture = save_results(tmp_path, {"success": True}, _no_space, warn=warnings.append)
    assert picture is None
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved == {"success": True, "plot": None}
    [line] = warnings
    assert "warning: no plot" in line and "No space left on device" in line


def test_a_summary_that_cannot_be_written_is_one_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def full(path: Path, data: object, *, mode: int = 0o644) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(save, "write_json_atomic", full)
    with pytest.raises(ResultsNotSavedError, match=r"summary\.json: No space left") as caught:
        save_results(tmp_path, {"success": True}, _draw)
    assert caught.value.exit_code == 1
    assert list(tmp_path.iterdir()) == []  # and the plot was not even tried
