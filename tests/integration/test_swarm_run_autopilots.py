"""`swarm run --vehicle ardupilot` end to end, against ArduCopter stand-ins (CI has no
SITL): attached by --mavlink-base and --mavlink-map to stand-ins served here, and
started by --sitl as a fake `arducopter` binary (`tests.fakes.sitl_binary`), whose
processes and ports a signal or a timeout must leave behind none of."""

from __future__ import annotations

import contextlib
import json
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from launcher.runner import sitl
from swarmd import eventlog as el
from swarmd.core.messages import DroneId
from swarmd.geodesy import enu_to_geodetic, geodetic_to_enu
from swarmd.mission import load_manifest
from tests.fakes.arducopter import FakeArduCopter, FakeConfig
from tests.fakes.arducopter_tcp import StandinServer
from tests.fakes.sitl_binary import write_wrapper
from tests.integration.conftest import wait_until

SPEEDUP = 10.0
RUN_TIMEOUT_S = 300.0
DRONES = 5  # the conftest's mission


def swarm_run(mission: Path, *flags: str, timeout_s: float = RUN_TIMEOUT_S) -> int:
    argv = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--json", *flags]
    done = subprocess.run(argv, capture_output=True, timeout=timeout_s, check=False)
    return done.returncode


def results(mission: Path, name: str) -> Any:
    return json.loads((mission / "results" / name).read_text())


def records(mission: Path, drone: int, cls: type[el.Record]) -> list[Any]:
    entries = el.read_log(mission / "results" / "logs" / f"drone-{drone}.jsonl")
    return el.entries_of(entries, cls)


def free_block(count: int) -> int:
    """A base port whose every 10th port, `count` of them, is free on 127.0.0.1."""
    for _ in range(200):
        base = random.randrange(20000, 60000, 10)
        if all(sitl.port_free(base + 10 * i, socket.SOCK_STREAM) for i in range(count)):
            return base
    pytest.skip("no free block of ports")


@pytest.fixture
def standins(mission: Path) -> Iterator[list[StandinServer]]:
    """One stand-in per drone, at its launch point, on free ports 10 apart."""
    manifest = load_manifest(mission / "manifest.json")
    home = enu_to_geodetic(manifest.launch_enu_m, manifest.origin)
    config = FakeConfig(ekf_ready_s=20.0, speed_m_s=manifest.timing.cruise_speed_m_s, home=home)
    base = free_block(DRONES)
    with contextlib.ExitStack() as stack:
        yield [
            stack.enter_context(StandinServer(config, port=base + 10 * i, speedup=SPEEDUP))
            for i in range(DRONES)
        ]


def copters(servers: list[StandinServer]) -> list[FakeArduCopter]:
    out = [s.copter for s in servers]
    assert all(c is not None for c in out)
    return [c for c in out if c is not None]


def check_flown(mission: Path) -> None:
    """Every drone's log has its autopilot flying, then landing, and a track."""
    summary = results(mission, "summary.json")
    assert summary["success"], summary["outcome"]
    assert summary["config"]["vehicle"] == "ardupilot"
    for i in range(DRONES):
        states = [r.state for r in records(mission, i, el.VehicleState)]
        assert "flying" in states and states[-1] == "landing", states
        assert summary["tracks"][str(i)]["points"] >= 2
        assert summary["tracks"][str(i)]["flown_m"] > 50.0
    assert len(results(mission, "tracks.json")) == DRONES


@pytest.mark.integration
def test_swarm_run_attaches_to_autopilots_by_mavlink_base(
    mission: Path, standins: list[StandinServer]
) -> None:
    base = f"tcp:127.0.0.1:{standins[0].port}"
    assert swarm_run(mission, "--vehicle", "ardupilot", "--mavlink-base", base) == 0
    check_flown(mission)
    for copter in copters(standins):
        assert copter.record.modes[-1][1] == "LAND" and len(copter.record.setpoints) >= 2


@pytest.mark.integration
def test_a_mavlink_map_gives_each_drone_its_own_autopilot(
    mission: Path, standins: list[StandinServer], tmp_path: Path
) -> None:
    urls = {str(i): standins[DRONES - 1 - i].url for i in range(DRONES)}  # reversed
    vehicles = tmp_path / "vehicles.json"
    vehicles.write_text(json.dumps(urls))
    assert swarm_run(mission, "--vehicle", "ardupilot", "--mavlink-map", str(vehicles)) == 0
    check_flown(mission)
    processes = {p["name"]: p["argv"] for p in results(mission, "processes.json")}
    for i in range(DRONES):
        argv = processes[f"drone-{i}"]
        assert argv[argv.index("--mavlink") + 1] == urls[str(i)]
    # Each stand-in flew to the first point of the drone the map gave it to.
    origin = load_manifest(mission / "manifest.json").origin
    for i, copter in zip(reversed(range(DRONES)), copters(standins), strict=True):
        first_target = records(mission, i, el.Fly)[0].target_enu_m
        assert copter.record.setpoints, f"drone {i}'s autopilot got no target"
        lat_deg = copter.record.setpoints[0][3] / 1e7
        north_m = geodetic_to_enu(lat_deg, origin.lon_deg, origin.alt_m, origin)[1]
        assert north_m == pytest.approx(first_target[1], abs=1.0)


# ---- --sitl: the launcher starts the instances -----------------------------------------------


