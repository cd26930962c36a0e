"""`swarm run`'s vehicle flags (launcher.cli.run_vehicle, launcher.runner.vehicles):
every bad combination or file is one ConfigError before anything starts, and every
drone gets the swarmd flags of its own autopilot."""

from __future__ import annotations

import argparse
import json
import socket
from pathlib import Path

import pytest

from launcher.cli import run as run_cli
from launcher.cli import swarm
from launcher.cli.run_vehicle import vehicle_setup
from launcher.planning.plan import PlanRequest, plan_mission, write_mission
from launcher.runner import sitl
from launcher.runner.vehicles import READY_TIMEOUT_S, VehicleSetup
from swarmd.core.messages import DroneId
from swarmd.errors import ConfigError
from swarmd.mission import load_manifest, load_truth
from tests.unit.launcher.runner.test_sitl import fake_tree

DRONES = 5


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mission")
    write_mission(out, plan_mission(PlanRequest(drones=DRONES, dim=2, seed=3, waypoints=2)))
    return out


def setup_of(mission: Path, *flags: str, env: dict[str, str] | None = None) -> VehicleSetup:
    parser = argparse.ArgumentParser()
    run_cli.add_arguments(parser)
    args = parser.parse_args([str(mission), *flags])
    manifest = load_manifest(mission / "manifest.json")
    truth = load_truth(mission / "truth.json", manifest)
    return vehicle_setup(args, manifest, truth, mission, env or {})


def sitl_ports_free() -> bool:
    return all(
        sitl.port_free(p, socket.SOCK_STREAM)
        for i in range(DRONES)
        for p in sitl.ports_of(DroneId(i))[0]
    )


@pytest.mark.parametrize(
    ("flags", "problem"),
    [
        (["--sitl", "x"], "--sitl needs --vehicle ardupilot"),
        (["--mavlink-base", "tcp:127.0.0.1:5760"], "--mavlink-base needs --vehicle ardupilot"),
        (["--on-finish", "rtl"], "--on-finish needs --vehicle ardupilot"),
        (["--vehicle", "ardupilot"], "needs --sitl PATH (or $GEOSWARM_ARDUCOPTER), --mavlink-base"),
        (["--vehicle", "ardupilot", "--sitl", "x", "--mavlink-base", "tcp:h:1"],
         "--sitl and --mavlink-base exclude each other"),
        (["--vehicle", "ardupilot", "--mavlink-base", "tcp:h:1", "--mavlink-map", "m.json"],
         "--mavlink-base and --mavlink-map exclude each other"),
        (["--vehicle", "ardupilot", "--mavlink-base", "tcp:h:1", "--sitl-defaults", "c.parm"],
         "--sitl-defaults goes with --sitl, not --mavlink-base"),
        (["--vehicle", "ardupilot", "--sitl", "/nonexistent/arducopter"],
         "--sitl /nonexistent/arducopter: no such file"),
        (["--vehicle", "ardupilot", "--mavlink-base", "serial:/dev/x"],
         "--mavlink-base serial:/dev/x: expected tcp:HOST:PORT"),
        (["--vehicle", "ardupilot", "--mavlink-base", "tcp:127.0.0.1:65500"],
         "5 drones need ports 65500..65540 (step 10), beyond 65535"),
        (["--vehicle", "ardupilot", "--mavlink-base", "tcp:h:1", "--altitude-m", "2"],
         "--altitude-m must be at least 5.0 m"),
        (["--vehicle", "ardupilot", "--mavlink-base", "tcp:h:1", "--ready-timeout", "0"],
         "--ready-timeout must be a positive number"),
        (["--gcs", "udp:127.0.0.1:14550"], "--gcs udp:127.0.0.1:14550: expected udpout:HOST:PORT"),
    ],
)  # fmt: skip
def test_bad_vehicle_flags_are_one_config_error(
    mission: Path, flags: list[str], problem: str
) -> None:
    with pytest.raises(ConfigError) as caught:
        setup_of(mission, *flags)
    assert problem in str(caught.value)
    assert not (mission / "results" / "sitl").exists()


