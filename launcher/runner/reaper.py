"""The containers of a run die with its launcher, however the launcher dies.

A local run's children die with the launcher by the kernel's hand (`PR_SET_PDEATHSIG`,
`launcher.runner.local`), stopped ones too. Containers are the Docker daemon's
children, not ours: a launcher killed with SIGKILL (or by the OOM killer, or with its
terminal) used to leave the whole compose project running, a paused drone paused for
good, holding its private key, ready to fly on as that drone the moment anyone
unpaused it, and the clue copies on disk.

So before `compose up`, the launcher starts a reaper: `python -m launcher.runner.reaper`,
in a session of its own (a signal to the launcher's process group does not reach it),
reading a pipe whose only writer is the launcher. The kernel closes that pipe when the
launcher's process ends, in any way. If the launcher said `done` first (its own
teardown finished), the reaper exits. Otherwise it does the teardown the launcher
could not: it unpauses every container of the project, saves each one's output to
`<logs>/<service>.out` where the launcher had not, removes the containers, networks
and volumes of the project (by the compose project label, so no compose file is
needed), and the run's clue copies (`--secrets`).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

from launcher.deploy.docker import DeployError, docker

DONE = b"done"
PROJECT_LABEL = "com.docker.compose.project"
SERVICE_LABEL = "com.docker.compose.service"
SEP = "\x1f"


class Reaper:
    """The launcher's end of the pipe to a reaper process (see the module docstring)."""

    def __init__(self, project: str, logs: Path, secrets: Path) -> None:
        read_end, self._write_end = os.pipe()  # neither end is inherited by default
        argv = [sys.executable, "-m", "launcher.runner.reaper", "--project", project]
        argv += ["--logs", str(logs), "--secrets", str(secrets)]
        try:
            self.process = subprocess.Popen(
                argv,
                stdin=read_end,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        finally:
            os.close(read_end)

    def release(self) -> None:
        """Our teardown is done: the reaper may exit without touching anything."""
        if self._write_end < 0:
            return
        with contextlib.suppress(OSError):
            os.write(self._write_end, DONE)
        os.close(self._write_end)
        self._write_end = -1
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(timeout=5.0)


def reap(project: str, logs: Path, secrets: Path) -> list[str]:
    """Tear down what is left of compose project `project`; what could not be removed."""
    label = f"label={PROJECT_LABEL}={project}"
    listed = docker("ps", "--all", "--filter", label, "--format",
                    f'{{{{.ID}}}}{SEP}{{{{.Label "{SERVICE_LABEL}"}}}}', check=False)  # fmt: skip
    containers = [line.split(SEP) for line in listed.stdout.splitlines() if SEP in line]
    for container_id, service in containers:
        docker("unpause", container_id, check=False)
        out = logs / f"{service}.out"
        if not out.exists():  # the launcher saved it before it died
            save_output(container_id, out)
    remove_project(project)
    shutil.rmtree(secrets, ignore_errors=True)
    return left_behind(project)


def left_behind(project: str) -> list[str]:
    """Everything docker still has of a project: 'container NAME', 'network NAME', ..."""
    label = f"label={PROJECT_LABEL}={project}"
    queries = {
        "container": ["ps", "--all", "--filter", label, "--format", "{{.Names}}"],
        "network": ["network", "ls", "--filter", label, "--format", "{{.Name}}"],
        "volume": ["volume", "ls", "--filter", label, "--format", "{{.Name}}"],
    }
    found = []
    for kind, argv in queries.items():
        listed = docker(*argv, check=False)
        found += [f"{kind} {name}" for name in listed.stdout.split()]
    return found


def remove_project(project: str) -> None:
    """Force-remove every container, network and volume of `project` that is left."""
    for leftover in left_behind(project):
        kind, name = leftover.split(" ", 1)
        argv = {"container": ["rm", "--force", "--volumes"], "network": ["network", "rm"]}
        docker(*argv.get(kind, ["volume", "rm", "--force"]), name, check=False)


def save_output(container_id: str, path: Path) -> None:
    """What the container printed, to `path` (nothing if docker or the disk fails)."""
    with contextlib.suppress(DeployError, OSError):
        shown = docker("logs", container_id, check=False, timeout_s=60)
        path.write_text(shown.stdout + shown.stderr, encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--project", required=True)
    parser.add_argument("--logs", type=Path, required=True)
    parser.add_argument("--secrets", type=Path, required=True)
    args = parser.parse_args(argv)
    said = b""
    while chunk := os.read(sys.stdin.fileno(), 64):  # until the launcher's end closes
        said += chunk
    if said == DONE:
        return 0
    return 1 if reap(args.project, args.logs, args.secrets) else 0


if __name__ == "__main__":
    sys.exit(main())
