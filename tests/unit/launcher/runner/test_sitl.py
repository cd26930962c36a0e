"""SITL instances (launcher.runner.sitl): ports, homes, the field under a 3-D mission,
the binary and defaults checks, and the exact command line. No SITL is started here."""

from __future__ import annotations

import math
import socket
from pathlib import Path

import pytest

from launcher.planning.plan import PlanRequest, plan_mission, write_mission
from launcher.runner import sitl
from swarmd.core.messages import DroneId
from swarmd.errors import ConfigError
from swarmd.geodesy import geodetic_to_enu
from swarmd.mission import Manifest, load_manifest, load_truth


def planned(tmp_path: Path, dim: int, drones: int = 5) -> Path:
    request = PlanRequest(drones=drones, dim=dim, seed=3, waypoints=2, faults=0)
    write_mission(tmp_path, plan_mission(request))
    return tmp_path


def manifest_of(directory: Path) -> Manifest:
    return load_manifest(directory / "manifest.json")


def fake_tree(tmp_path: Path) -> Path:
    """An ArduPilot tree with a built binary (a script) and its copter.parm."""
    binary = tmp_path / "ardupilot" / "build" / "sitl" / "bin" / "arducopter"
    binary.parent.mkdir(parents=True)
    binary.write_text("#!/bin/sh\nexit 0\n")
    binary.chmod(0o755)
    parm = tmp_path / "ardupilot" / sitl.DEFAULTS_IN_TREE
    parm.parent.mkdir(parents=True)
    parm.write_text("FRAME_CLASS 1\n")
    return binary


def test_the_ports_of_instance_i_step_by_10() -> None:
    assert sitl.ports_of(DroneId(0)) == ([5760, 5762, 5763], 5501)
    assert sitl.ports_of(DroneId(3)) == ([5790, 5792, 5793], 5531)
    assert (sitl.link_port(DroneId(2)), sitl.gcs_port(DroneId(2))) == (5780, 5782)


@pytest.mark.parametrize("count", [1, 2, 5, 9, 10, 100])
def test_launch_spots_are_apart_and_centred(count: int) -> None:
    spots = sitl.launch_offsets_m(count)
    assert len(set(spots)) == count
    nearest = min(
        (math.dist(a, b) for i, a in enumerate(spots) for b in spots[i + 1 :]), default=math.inf
    )
    assert nearest >= sitl.LAUNCH_SPACING_M
    side = math.ceil(math.sqrt(count))
    assert all(max(abs(e), abs(n)) <= side * sitl.LAUNCH_SPACING_M / 2 for e, n in spots)


def test_each_home_is_its_launch_spot_on_wgs84(tmp_path: Path) -> None:
    manifest = manifest_of(planned(tmp_path, dim=2))
    homes = sitl.homes(manifest)
    assert len(homes) == manifest.drones
    a = manifest.launch_enu_m
    for (lat, lon, alt, heading), (de, dn) in zip(homes, sitl.launch_offsets_m(5), strict=True):
        e, n, u = geodetic_to_enu(lat, lon, alt, manifest.origin)
        assert (e, n, u) == pytest.approx((a[0] + de, a[1] + dn, 0.0), abs=1e-6)
        assert heading == 0.0


def test_a_3d_mission_gets_a_field_under_its_lowest_point(tmp_path: Path) -> None:
    directory = planned(tmp_path, dim=3)
    manifest = manifest_of(directory)
    truth = load_truth(directory / "truth.json", manifest)
    ground = sitl.ground_up_m(manifest, truth, directory / "clues")
    # The spheres reach below A here, so the field is lower than A ...
    lowest_sphere = min(s.centre_enu_m[2] - s.radius_m for s in truth.steps)
    assert lowest_sphere - sitl.CLEARANCE_M <= ground < manifest.launch_enu_m[2]
    # ... and every home stands on it.
    for lat, lon, alt, _ in sitl.homes(manifest, ground):
        assert geodetic_to_enu(lat, lon, alt, manifest.origin)[2] == pytest.approx(ground)


