"""Real full and read-only disks: one line, the documented exit code, nothing half-written.

Each test mounts its own small tmpfs (root only; `mount -t tmpfs -o size=...`), so the
machine's own disks are never filled. Where mounting is impossible (not root, no
permission in this container) the tests skip and say why; under CI=true, which runs
as root, they must run.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from launcher.cli.swarm import main as swarm

pytestmark = pytest.mark.integration

FREE_FOR_SUMMARY_B = 16 * 1024  # summary.json (~4 KB, twice: written, then rewritten)


def _mount(where: Path, options: str) -> None:
    """Mount a tmpfs at `where`, or skip (fail under CI) saying why not."""
    where.mkdir(parents=True, exist_ok=True)
    why = None
    if os.geteuid() != 0:
        why = "mounting a tmpfs needs root"
    else:
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)],
            capture_output=True,
            text=True,
            check=False,
        )
        if done.returncode != 0:
            why = f"cannot mount a tmpfs here: {done.stderr.strip()}"
    if why is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"{why} (CI=true: this test must run)")
        pytest.skip(why)


@pytest.fixture
def mounts(tmp_path: Path) -> Iterator[list[Path]]:
    """Mount points the test made; every one is unmounted afterwards."""
    made: list[Path] = []
    yield made
    for where in reversed(made):
        subprocess.run(["umount", "-l", str(where)], check=False)


def _tiny(mounts: list[Path], where: Path, options: str = "size=64k") -> Path:
    _mount(where, options)
    mounts.append(where)
    return where


def _fill(disk: Path, leave_b: int) -> None:
    """Fill `disk` up, then free `leave_b` bytes again."""
    filler = disk / "filler"
    with filler.open("wb", buffering=0) as out:  # unbuffered: nothing left to flush
        chunk = b"\0" * 4096
        try:
            while True:
                out.write(chunk)
        except OSError as err:
            assert err.errno == errno.ENOSPC
    os.truncate(filler, max(0, filler.stat().st_size - leave_b))


def _one_error_line(err: str, program: str = "swarm") -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"{program} "), lines[0]
    return lines[0]


def _plan(out: Path, drones: int = 7) -> int:
    return swarm(["plan", "--out", str(out), "--drones", str(drones), "--dim", "2",
                  "--waypoints", "2"])  # fmt: skip


def test_plan_on_a_full_disk_leaves_no_secret_behind(
    tmp_path: Path, mounts: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    disk = _tiny(mounts, tmp_path / "disk")
    assert _plan(disk / "m", drones=40) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "No space left on device" in line and "nothing was left" in line
    assert list(disk.iterdir()) == []  # no clue, no stage, no empty mission directory


def test_plan_into_a_full_mount_point_leaves_it_empty(
    tmp_path: Path, mounts: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    disk = _tiny(mounts, tmp_path / "disk")  # --out is the mount point itself
    assert _plan(disk, drones=40) == 2
    assert "No space left on device" in _one_error_line(capsys.readouterr().err)
    assert list(disk.iterdir()) == []


def test_plan_and_run_on_a_read_only_disk_are_refused_before_anything(
    tmp_path: Path, mounts: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    disk = _tiny(mounts, tmp_path / "ro", "ro,size=64k")
    assert _plan(disk / "m") == 2
    assert "cannot write there" in _one_error_line(capsys.readouterr().err)
    mission = tmp_path / "m"
    assert _plan(mission) == 0
    capsys.readouterr()
    _tiny(mounts, mission / "results", "ro,size=64k")
    for command in ("run", "sim"):
        assert swarm([command, str(mission)]) == 2
        line = _one_error_line(capsys.readouterr().err)
        assert "results" in line and "cannot write there" in line, line


def test_a_full_disk_at_plot_time_keeps_the_summary(
    tmp_path: Path, mounts: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    planned = tmp_path / "planned"
    assert _plan(planned) == 0
    disk = _tiny(mounts, tmp_path / "disk", "size=256k")
    mission = Path(shutil.copytree(planned, disk / "m"))
    _fill(disk, FREE_FOR_SUMMARY_B)
    capsys.readouterr()
    assert swarm(["sim", str(mission)]) == 0  # the mission succeeded, and says so
    err = capsys.readouterr().err
    line = _one_error_line(err)
    assert "warning: no plot" in line and "No space left on device" in line
    results = sorted(p.name for p in (mission / "results").iterdir())
    assert results == ["summary.json"]  # no half-written plot, no temporary file
    summary = json.loads((mission / "results" / "summary.json").read_text())
    assert summary["success"] and summary["plot"] is None


def test_a_compose_file_on_a_full_disk_leaves_no_clue_copy(
    tmp_path: Path, mounts: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    mission = tmp_path / "m"
    assert _plan(mission) == 0
    disk = _tiny(mounts, tmp_path / "disk", "size=12k")
    capsys.readouterr()
    argv = ["deploy", "compose", str(mission), "--no-tls", "--out", str(disk / "c.yml")]
    assert swarm(argv) == 2
    assert "No space left on device" in _one_error_line(capsys.readouterr().err)
    assert list(disk.iterdir()) == []  # no secrets/ with private keys in it


def test_plan_with_its_pki_on_a_full_disk_leaves_nothing(
    tmp_path: Path, mounts: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    disk = _tiny(mounts, tmp_path / "disk")  # the mission fits, its certificates do not
    argv = ["plan", "--out", str(disk / "m"), "--drones", "7", "--dim", "2", "--tls"]
    assert swarm([*argv, "--waypoints", "2"]) == 2
    assert "No space left on device" in _one_error_line(capsys.readouterr().err)
    assert list(disk.iterdir()) == []