def test_a_mavlink_base_steps_by_10_and_every_drone_gets_its_flags(mission: Path) -> None:
    setup = setup_of(
        mission, "--vehicle", "ardupilot", "--mavlink-base", "tcp:127.0.0.1:6000",
        "--on-finish", "rtl", "--altitude-m", "30", "--gcs", "udpout:127.0.0.1:14550",
    )  # fmt: skip
    assert setup.urls == tuple(f"tcp:127.0.0.1:{6000 + 10 * i}" for i in range(DRONES))
    assert setup.sitl is None
    assert setup.flags(DroneId(2)) == [
        "--gcs", "udpout:127.0.0.1:14550",
        "--vehicle", "ardupilot", "--mavlink", "tcp:127.0.0.1:6020", "--on-finish", "rtl",
        "--altitude-m", "30.0", "--ready-timeout", repr(READY_TIMEOUT_S),
    ]  # fmt: skip


def test_a_kinematic_run_passes_only_the_gcs(mission: Path) -> None:
    assert setup_of(mission).flags(DroneId(0)) == []
    gcs = setup_of(mission, "--gcs", "udpout:127.0.0.1:14550")
    assert gcs.flags(DroneId(4)) == ["--gcs", "udpout:127.0.0.1:14550"]


def write_map(tmp_path: Path, content: object) -> Path:
    path = tmp_path / "vehicles.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


GOOD_MAP = {str(i): f"udpin:0.0.0.0:{14550 + i}" for i in range(DRONES)}


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        ("{not json", "not JSON"),
        ([1, 2], 'expected an object {"0": "URL", ...}'),
        ({k: v for k, v in GOOD_MAP.items() if k != "3"}, "no URL for drone 3"),
        (GOOD_MAP | {"7": "tcp:h:1"}, "no drone '7' (ids 0..4)"),
        (GOOD_MAP | {"1": 5760}, "drone 1's URL is not a string"),
        (GOOD_MAP | {"2": "flight.tlog"}, "drone 2: --mavlink flight.tlog: a log file"),
        (GOOD_MAP | {"4": GOOD_MAP["0"]}, "udpin:0.0.0.0:14550 is given to more than one drone"),
    ],
)
def test_a_bad_mavlink_map_is_refused(
    mission: Path, tmp_path: Path, content: object, problem: str
) -> None:
    path = write_map(tmp_path, content)
    with pytest.raises(ConfigError, match="--mavlink-map") as caught:
        setup_of(mission, "--vehicle", "ardupilot", "--mavlink-map", str(path))
    assert problem in str(caught.value)


def test_a_good_mavlink_map_gives_each_drone_its_url(mission: Path, tmp_path: Path) -> None:
    path = write_map(tmp_path, GOOD_MAP)
    setup = setup_of(mission, "--vehicle", "ardupilot", "--mavlink-map", str(path))
    assert setup.urls == tuple(GOOD_MAP[str(i)] for i in range(DRONES))


def test_the_environment_names_the_sitl_binary(mission: Path, tmp_path: Path) -> None:
    if not sitl_ports_free():
        pytest.skip("something on this machine holds SITL instances 0-4's ports")
    binary = fake_tree(tmp_path)
    setup = setup_of(mission, "--vehicle", "ardupilot", env={"GEOSWARM_ARDUCOPTER": str(binary)})
    assert setup.sitl is not None and setup.sitl.binary == binary.resolve()
    assert setup.sitl.defaults == tmp_path / "ardupilot" / sitl.DEFAULTS_IN_TREE
    assert setup.sitl.speedup == 10.0  # swarm run's default --time-scale
    assert setup.urls[3] == "tcp:127.0.0.1:5790"


def test_swarm_run_refuses_a_missing_binary_before_starting_anything(
    mission: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", str(mission), "--vehicle", "ardupilot", "--sitl", "/nonexistent/arducopter"]
    assert swarm.main(argv) == 2
    err = capsys.readouterr().err
    assert err == "swarm run: error: --sitl /nonexistent/arducopter: no such file\n"
    assert not (mission / "results").exists()
