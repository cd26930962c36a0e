"""How each runner carries out a scheduled fault (`launcher.runner.faults.FaultActions`).

Local processes (`LocalFaults`): kill is SIGKILL to the drone's process group,
freeze is SIGSTOP (SIGCONT undoes it), restart SIGKILLs the router and lets
`Swarm.tend` start a new one on the same port once the fault's duration is over.

Containers (`ContainerFaults`): kill is `docker kill` (the drone's restart policy
keeps it down), freeze `docker pause`, restart `docker kill` of the router and
`docker start` after the duration; isolate disconnects a drone from its network
(`docker network disconnect`, then `connect` with its service alias again);
partition cuts every site's router but the first from the backbone network; netem
runs `launcher.deploy.netem` as root in each degraded drone's container: kernel netem
where the kernel has it, else the NFQUEUE stand-in (the detail says which).
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

from launcher.deploy.docker import DeployError, docker
from launcher.deploy.netem import STATS as STAND_IN_FILE
from launcher.runner.compose import BACKBONE
from launcher.runner.containers import ContainerSwarm
from launcher.runner.faults import Fault
from launcher.runner.local import Child, Swarm
from swarmd.core.messages import DroneId

NETEM = ["python3", "-m", "launcher.deploy.netem"]
EXIT_NO_NETEM = 3
NETEM_TIMEOUT_S = 30.0
STAND_IN_STATS = re.compile(r"dropped (\d+) of (\d+) packets")  # launcher.deploy.netem clear


class LocalFaults:
    """Faults on local processes: kill, freeze and restart."""

    def __init__(self, swarm: Swarm) -> None:
        self.swarm = swarm

    def apply(self, fault: Fault) -> str:
        if fault.kind == "restart":
            router = self._router()
            router.stopped_by_us = True  # so `tend` leaves it down until the undo
            _signal(router, signal.SIGKILL)
            router.popen.wait()
            return f"SIGKILL router (pid {router.pid})"
        signo = signal.SIGKILL if fault.kind == "kill" else signal.SIGSTOP
        for drone in fault.drones:
            _signal(self.swarm.drones[DroneId(drone)], signo)
        return f"{signal.Signals(signo).name} drone(s) {list(fault.drones)}"

    def undo(self, fault: Fault) -> str:
        if fault.kind == "restart":
            # The watch's next `Swarm.tend` (on this very poll) starts a new router on
            # the same port, and counts it as a restart.
            self._router().stopped_by_us = False
            return "router to be restarted on its port"
        for drone in fault.drones:
            _signal(self.swarm.drones[DroneId(drone)], signal.SIGCONT)
        return f"SIGCONT drone(s) {list(fault.drones)}"

    def _router(self) -> Child:
        if self.swarm.router is None:
            raise DeployError("this run has no router to restart (--topology peer)")
        return self.swarm.router


def _signal(child: Child, signo: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(child.pid, signo)


class ContainerFaults:
    """Faults on a compose project's containers and networks: all six kinds."""

    def __init__(self, swarm: ContainerSwarm) -> None:
        self.swarm = swarm

    def apply(self, fault: Fault) -> str:
        return getattr(self, f"_apply_{fault.kind}")(fault)  # type: ignore[no-any-return]

    def undo(self, fault: Fault) -> str:
        return getattr(self, f"_undo_{fault.kind}")(fault)  # type: ignore[no-any-return]

    def _drones(self, fault: Fault) -> list[str]:
        return [self.swarm.drones[DroneId(d)].container_id for d in fault.drones]

    def _apply_kill(self, fault: Fault) -> str:
        docker("kill", *self._drones(fault))
        return f"docker kill drone(s) {list(fault.drones)}"

    def _apply_freeze(self, fault: Fault) -> str:
        docker("pause", *self._drones(fault))
        return f"docker pause drone(s) {list(fault.drones)}"

    def _undo_freeze(self, fault: Fault) -> str:
        docker("unpause", *self._drones(fault))
        return "docker unpause"

    def _hub_router(self) -> str:
        return self.swarm.plan.sites[0].router

    def _apply_restart(self, fault: Fault) -> str:
        docker("kill", self.swarm.service(self._hub_router()).container_id)
        return f"docker kill {self._hub_router()}"

    def _undo_restart(self, fault: Fault) -> str:
        docker("start", self.swarm.service(self._hub_router()).container_id)
        return f"docker start {self._hub_router()}"

    def _apply_isolate(self, fault: Fault) -> str:
        for drone in fault.drones:
            network = self.swarm.network(self.swarm.plan.site_of(DroneId(drone)).network)
            container = self.swarm.drones[DroneId(drone)].container_id
            docker("network", "disconnect", network, container)
        return f"docker network disconnect drone(s) {list(fault.drones)}"

    def _undo_isolate(self, fault: Fault) -> str:
        for drone in fault.drones:
            site = self.swarm.plan.site_of(DroneId(drone))
            container = self.swarm.drones[DroneId(drone)].container_id
            alias = f"drone-{drone}"
            docker("network", "connect", "--alias", alias, self.swarm.network(site.network),
                   container)  # fmt: skip
        return "docker network connect"

    def _apply_partition(self, fault: Fault) -> str:
        cut = [s.router for s in self.swarm.plan.sites[1:]]
        for router in cut:
            docker("network", "disconnect", self.swarm.network(BACKBONE),
                   self.swarm.service(router).container_id)  # fmt: skip
        groups = {g.name: list(g.drones) for g in fault.groups}
        return f"backbone cut from {', '.join(cut)}: groups {groups}"

    def _undo_partition(self, fault: Fault) -> str:
        for site in self.swarm.plan.sites[1:]:
            docker("network", "connect", "--alias", site.router, self.swarm.network(BACKBONE),
                   self.swarm.service(site.router).container_id)  # fmt: skip
        return "backbone reconnected"

    def _apply_netem(self, fault: Fault) -> str:
        shape = ["--delay-ms", repr(fault.delay_ms), "--jitter-ms", repr(fault.jitter_ms)]
        shape += ["--loss-pct", repr(fault.loss_pct)]
        first, *rest = self._drones(fault)
        # Every container runs on the host's kernel: one probe says whether it has netem.
        # The rest at once, in parallel: a drone's loss then starts within about a second
        # of the first's, not some 0.4 s of docker exec later per drone.
        if _kernel_netem(first, shape):
            used = {"kernel netem"}
            used |= set(_each(rest, lambda c: _kernel_or_stand_in(c, shape)))
        else:
            used = set(_each([first, *rest], lambda c: _stand_in(c, shape)))
        return f"{', '.join(sorted(used))} on drone(s) {list(fault.drones)}"

    def _undo_netem(self, fault: Fault) -> str:
        said = _each(self._drones(fault), _clear_netem)
        dropped = seen = 0
        for found in (STAND_IN_STATS.search(line) for line in said):
            if found is not None:
                dropped, seen = dropped + int(found[1]), seen + int(found[2])
        if not seen:
            return "netem cleared"
        share = f"{100 * dropped / seen:.1f} %"
        return f"netem cleared; the stand-in dropped {dropped} of {seen} packets ({share})"


