"""The reaper tears a run's containers down when its launcher is killed, and only then.

A fake `docker` on PATH records every call and plays a project of two containers
(one paused drone, one router) until they are removed. tests/docker/test_containers.py
does the same with real containers and a launcher killed with SIGKILL.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from launcher.runner.reaper import Reaper

FAKE_DOCKER = textwrap.dedent(
    """\
    #!/bin/sh
    echo "$*" >> "$FAKE_DOCKER_DIR/calls"
    case "$1" in
      ps) [ -e "$FAKE_DOCKER_DIR/removed" ] || printf 'c1\\037drone-3\\nc2\\037router\\n' ;;
      logs) echo "what $2 printed" ;;
      rm) touch "$FAKE_DOCKER_DIR/removed" ;;
    esac
    """
)


@pytest.fixture
def fake_docker(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    docker = bin_dir / "docker"
    docker.write_text(FAKE_DOCKER)
    docker.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("FAKE_DOCKER_DIR", str(tmp_path))
    return tmp_path


def calls(where: Path) -> list[str]:
    path = where / "calls"
    return path.read_text().splitlines() if path.exists() else []


def wait_for(condition: Callable[[], bool], timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError("the reaper did not finish in time")


def layout(where: Path) -> tuple[Path, Path]:
    logs, secrets = where / "logs", where / "secrets"
    logs.mkdir()
    secrets.mkdir()
    (secrets / "drone-3-clue").write_text("{}")
    return logs, secrets


def test_after_the_launchers_own_teardown_it_touches_nothing(fake_docker: Path) -> None:
    logs, secrets = layout(fake_docker)
    reaper = Reaper("geoswarm-p", logs, secrets)
    reaper.release()
    assert reaper.process.returncode == 0
    assert calls(fake_docker) == []
    assert (secrets / "drone-3-clue").exists()


def test_a_launcher_killed_outright_leaves_nothing_behind(fake_docker: Path) -> None:
    logs, secrets = layout(fake_docker)
    (logs / "router.out").write_text("saved by the launcher")
    # A launcher process that starts its reaper, then dies by SIGKILL: no teardown of its own.
    launcher = textwrap.dedent(
        f"""
        import os, signal, sys
        from pathlib import Path
        from launcher.runner.reaper import Reaper
        reaper = Reaper("geoswarm-p", Path({str(logs)!r}), Path({str(secrets)!r}))
        print(reaper.process.pid, flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
        """
    )
    argv = [sys.executable, "-c", launcher]
    done = subprocess.run(argv, capture_output=True, text=True, check=False)
    assert done.returncode == -signal.SIGKILL
    reaper_pid = int(done.stdout)
    wait_for(lambda: not secrets.exists() and not _running(reaper_pid))
    made = calls(fake_docker)
    label = "label=com.docker.compose.project=geoswarm-p"
    assert any(c.startswith("ps --all --filter " + label) for c in made)
    assert {
        "unpause c1",
        "unpause c2",
        "rm --force --volumes c1",
        "rm --force --volumes c2",
    } <= set(made)
    # Each container's output is kept, unless the launcher had saved it already.
    assert (logs / "drone-3.out").read_text() == "what c1 printed\n"
    assert (logs / "router.out").read_text() == "saved by the launcher"
    assert "logs c2" not in made


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (exited, not yet reaped by init) is not running either.
    with open(f"/proc/{pid}/stat") as stat:
        return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
