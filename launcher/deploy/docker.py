"""The `docker` CLI and whichever compose tool this host has, run as subprocesses.

Every call goes through `docker(...)` or `compose(...)`, which raise `DeployError`
with the tail of the tool's stderr when it fails, so a caller never parses a
traceback. The compose tool is either the `docker compose` plugin (Compose v2) or
the standalone `docker-compose` (v1, e.g. Debian's 1.29). `compose_tool()` finds
whichever answers, preferring the plugin; GEOSWARM_COMPOSE (e.g. "docker-compose")
picks one by hand. Both read the same generated file.
"""

from __future__ import annotations

import functools
import os
import shlex
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

from swarmd.errors import SwarmError

COMPOSE_ENV = "GEOSWARM_COMPOSE"
PROBE_TIMEOUT_S = 20.0
DEFAULT_TIMEOUT_S = 120.0
STDERR_TAIL_LINES = 6


class DeployError(SwarmError):
    """Docker, compose or an image build failed, or is not available here."""


@functools.cache
def docker_missing() -> str | None:
    """Why containers cannot run here (no CLI, no daemon), or None when they can."""
    if shutil.which("docker") is None:
        return "the docker CLI is not installed"
    try:
        probe = subprocess.run(
            ["docker", "version", "--format", "{{.Server.Version}}"],
            capture_output=True,
            text=True,
            timeout=PROBE_TIMEOUT_S,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return "the Docker daemon did not answer `docker version`"
    if probe.returncode != 0 or not probe.stdout.strip():
        return f"the Docker daemon is not reachable: {_tail(probe.stderr) or 'no answer'}"
    return None


@functools.cache
def compose_tool() -> tuple[str, ...]:
    """The compose command line prefix: ("docker", "compose") or ("docker-compose",)."""
    chosen = os.environ.get(COMPOSE_ENV)
    candidates = [tuple(shlex.split(chosen))] if chosen else []
    candidates += [("docker", "compose"), ("docker-compose",)]
    for candidate in candidates:
        if shutil.which(candidate[0]) is None:
            continue
        try:
            probe = subprocess.run(
                [*candidate, "version"],
                capture_output=True,
                timeout=PROBE_TIMEOUT_S,
                check=False,
            )
        except subprocess.TimeoutExpired:
            continue
        if probe.returncode == 0:
            return candidate
    raise DeployError("no compose tool: install the `docker compose` plugin or `docker-compose`")


def docker(
    *argv: str,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    check: bool = True,
) -> subprocess.CompletedProcess[str]:
    """Run `docker ARGV...`; DeployError (naming the command) if it fails and `check`."""
    return run_tool(["docker", *argv], timeout_s=timeout_s, check=check)


def compose(
    project: str,
    compose_file: Path,
    *argv: str,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    check: bool = True,
) -> subprocess.CompletedProcess[str]:
    """Run the compose tool on `compose_file` under project name `project`."""
    command = [*compose_tool(), "--project-name", project, "--file", str(compose_file), *argv]
    return run_tool(command, timeout_s=timeout_s, check=check)


def run_tool(
    command: Sequence[str],
    *,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    check: bool = True,
    env: dict[str, str] | None = None,
) -> subprocess.CompletedProcess[str]:
    """Run `command` capturing text output; DeployError on a timeout or (if `check`) a
    non-zero exit, with the command and the last lines of its stderr."""
    shown = shlex.join(command)
    try:
        done = subprocess.run(
            list(command),
            stdin=subprocess.DEVNULL,
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout_s,
            check=False,
        )
    except subprocess.TimeoutExpired:
        raise DeployError(f"`{shown}` did not finish within {timeout_s:.0f} s") from None
    except OSError as err:
        raise DeployError(f"`{shown}`: {err.strerror}") from None
    if check and done.returncode != 0:
        detail = _tail(done.stderr) or _tail(done.stdout)
        raise DeployError(f"`{shown}` exited {done.returncode}: {detail}")
    return done


def image_exists(tag: str) -> bool:
    return docker("image", "inspect", tag, check=False).returncode == 0


def image_label(tag: str, label: str) -> str | None:
    """A label of a local image (None if the image or the label is absent)."""
    found = docker(
        "image", "inspect", "--format", f'{{{{index .Config.Labels "{label}"}}}}', tag, check=False
    )
    value = found.stdout.strip()
    return value if found.returncode == 0 and value not in ("", "<no value>") else None


def image_size_bytes(tag: str) -> int:
    return int(docker("image", "inspect", "--format", "{{.Size}}", tag).stdout.strip())


def _tail(text: str) -> str:
    lines = [line.strip() for line in text.strip().splitlines() if line.strip()]
    return " | ".join(lines[-STDERR_TAIL_LINES:])