@pytest.fixture
def fake_sitl(tmp_path: Path) -> list[str]:
    """The --sitl flags of the fake binary (skips if SITL's fixed ports are in use)."""
    if not all(
        sitl.port_free(p, socket.SOCK_STREAM)
        for i in range(DRONES)
        for p in sitl.ports_of(DroneId(i))[0]
    ):
        pytest.skip("something on this machine holds the ports of SITL instances 0-4")
    binary = write_wrapper(tmp_path / "arducopter")
    defaults = tmp_path / "copter.parm"
    defaults.write_text("FRAME_CLASS 1\n")
    return ["--vehicle", "ardupilot", "--sitl", str(binary), "--sitl-defaults", str(defaults)]


def sitl_pids(mission: Path) -> list[int]:
    return [p["pid"] for p in results(mission, "processes.json") if p["role"] == "sitl"]


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def socket_inodes(port: int) -> set[str]:
    """The inodes of the sockets bound to local `port` (TCP or UDP, IPv4)."""
    inodes = set()
    for table in ("/proc/net/tcp", "/proc/net/udp"):
        for row in Path(table).read_text().splitlines()[1:]:
            fields = row.split()
            if int(fields[1].rsplit(":", 1)[1], 16) == port:
                inodes.add(fields[9])
    return inodes


def holders_in(directory: Path, ports: list[int]) -> list[str]:
    """Processes working under `directory` (ours: each SITL runs in its own) that hold
    one of `ports`. A port held by someone else's run on this machine is not ours."""
    inodes = {i for port in ports for i in socket_inodes(port)}
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            if not Path(os.readlink(proc / "cwd")).is_relative_to(directory):
                continue
            held = {os.readlink(fd) for fd in (proc / "fd").iterdir()}
            if {f"socket:[{i}]" for i in inodes} & held:
                found.append(f"pid {proc.name}")
    return found


def no_port_held_by_us(mission: Path) -> bool:
    ports = []
    for i in range(DRONES):
        tcp, udp = sitl.ports_of(DroneId(i))
        ports += [*tcp, udp]
    return holders_in(mission / "results", ports) == []


@pytest.mark.integration
def test_swarm_run_starts_one_sitl_per_drone_and_flies_it(
    mission: Path, fake_sitl: list[str]
) -> None:
    assert swarm_run(mission, *fake_sitl) == 0
    check_flown(mission)
    manifest = load_manifest(mission / "manifest.json")
    homes = sitl.homes(manifest)
    for i in range(DRONES):
        given = json.loads((mission / "results" / "sitl" / f"drone-{i}" / "argv.json").read_text())
        argv = given["argv"]
        assert given["cwd"] == str(mission / "results" / "sitl" / f"drone-{i}")
        flags = dict(zip(argv[1::2], argv[2::2], strict=False))  # after -w, flag value pairs
        assert (flags["-I"], flags["--sysid"], flags["--speedup"]) == (str(i), str(i + 1), "10")
        lat, lon, alt, _ = (float(x) for x in flags["--home"].split(","))
        assert (lat, lon) == pytest.approx(homes[i][:2], abs=1e-7)  # 1 cm
        assert alt == pytest.approx(homes[i][2], abs=0.01)
    assert len(sitl_pids(mission)) == DRONES
    assert all(gone(pid) for pid in sitl_pids(mission))
    assert no_port_held_by_us(mission)


@pytest.fixture(scope="module")
def long_mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The conftest's mission with 6 waypoints instead of 2: the same start-up, and a
    flight long enough that a deadline after take-off falls within it. The 2-waypoint
    mission flew in 13.6 s, start-up included, and one CI run finished it inside the
    12 s deadline (exit 0); this one takes 32.5 s, and takes off at the same 5 s."""
    out = tmp_path_factory.mktemp("long-mission")
    argv = ["-m", "launcher.cli", "plan", "--out", str(out), "--drones", str(DRONES)]
    argv += ["--dim", "2", "--waypoints", "6", "--seed", "11", "--faults", "0", "--force"]
    subprocess.run([sys.executable, *argv], check=True, capture_output=True, timeout=120)
    return out


@pytest.mark.integration
@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT", "timeout"])
def test_a_signal_or_a_timeout_leaves_no_sitl_and_no_held_port(
    long_mission: Path, fake_sitl: list[str], how: str
) -> None:
    mission = long_mission
    flags = [*fake_sitl, "--timeout", "12"] if how == "timeout" else fake_sitl
    shutil.rmtree(mission / "results", ignore_errors=True)  # an earlier test's log and pids
    argv = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--json", *flags]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        log = mission / "results" / "logs" / "drone-0.jsonl"
        wait_until(lambda: log.is_file() and '"flying"' in log.read_text(), 120.0, "a flight")
        pids = sitl_pids(mission)
        assert len(pids) == DRONES and not any(gone(pid) for pid in pids)
        assert not no_port_held_by_us(mission)  # the check sees the running instances' ports
        if how != "timeout":
            proc.send_signal(getattr(signal, how))
        code = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    expected = {"SIGTERM": 128 + signal.SIGTERM, "SIGINT": 128 + signal.SIGINT, "timeout": 1}
    assert code == expected[how]
    assert all(gone(pid) for pid in pids)
    assert no_port_held_by_us(mission)
    assert results(mission, "summary.json")["ended"] in ("interrupted", "deadline")
