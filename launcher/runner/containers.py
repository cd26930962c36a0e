"""A swarm of containers under one compose project, and its guaranteed teardown.

`ContainerSwarm` starts a written compose file (`launcher.runner.compose`) under a
project name unique to the run, follows each service's container (state, exit code,
restarts, address) with one `docker inspect` per refresh, and applies faults
(`ContainerFaults`). It is a context manager: however its block ends (normal exit,
exception, Ctrl-C or SIGTERM turned into `Interrupted`), it unpauses what is
paused, saves every container's output to DIR/results/logs/<service>.out, and runs
`compose down --volumes --remove-orphans`, with SIGINT and SIGTERM ignored until it
is done. It then lists whatever of the project is left (containers, networks,
volumes, by the compose project label) in `leftovers`: a clean run leaves none. A
launcher killed outright cannot do any of that: a reaper process started with the
project (`launcher.runner.reaper`) does it then.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

from launcher.deploy.docker import DeployError, compose, docker
from launcher.runner.compose import DRONE_LABEL, ROLE_LABEL, ComposePlan
from launcher.runner.reaper import (
    PROJECT_LABEL,
    SERVICE_LABEL,
    Reaper,
    left_behind,
    remove_project,
    save_output,
)
from swarmd.core.messages import DroneId

UP_TIMEOUT_S = 600.0
DOWN_TIMEOUT_S = 300.0
STOP_GRACE_S = 10
SEP = "\x1f"  # between the fields of one `docker inspect --format` line


def project_name(mission_id: str) -> str:
    """A compose project name of this run alone: the mission, our pid, a random tag."""
    return f"geoswarm-{mission_id[:8]}-{os.getpid()}-{secrets.token_hex(2)}".lower()


@dataclass
class Container:
    """One service's container, as last inspected."""

    service: str  # "router", "drone-3", "emitter-jam-1"
    role: str
    drone: DroneId | None
    container_id: str
    name: str
    out_path: Path
    state: str = "created"
    exit_code: int | None = None
    restarts: int = 0
    addresses: tuple[str, ...] = ()
    stopped_by_us: bool = False

    @property
    def returncode(self) -> int | None:
        """The exit code once the container has exited (None while it runs or is paused)."""
        return self.exit_code if self.state in ("exited", "dead") else None

    def frozen(self) -> bool:
        return self.state == "paused"


class ContainerSwarm:
    """The compose project of one run: start, follow, fault, tear down."""

    def __init__(self, plan: ComposePlan, compose_file: Path, project: str) -> None:
        self.plan, self.compose_file, self.project = plan, compose_file, project
        self.containers: dict[str, Container] = {}
        self.leftovers: list[str] = []
        self.teardown_s: float | None = None
        self._reaper: Reaper | None = None

    @property
    def drones(self) -> dict[DroneId, Container]:
        return {c.drone: c for c in self.containers.values() if c.drone is not None}

    def service(self, name: str) -> Container:
        return self.containers[name]

    def network(self, name: str) -> str:
        """The docker name of the compose file's network `name`."""
        return f"{self.project}_{name}"

    def start(self) -> None:
        """`compose up -d` (the drones start once their router is healthy), then find
        every service's container."""
        secrets = self.compose_file.parent / "secrets"
        self._reaper = Reaper(self.project, self.plan.spec.log_dir, secrets)
        compose(self.project, self.compose_file, "up", "--detach", "--no-build",
                timeout_s=UP_TIMEOUT_S)  # fmt: skip
        self._list()
        self.refresh()

    def refresh(self) -> None:
        """Re-read every container's state, exit code, restart count and addresses."""
        if not self.containers:
            return
        fields = ["{{.Id}}", "{{.State.Status}}", "{{.State.ExitCode}}", "{{.RestartCount}}"]
        fields.append("{{range .NetworkSettings.Networks}}{{.IPAddress}} {{end}}")
        by_id = {c.container_id: c for c in self.containers.values()}
        found = docker("inspect", "--format", SEP.join(fields), *by_id, check=False)
        for line in found.stdout.splitlines():
            cid, state, code, restarts, addresses = line.split(SEP)
            container = next((c for i, c in by_id.items() if cid.startswith(i)), None)
            if container is not None:
                container.state, container.exit_code = state, int(code)
                container.restarts = int(restarts)
                # An exited container has no address left: keep the one it had.
                container.addresses = tuple(addresses.split()) or container.addresses

    def __enter__(self) -> ContainerSwarm:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        previous = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self.teardown()
        finally:
            if self._reaper is not None:
                self._reaper.release()
            for signo, handler in previous.items():
                signal.signal(signo, handler)

    def teardown(self) -> None:
        """Save outputs, stop and remove everything of the project, list what is left."""
        started = time.monotonic()
        self._discover_late()
        self.refresh()
        for container in self.containers.values():
            if container.frozen():
                docker("unpause", container.container_id, check=False)
            if container.state in ("running", "paused", "restarting"):
                container.stopped_by_us = True
        with contextlib.suppress(DeployError):
            compose(self.project, self.compose_file, "stop", "--timeout", str(STOP_GRACE_S),
                    timeout_s=DOWN_TIMEOUT_S)  # fmt: skip
        self.refresh()
        self._save_outputs()
        with contextlib.suppress(DeployError):
            compose(self.project, self.compose_file, "down", "--volumes", "--remove-orphans",
                    "--timeout", str(STOP_GRACE_S), timeout_s=DOWN_TIMEOUT_S)  # fmt: skip
        remove_project(self.project)  # what `down` could not (a compose tool killed mid-way)
        self.leftovers = left_behind(self.project)
        self.teardown_s = time.monotonic() - started

    def _list(self) -> None:
        """Find every container of the project (by its compose labels)."""
        labels = [SERVICE_LABEL, ROLE_LABEL, DRONE_LABEL]
        fields = ["{{.ID}}", "{{.Names}}", *(f'{{{{.Label "{x}"}}}}' for x in labels)]
        listed = docker("ps", "--all", "--filter", f"label={PROJECT_LABEL}={self.project}",
                        "--format", SEP.join(fields))  # fmt: skip
        logs = self.plan.spec.log_dir
        for line in listed.stdout.splitlines():
            cid, name, service, role, drone = line.split(SEP)
            drone_id = DroneId(int(drone)) if drone.isdigit() else None
            self.containers[service] = Container(
                service, role, drone_id, cid, name, logs / f"{service}.out"
            )

    def _discover_late(self) -> None:
        """An interrupted `up` may have created containers `start` never listed."""
        if not self.containers:
            with contextlib.suppress(DeployError, ValueError):
                self._list()

    def _save_outputs(self) -> None:
        for container in self.containers.values():
            save_output(container.container_id, container.out_path)
