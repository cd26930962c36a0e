"""Spawning and supervising a swarm of local processes: router, drones, zombies.

Every child is a fresh interpreter (`sys.executable -m ...`), never a fork: a Zenoh
session must not cross a fork. Each starts in its own session
(`start_new_session=True`), so a terminal's Ctrl-C reaches only the launcher, and
the launcher signals each child's whole process group itself. On Linux each child
also asks the kernel, between fork and exec, for SIGKILL when the launcher dies
(PR_SET_PDEATHSIG), so even a `kill -9` of the launcher leaves no orphan behind. It
is SIGKILL, not SIGTERM, because a stopped (SIGSTOPped) child never acts on SIGTERM
and would stay stopped for good; a drone's graceful exit is the launcher's own
SIGTERM (`Supervisor.stop`), and an autopilot left by a dead launcher falls back on
its own failsafe. The signal fires when the *thread* that forked the child exits, so
children are spawned from the launcher's one thread only; and a child whose parent
died before the request took hold (it would then be re-parented, and never told)
kills itself at once.

`Supervisor` is a context manager: however its block ends (normal exit, exception,
Ctrl-C, SIGTERM turned into `Interrupted`), every child still running gets SIGTERM
(and SIGCONT, so a frozen one can act on it), then SIGKILL after a grace, and is
reaped. A router that dies mid-mission is restarted on the same port (`Swarm.tend`).

Topologies: `router` starts one `swarm router` on a free loopback port and runs
every drone in client mode connected to it. `peer` starts no router: each drone
listens on its own port and connects to the first drones' ports; Zenoh's gossip
discovers the rest. Multicast scouting is off in both, so concurrent runs on one
machine never see each other. Either runs over TCP or UDP links (`SwarmSpec.transport`,
launcher.runner.links).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

from adversary.emitter import emitter_flags, issue_credential
from adversary.outsider_schedule import Attack
from launcher.runner.links import endpoint, free_ports, router_endpoints
from launcher.runner.outsiders import clear_stale, outsider_argv
from swarmd.core.messages import DroneId
from swarmd.errors import TransportError
from swarmd.vehicle import rf

if TYPE_CHECKING:
    from launcher.runner.vehicles import VehicleSetup

TERM_GRACE_S = 3.0
READY_POLL_S = 0.05
ROUTER_READY_S = 15.0
ROUTER_BANNER = "router listening on"
PEER_SEEDS = 2  # peers each drone connects to; gossip finds the others
# The router is every drone's only link: on a loaded machine it must not starve
# behind its own clients, or their messages back up and Zenoh drops them. Nice 19
# (the router's share of a busy CPU at N = 100 up from about 3 % to 40 %) read no
# better at N = 100 (docs/figures.md, "Drones at nice 19").
DRONE_NICE = 5
_PR_SET_PDEATHSIG = 1


class Interrupted(Exception):  # noqa: N818 - the name reads as what happened
    """SIGINT or SIGTERM reached the launcher; `signo` says which."""

    def __init__(self, signo: int) -> None:
        super().__init__(f"signal {signal.Signals(signo).name}")
        self.signo = signo


@dataclass
class Child:
    """One process the launcher started."""

    name: str  # "router", "drone-3"
    role: str  # "router", "drone" or "zombie"
    drone: DroneId | None
    argv: list[str]
    popen: subprocess.Popen[bytes]
    out_path: Path
    started_at: float  # monotonic
    stopped_by_us: bool = False
    restarts: int = 0

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    def frozen(self) -> bool:
        """Whether the process is stopped (SIGSTOP): it runs no code, so it cannot exit."""
        try:
            stat = Path(f"/proc/{self.pid}/stat").read_text()
        except OSError:
            return False
        return stat.rsplit(")", 1)[-1].split()[0] in ("T", "t")


# Loaded here, in the parent: the child may only make raw system calls before exec.
_LIBC = ctypes.CDLL(None) if sys.platform == "linux" else None


def _child_setup(nice: int) -> Callable[[], None]:
    """What a child runs between fork and exec: die with the launcher (SIGKILL, which a
    stopped process cannot ignore), lower its priority."""
    launcher = os.getpid()  # read in the parent, before the fork

    def setup() -> None:
        if _LIBC is not None:
            _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
            if os.getppid() != launcher:  # the launcher died before the request held
                os.kill(os.getpid(), signal.SIGKILL)
        if nice:
            os.nice(nice)

    return setup


@dataclass
class Supervisor:
    """Owns child processes; stops and reaps all of them on the way out."""

    grace_s: float = TERM_GRACE_S
    children: list[Child] = field(default_factory=list)

    def spawn(
        self,
        name: str,
        role: str,
        argv: list[str],
        out_path: Path,
        drone: DroneId | None = None,
        *,
        nice: int = 0,
        cwd: Path | None = None,
    ) -> Child:
        """Start `argv` in a new session (in `cwd`), stdout and stderr to `out_path`,
        `nice` lower."""
        with out_path.open("ab") as out:
            popen = subprocess.Popen(
                argv,
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                cwd=cwd,
                start_new_session=True,
                preexec_fn=_child_setup(nice),  # noqa: PLW1509 - the launcher has one thread
            )
        child = Child(name, role, drone, argv, popen, out_path, time.monotonic())
        self.children.append(child)
        return child

    def stop(self, children: list[Child]) -> None:
        """SIGTERM (and SIGCONT) each group, SIGKILL what is left after the grace, reap."""
        live = [c for c in children if c.returncode is None]
        for child in live:
            child.stopped_by_us = True
            _signal_group(child, signal.SIGTERM)
            _signal_group(child, signal.SIGCONT)  # a frozen process acts on SIGTERM only now
        deadline = time.monotonic() + self.grace_s
        while any(c.returncode is None for c in live) and time.monotonic() < deadline:
            time.sleep(READY_POLL_S)
        for child in live:
            if child.returncode is None:
                _signal_group(child, signal.SIGKILL)
        for child in live:
            child.popen.wait()
            _signal_group(child, signal.SIGKILL)  # anything the child left in its group

    def stop_all(self) -> None:
        self.stop(self.children)

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # Interrupts during the shutdown itself must not leave children behind.
        previous = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self.stop_all()
        finally:
            for signo, handler in previous.items():
                signal.signal(signo, handler)


def _signal_group(child: Child, signo: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(child.pid, signo)  # the child leads its own session, so pgid == pid


@dataclass(frozen=True)
class SwarmSpec:
    """What to start: the mission's files, who is a zombie, and the run's options."""

    manifest_path: Path
    clue_dir: Path
    log_dir: Path
    drones: int
    zombies: dict[DroneId, str]  # zombie id -> strategy
    from_step: int = 0
    topology: str = "router"
    transport: str = "tcp"  # the drones' links (launcher.runner.links)
    time_scale: float = 1.0
    start_wait_s: float = 60.0
    lease_s: float = 1.0
    seed: int = 0
    drone_nice: int = DRONE_NICE
    zenoh_config: Path | None = None
    tls_dir: Path | None = None  # mutual TLS and the router's ACL (swarmd.transport.tls)
    emitters: tuple[rf.Emitter, ...] = ()  # GNSS jammers and spoofers, one process each
    outsiders: tuple[Attack, ...] = ()  # keyless attackers (launcher.runner.outsiders)
    vehicle: VehicleSetup | None = None  # an autopilot per drone, telemetry out (or neither)
    test_drop_fraction: float = 0.0  # a test aid: each drone's intake loses this share
    python: str = sys.executable


class Swarm:
    """The router (if any) and every drone and zombie process of one run."""

    def __init__(self, spec: SwarmSpec, supervisor: Supervisor) -> None:
        self.spec, self.supervisor = spec, supervisor
        self.router: Child | None = None
        self.router_port: int | None = None
        self.drones: dict[DroneId, Child] = {}
        self.peer_ports: list[int] = []
        self.credentials: dict[str, Path] = {}  # emitter id -> its credential file

    def start(self) -> None:
        """Start the router and wait until it listens, then the outsiders (attackers are on
        the network first: a sniffer hears the first frame, a flood meets the start wait),
        every drone and zombie, then the emitters (which repeat their state, so drones
        that join later still hear it)."""
        # Authorised before anything starts: a missing authority is refused up front.
        self.credentials = {
            e.emitter_id: issue_credential(self.spec.manifest_path, e) for e in self.spec.emitters
        }
        if self.spec.topology == "router":
            self.router_port = free_ports(1, self.spec.transport)[0]
            self.router = self._start_router()
        else:
            self.peer_ports = free_ports(self.spec.drones, self.spec.transport)
        for attack in self.spec.outsiders:
            self._start_outsider(attack)
        for i in range(self.spec.drones):
            self.drones[DroneId(i)] = self._start_drone(DroneId(i))
        for emitter in self.spec.emitters:
            self._start_emitter(emitter)

    def tend(self) -> Child | None:
        """Restart the router if it died; returns the new router child, if any."""
        router = self.router
        if router is None or router.returncode is None or router.stopped_by_us:
            return None
        restarted = self._start_router()
        restarted.restarts = router.restarts + 1
        self.router = restarted
        return restarted

    @property
    def children(self) -> list[Child]:
        return self.supervisor.children

    def _start_router(self) -> Child:
        assert self.router_port is not None
        argv = [self.spec.python, "-m", "launcher.cli", "router", "--no-multicast"]
        for listen in router_endpoints(self.router_port, self.spec.transport):
            argv += ["--listen", listen]
        argv += ["--lease", str(self.spec.lease_s)]
        if self.spec.zenoh_config is not None:
            argv += ["--zenoh-config", str(self.spec.zenoh_config)]
        if self.spec.tls_dir is not None:
            argv += ["--tls", str(self.spec.tls_dir), "--manifest", str(self.spec.manifest_path)]
        out = self.spec.log_dir / "router.out"
        child = self.supervisor.spawn("router", "router", argv, out)
        _wait_for_banner(child, out.stat().st_size if out.exists() else 0)
        return child

    def _start_drone(self, drone: DroneId) -> Child:
        s = self.spec
        strategy = s.zombies.get(drone)
        if strategy is None:
            argv, role = [s.python, "-m", "swarmd.cli"], "drone"
        else:
            coalition = ",".join(str(int(z)) for z in sorted(s.zombies))
            argv = [s.python, "-m", "adversary.cli", "zombie", "--strategy", strategy]
            argv += ["--from-step", str(s.from_step), "--coalition", coalition]
            argv += ["--seed", str(s.seed)]
            role = "zombie"
        argv += [
            "--manifest", str(s.manifest_path),
            "--clue", str(s.clue_dir / f"drone-{int(drone)}.json"),
            "--log", str(s.log_dir / f"drone-{int(drone)}.jsonl"),
            "--time-scale", repr(s.time_scale),
            "--start-wait", repr(s.start_wait_s),
            "--lease", repr(s.lease_s),
            "--no-multicast",
            *self._transport_flags(drone),
        ]  # fmt: skip
        if s.zenoh_config is not None:
            argv += ["--zenoh-config", str(s.zenoh_config)]
        if s.tls_dir is not None:
            argv += ["--tls", str(s.tls_dir)]
        if s.vehicle is not None:
            argv += s.vehicle.flags(drone)
        if s.test_drop_fraction:
            seed = str(s.seed * 1000 + int(drone))  # each drone its own, the run repeatable
            argv += ["--test-drop-fraction", repr(s.test_drop_fraction), "--test-drop-seed", seed]
        out = s.log_dir / f"drone-{int(drone)}.out"
        name = f"drone-{int(drone)}"
        return self.supervisor.spawn(name, role, argv, out, drone, nice=s.drone_nice)

    def _start_emitter(self, emitter: rf.Emitter) -> Child:
        s = self.spec
        argv = [s.python, "-m", "adversary.cli", "emitter", "--manifest", str(s.manifest_path)]
        argv += [*emitter_flags(emitter), "--no-multicast", *self._transport_flags(None)]
        argv += ["--credential", str(self.credentials[emitter.emitter_id])]
        if s.zenoh_config is not None:
            argv += ["--zenoh-config", str(s.zenoh_config)]
        if s.tls_dir is not None:
            argv += ["--tls", str(s.tls_dir)]
        name = f"emitter-{emitter.emitter_id}"
        return self.supervisor.spawn(name, "emitter", argv, s.log_dir / f"{name}.out")

    def _start_outsider(self, attack: Attack) -> Child:
        s = self.spec
        argv = outsider_argv(
            [s.python, "-m", "adversary.cli"],
            attack,
            manifest=s.manifest_path,
            log_dir=s.log_dir,
            transport=self._transport_flags(None),
            tls_ca=None if s.tls_dir is None else s.tls_dir / "ca.pem",
        )
        clear_stale(s.log_dir, attack)
        name = f"outsider-{attack.label}"
        return self.supervisor.spawn(name, "outsider", argv, s.log_dir / f"{name}.out")

    def _transport_flags(self, drone: DroneId | None) -> list[str]:
        """How a drone (or, for None, an emitter, which listens nowhere) joins the run."""
        link = self.spec.transport
        if self.spec.topology == "router":
            assert self.router_port is not None
            return ["--mode", "client", "--zenoh-connect", endpoint(self.router_port, link)]
        flags = ["--mode", "peer"]
        if drone is not None:
            flags += ["--zenoh-listen", endpoint(self.peer_ports[drone], link)]
        seeds = [i for i in range(min(PEER_SEEDS + 1, self.spec.drones)) if i != drone]
        for i in seeds[:PEER_SEEDS]:
            flags += ["--zenoh-connect", endpoint(self.peer_ports[i], link)]
        return flags


def _wait_for_banner(child: Child, offset: int) -> None:
    """Block until the router prints its banner; TransportError if it dies or is slow."""
    deadline = time.monotonic() + ROUTER_READY_S
    while time.monotonic() < deadline:
        if ROUTER_BANNER in _read_from(child.out_path, offset):
            return
        if child.returncode is not None:
            tail = _read_from(child.out_path, offset).strip().splitlines()[-1:]
            raise TransportError(f"the router exited ({child.returncode}): {' '.join(tail)}")
        time.sleep(READY_POLL_S)
    raise TransportError(f"the router did not report ready within {ROUTER_READY_S:.0f} s")


def _read_from(path: Path, offset: int) -> str:
    try:
        with path.open("rb") as handle:
            handle.seek(offset)
            return handle.read().decode("utf-8", errors="replace")
    except OSError:
        return ""


__all__ = ["Child", "Interrupted", "Supervisor", "Swarm", "SwarmSpec", "endpoint", "free_ports"]
