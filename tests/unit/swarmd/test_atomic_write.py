"""`swarmd.config`'s atomic writers: a reader sees the old file or the new one, never a part."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

from swarmd.config import write_bytes_atomic, write_json_atomic


def test_json_replaces_the_file_whole_with_the_given_mode(tmp_path: Path) -> None:
    path = tmp_path / "new" / "summary.json"
    write_json_atomic(path, {"old": True})
    write_json_atomic(path, {"success": True, "steps": [1, 2]}, mode=0o600)
    assert json.loads(path.read_text(encoding="utf-8")) == {"success": True, "steps": [1, 2]}
    assert path.read_text(encoding="utf-8").endswith("}\n")
    assert path.stat().st_mode & 0o777 == 0o600
    assert [p.name for p in path.parent.iterdir()] == ["summary.json"]


def test_json_refuses_nan_and_leaves_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "summary.json"
    write_json_atomic(path, {"x": 1.0})
    with pytest.raises(ValueError):
        write_json_atomic(path, {"x": math.nan})
    assert json.loads(path.read_text(encoding="utf-8")) == {"x": 1.0}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_a_failed_rename_leaves_the_old_file_and_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "mission.png"
    write_bytes_atomic(path, b"old")

    def refuse(source: str, target: str) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OSError, match="No space"):
        write_bytes_atomic(path, b"new")
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["mission.png"]
