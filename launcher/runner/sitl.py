"""ArduCopter SITL instances for `swarm run --sitl PATH`: one per drone, checked first.

Instance i runs in its own directory, results/sitl/drone-<i>/ (SITL writes its
eeprom.bin and logs/ into the working directory), as

    arducopter -w -I i --sysid i+1 --model + --speedup X --home LAT,LON,ALT,0
               --defaults copter.parm,../geoswarm.parm

with X the run's `--time-scale`. It serves MAVLink on TCP 5760 + 10·i (SERIAL0, drone
i's link: the simulation does not start until a client connects there), 5762 + 10·i
and 5763 + 10·i (SERIAL1 and SERIAL2, free for a ground station), and reads RC input
on UDP 5501 + 10·i. It binds them on 0.0.0.0, so `check_ports` probes them there,
and the whole set, for every instance, before anything starts.

Homes. Drone i takes off from its own spot: a square grid LAUNCH_SPACING_M apart,
centred on the manifest's launch point A, turned into WGS-84 with the manifest's
origin (`swarmd.geodesy`, pymap3d). A 2-D mission's home sits at the origin's
altitude. A 3-D one's sits at A's, unless the mission visits lower points (a sphere
reaches below its centre): then the simulated field is put CLEARANCE_M below the
lowest point any drone flies to (`ground_up_m`), since the autopilot flies nowhere
below its home.

Parameters. `--defaults` is the copter.parm of the binary's source tree
(Tools/autotest/default_params/, found from build/sitl/bin/arducopter) or the file
given, then geoswarm.parm, which sets the horizontal and vertical speeds
(WPNAV_SPEED, WPNAV_SPEED_UP, WPNAV_SPEED_DN) to the manifest's cruise speed, within
their ranges: the speed the planner sized the mission's flight deadlines for.
"""

from __future__ import annotations

import math
import os
import shutil
import socket
from dataclasses import dataclass
from pathlib import Path

from launcher.runner.local import Child, Supervisor
from swarmd.core.messages import DroneId
from swarmd.errors import ConfigError
from swarmd.geodesy import enu_to_geodetic
from swarmd.mission import Manifest, Truth, load_clue

BASE_TCP_PORT = 5760
TCP_OFFSETS = (0, 2, 3)  # SERIAL0 (the drone's link), SERIAL1 and SERIAL2 (a GCS's)
RC_UDP_PORT = 5501
PORT_STEP = 10
LAUNCH_SPACING_M = 5.0
CLEARANCE_M = 10.0  # the lowest mission point above a simulated field placed under it
DEFAULTS_IN_TREE = Path("Tools/autotest/default_params/copter.parm")
# name -> the largest value ArduCopter accepts (cm/s)
SPEED_PARAMS = {"WPNAV_SPEED": 2000.0, "WPNAV_SPEED_UP": 1000.0, "WPNAV_SPEED_DN": 500.0}
OVERLAY_NAME = "geoswarm.parm"


def link_port(drone: DroneId) -> int:
    """The TCP port drone i connects to: 5760 + 10·i."""
    return BASE_TCP_PORT + PORT_STEP * int(drone)


def gcs_port(drone: DroneId) -> int:
    """The TCP port of instance i that is free for a ground station: 5762 + 10·i."""
    return BASE_TCP_PORT + 2 + PORT_STEP * int(drone)


def ports_of(drone: DroneId) -> tuple[list[int], int]:
    """Every port instance i binds: (its TCP ports, its UDP RC-input port)."""
    step = PORT_STEP * int(drone)
    return [BASE_TCP_PORT + k + step for k in TCP_OFFSETS], RC_UDP_PORT + step