def _each(containers: list[str], act: Callable[[str], str]) -> list[str]:
    """`act` on every container at once (docker exec is mostly waiting); what each said."""
    if not containers:
        return []
    with ThreadPoolExecutor(max_workers=len(containers)) as pool:
        return list(pool.map(act, containers))


def _kernel_or_stand_in(container: str, shape: list[str]) -> str:
    return "kernel netem" if _kernel_netem(container, shape) else _stand_in(container, shape)


def _stand_in(container: str, shape: list[str]) -> str:
    docker("exec", "--detach", "--user", "0", container, *NETEM, "emulate", *shape,
           timeout_s=NETEM_TIMEOUT_S)  # fmt: skip
    return "NFQUEUE stand-in (no sch_netem in this kernel)"


def _clear_netem(container: str) -> str:
    """What `netem clear` said; for a container that has exited (its drone done, its
    stand-in gone with it), the stand-in's last count, read from the stopped container
    (docker cp writes a tar stream, which holds the file's one line verbatim)."""
    cleared = docker("exec", "--user", "0", container, *NETEM, "clear", check=False,
                     timeout_s=NETEM_TIMEOUT_S)  # fmt: skip
    if cleared.returncode == 0:
        return cleared.stdout.strip()
    copied = docker("cp", f"{container}:{STAND_IN_FILE}", "-", check=False,
                    timeout_s=NETEM_TIMEOUT_S)  # fmt: skip
    return copied.stdout if copied.returncode == 0 else ""


def _kernel_netem(container: str, shape: list[str]) -> bool:
    """Kernel netem in `container`: True, False if the kernel has none; DeployError else."""
    kernel = docker("exec", "--user", "0", container, *NETEM, "apply", *shape,
                    check=False, timeout_s=NETEM_TIMEOUT_S)  # fmt: skip
    if kernel.returncode not in (0, EXIT_NO_NETEM):
        raise DeployError(f"netem in {container[:12]}: {kernel.stderr.strip()}")
    return kernel.returncode == 0
