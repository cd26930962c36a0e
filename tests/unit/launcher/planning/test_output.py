"""Writing a mission directory: all of it or nothing, whenever a write fails."""

from __future__ import annotations

import errno
import json
from collections.abc import Callable
from pathlib import Path

import pytest

from launcher.planning import output
from launcher.planning.output import MissionNotWrittenError, check_out_dir, write_mission
from launcher.planning.plan import PlannedMission, PlanRequest, plan_mission
from swarmd.config import write_json_atomic
from swarmd.errors import ConfigError
from swarmd.mission import load_clue, load_manifest


@pytest.fixture(scope="module")
def planned() -> PlannedMission:
    return plan_mission(PlanRequest(drones=7, dim=2, seed=0, waypoints=2))


@pytest.fixture(scope="module")
def other() -> PlannedMission:
    return plan_mission(PlanRequest(drones=9, dim=2, seed=1, waypoints=2))


def _listing(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def _disk_full_after(writes: int) -> Callable[..., None]:
    """A `write_json_atomic` that fails with ENOSPC once `writes` files are written."""
    done = [0]

    def write(path: Path, data: object, *, mode: int = 0o644) -> None:
        if done[0] >= writes:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        done[0] += 1
        write_json_atomic(path, data, mode=mode)

    return write


def test_a_whole_mission_is_written_with_secret_modes(
    tmp_path: Path, planned: PlannedMission
) -> None:
    write_mission(tmp_path, planned)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "authority.json",
        "clues",
        "manifest.json",
        "truth.json",
    ]
    manifest = load_manifest(tmp_path / "manifest.json")
    for i in range(7):
        path = tmp_path / "clues" / f"drone-{i}.json"
        assert path.stat().st_mode & 0o777 == 0o600
        assert load_clue(path, manifest).drone_id == i
    assert (tmp_path / "authority.json").stat().st_mode & 0o777 == 0o600


@pytest.mark.parametrize("writes", [0, 1, 3, 5, 9])
def test_a_full_disk_leaves_nothing_behind(
    tmp_path: Path, planned: PlannedMission, monkeypatch: pytest.MonkeyPatch, writes: int
) -> None:
    monkeypatch.setattr(output, "write_json_atomic", _disk_full_after(writes))
    with pytest.raises(MissionNotWrittenError, match="No space left on device"):
        write_mission(tmp_path, planned)
    assert list(tmp_path.iterdir()) == []  # no clue, no stage, no manifest


@pytest.mark.parametrize("writes", [0, 4, 9])
def test_a_full_disk_under_force_keeps_the_older_mission(
    tmp_path: Path,
    planned: PlannedMission,
    other: PlannedMission,
    monkeypatch: pytest.MonkeyPatch,
    writes: int,
) -> None:
    write_mission(tmp_path, other)
    before = _listing(tmp_path)
    monkeypatch.setattr(output, "write_json_atomic", _disk_full_after(writes))
    with pytest.raises(MissionNotWrittenError):
        write_mission(tmp_path, planned)
    assert _listing(tmp_path) == before


def test_overwriting_replaces_every_clue(
    tmp_path: Path, planned: PlannedMission, other: PlannedMission
) -> None:
    write_mission(tmp_path, other)  # 9 drones
    write_mission(tmp_path, planned)  # 7: no drone-7 or drone-8 of the old one is left
    assert sorted(p.name for p in (tmp_path / "clues").iterdir()) == [
        f"drone-{i}.json" for i in range(7)
    ]
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["mission_id"] == planned.manifest.mission_id
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_check_out_dir_refuses_a_file_and_an_existing_mission(
    tmp_path: Path, planned: PlannedMission
) -> None:
    a_file = tmp_path / "file"
    a_file.write_text("x")
    with pytest.raises(ConfigError, match="not a directory"):
        check_out_dir(a_file, force=True)
    write_mission(tmp_path / "m", planned)
    with pytest.raises(ConfigError, match="--force"):
        check_out_dir(tmp_path / "m", force=False)
    check_out_dir(tmp_path / "m", force=True)
    with pytest.raises(ConfigError, match="cannot write there"):
        check_out_dir(a_file / "below", force=False)


def test_what_the_caller_stages_moves_in_with_the_rest_or_not_at_all(
    tmp_path: Path, planned: PlannedMission, other: PlannedMission
) -> None:
    def pki(stage: Path) -> None:
        (stage / "tls").mkdir()
        (stage / "tls" / "ca.pem").write_text(planned.manifest.mission_id)

    write_mission(tmp_path, other, extra=pki)
    before = _listing(tmp_path)

    def full(stage: Path) -> None:
        (stage / "tls").mkdir()
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(MissionNotWrittenError):
        write_mission(tmp_path, planned, extra=full)
    assert _listing(tmp_path) == before  # the older mission and its PKI, whole
    write_mission(tmp_path, planned, extra=pki)
    assert (tmp_path / "tls" / "ca.pem").read_text() == planned.manifest.mission_id
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "authority.json",
        "clues",
        "manifest.json",
        "tls",
        "truth.json",
    ]