def test_a_missing_or_unrunnable_binary_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"--sitl .*arducopter: no such file"):
        sitl.check_binary(tmp_path / "arducopter")
    binary = fake_tree(tmp_path)
    binary.chmod(0o644)
    with pytest.raises(ConfigError, match="not executable"):
        sitl.check_binary(binary)


def test_the_defaults_are_found_in_the_binary_source_tree(tmp_path: Path) -> None:
    binary = fake_tree(tmp_path)
    assert sitl.find_defaults(binary) == tmp_path / "ardupilot" / sitl.DEFAULTS_IN_TREE
    loose = tmp_path / "elsewhere" / "arducopter"
    loose.parent.mkdir()
    loose.write_text("")
    with pytest.raises(ConfigError, match="give --sitl-defaults FILE"):
        sitl.find_defaults(loose)


@pytest.mark.parametrize("kind", [socket.SOCK_STREAM, socket.SOCK_DGRAM])
def test_a_held_port_is_not_free(kind: socket.SocketKind) -> None:
    with socket.socket(socket.AF_INET, kind) as holder:
        holder.bind(("127.0.0.1", 0))
        if kind == socket.SOCK_STREAM:
            holder.listen(1)
        port = holder.getsockname()[1]
        assert not sitl.port_free(port, kind)
    assert sitl.port_free(port, kind)


def test_check_ports_names_the_busy_port() -> None:
    tcp, _ = sitl.ports_of(DroneId(0))
    if not all(sitl.port_free(p, socket.SOCK_STREAM) for p in tcp):
        pytest.skip("something on this machine holds SITL instance 0's ports")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as holder:
        holder.bind(("127.0.0.1", 5763))
        holder.listen(1)
        busy = "SITL instance 0 needs TCP port 5763, which is in use"
        with pytest.raises(ConfigError, match=busy):
            sitl.check_ports(1)


def test_the_command_line_and_the_parameter_overlay(tmp_path: Path) -> None:
    manifest = manifest_of(planned(tmp_path / "m", dim=2))
    binary = fake_tree(tmp_path)
    plan = sitl.SITLPlan(
        binary, Path("/p/copter.parm"), 10.0, ((46.5, 6.6, 400.0, 0.0), (46.25, 6.75, 401.5, 0.0)),
        manifest.timing.cruise_speed_m_s, tmp_path / "results" / "sitl",
    )  # fmt: skip
    assert plan.argv(DroneId(1)) == [
        str(binary), "-w", "-I", "1", "--sysid", "2", "--model", "+", "--speedup", "10",
        "--home", "46.2500000,6.7500000,401.50,0",
        "--defaults", f"/p/copter.parm,{tmp_path}/results/sitl/geoswarm.parm",
    ]  # fmt: skip
    assert plan.directory(DroneId(1)) == tmp_path / "results" / "sitl" / "drone-1"
    speed_cm_s = round(manifest.timing.cruise_speed_m_s * 100)
    overlay = dict(line.split() for line in plan.overlay().splitlines()[1:])
    assert overlay == {
        "WPNAV_SPEED": str(min(speed_cm_s, 2000)),
        "WPNAV_SPEED_UP": str(min(speed_cm_s, 1000)),
        "WPNAV_SPEED_DN": str(min(speed_cm_s, 500)),
    }


def test_a_relative_mission_directory_still_gives_every_instance_absolute_paths(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    manifest = manifest_of(planned(tmp_path / "m", dim=2))
    binary = fake_tree(tmp_path)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sitl, "check_ports", lambda drones: None)
    plan = sitl.SITLPlan.check(binary, None, manifest, 10.0, Path("m/results/sitl"))
    defaults = plan.argv(DroneId(0))[-1].split(",")
    assert all(Path(d).is_absolute() for d in defaults), defaults
    assert plan.directory(DroneId(0)) == tmp_path / "m" / "results" / "sitl" / "drone-0"