def launch_offsets_m(count: int) -> list[tuple[float, float]]:
    """East/north offsets of `count` launch spots on a square grid, centred on (0, 0)."""
    side = math.ceil(math.sqrt(count))
    centre = (side - 1) / 2
    return [
        ((k % side - centre) * LAUNCH_SPACING_M, (k // side - centre) * LAUNCH_SPACING_M)
        for k in range(count)
    ]


def ground_up_m(manifest: Manifest, truth: Truth, clue_dir: Path) -> float:
    """The ENU up of the simulated field (module docstring): A's, or CLEARANCE_M below
    the lowest point a drone flies to (its points P = Q_{s-1} + offset, the waypoints)."""
    if manifest.dim == 2:
        return 0.0
    previous = [manifest.launch_enu_m, *truth.waypoints_enu_m[:-1]]
    lowest = min(q[2] for q in truth.waypoints_enu_m)
    for i in range(manifest.drones):
        clue = load_clue(clue_dir / f"drone-{i}.json", manifest)
        for q, step in zip(previous, clue.steps, strict=True):
            lowest = min(lowest, q[2] + step.offset_enu_m[2])
    return min(manifest.launch_enu_m[2], lowest - CLEARANCE_M)


def homes(manifest: Manifest, ground_m: float = 0.0) -> list[tuple[float, float, float, float]]:
    """Every drone's SITL home (lat, lon, alt AMSL, heading): its own launch spot, on a
    field at ENU up `ground_m`."""
    a = manifest.launch_enu_m
    up = ground_m if manifest.dim == 3 else 0.0
    out = []
    for east, north in launch_offsets_m(manifest.drones):
        lat, lon, alt = enu_to_geodetic((a[0] + east, a[1] + north, up), manifest.origin)
        out.append((lat, lon, alt, 0.0))
    return out


def check_binary(binary: Path) -> Path:
    """The binary, resolved; ConfigError if it is missing or not executable."""
    if not binary.is_file():
        raise ConfigError(f"--sitl {binary}: no such file")
    if not os.access(binary, os.X_OK):
        raise ConfigError(f"--sitl {binary}: not executable")
    return binary.resolve()


def find_defaults(binary: Path) -> Path:
    """copter.parm in the source tree that `binary` (…/build/sitl/bin/arducopter) was
    built in; ConfigError naming --sitl-defaults if there is none."""
    for parent in binary.resolve().parents:
        candidate = parent / DEFAULTS_IN_TREE
        if candidate.is_file():
            return candidate
    raise ConfigError(
        f"--sitl {binary}: no {DEFAULTS_IN_TREE} in its source tree; give --sitl-defaults FILE"
    )


def check_ports(drones: int) -> None:
    """ConfigError naming the first port an instance needs that something else holds."""
    for i in range(drones):
        tcp, udp = ports_of(DroneId(i))
        for port in tcp:
            if not port_free(port, socket.SOCK_STREAM):
                raise ConfigError(f"SITL instance {i} needs TCP port {port}, which is in use")
        if not port_free(udp, socket.SOCK_DGRAM):
            raise ConfigError(f"SITL instance {i} needs UDP port {udp}, which is in use")


def port_free(port: int, kind: socket.SocketKind) -> bool:
    """Whether `port` (TCP or UDP, by `kind`) can be bound on 0.0.0.0 now."""
    with socket.socket(socket.AF_INET, kind) as probe:
        if kind == socket.SOCK_STREAM:
            # As SITL itself: a closed connection's TIME_WAIT does not hold the port.
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(("0.0.0.0", port))  # where SITL binds them; the probe sends nothing
        except OSError:
            return False
    return True


@dataclass(frozen=True)
class SITLPlan:
    """Everything needed to start one SITL per drone."""

    binary: Path
    defaults: Path
    speedup: float
    homes: tuple[tuple[float, float, float, float], ...]
    cruise_speed_m_s: float
    work_dir: Path  # results/sitl

    @classmethod
    def check(
        cls,
        binary: Path,
        defaults: Path | None,
        manifest: Manifest,
        speedup: float,
        work: Path,
        *,
        ground_m: float = 0.0,
    ) -> SITLPlan:
        """The plan, once the binary, the defaults file and every port check out."""
        binary = check_binary(binary)
        if defaults is None:
            defaults = find_defaults(binary)
        elif not defaults.is_file():
            raise ConfigError(f"--sitl-defaults {defaults}: no such file")
        check_ports(manifest.drones)
        spots = tuple(homes(manifest, ground_m))
        # Absolute: each instance runs in a directory of its own, where a relative
        # --defaults path would name nothing (SITL then panics and hangs).
        speed = manifest.timing.cruise_speed_m_s
        return cls(binary, defaults.resolve(), speedup, spots, speed, work.resolve())

    def directory(self, drone: DroneId) -> Path:
        return self.work_dir / f"drone-{int(drone)}"

    def argv(self, drone: DroneId) -> list[str]:
        """Instance `drone`'s command line (module docstring)."""
        i = int(drone)
        lat, lon, alt, heading = self.homes[i]
        home = f"{lat:.7f},{lon:.7f},{alt:.2f},{heading:g}"  # 1 cm is plenty
        defaults = f"{self.defaults},{self.work_dir / OVERLAY_NAME}"
        return [
            str(self.binary), "-w", "-I", str(i), "--sysid", str(i + 1),
            "--model", "+", "--speedup", f"{self.speedup:g}",
            "--home", home, "--defaults", defaults,
        ]  # fmt: skip

    def overlay(self) -> str:
        """geoswarm.parm: the parameters we set on top of the defaults."""
        lines = ["# written by swarm run: fly at the planner's cruise speed"]
        for name, most_cm_s in SPEED_PARAMS.items():
            lines.append(f"{name} {min(self.cruise_speed_m_s * 100.0, most_cm_s):g}")
        return "\n".join(lines) + "\n"


def start_sitls(plan: SITLPlan, supervisor: Supervisor) -> list[Child]:
    """Start every instance in a fresh directory (a previous run's are removed)."""
    shutil.rmtree(plan.work_dir, ignore_errors=True)
    plan.work_dir.mkdir(parents=True)
    (plan.work_dir / OVERLAY_NAME).write_text(plan.overlay(), encoding="utf-8")
    children = []
    for i in range(len(plan.homes)):
        drone = DroneId(i)
        directory = plan.directory(drone)
        directory.mkdir()
        argv = plan.argv(drone)
        out = directory / "arducopter.out"
        children.append(supervisor.spawn(f"sitl-{i}", "sitl", argv, out, cwd=directory))
    return children


__all__ = [
    "SITLPlan",
    "check_binary",
    "check_ports",
    "find_defaults",
    "gcs_port",
    "ground_up_m",
    "homes",
    "launch_offsets_m",
    "link_port",
    "port_free",
    "ports_of",
    "start_sitls",
]
