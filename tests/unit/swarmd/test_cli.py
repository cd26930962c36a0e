"""`swarmd` refuses bad input with one clear line and exit code 2 (no session is opened)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from launcher.planning.plan import PlanRequest, plan_mission, write_mission
from swarmd.cli import main
from swarmd.daemon import SystemRandomness


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mission")
    write_mission(out, plan_mission(PlanRequest(drones=4, dim=2, seed=5, waypoints=1, faults=0)))
    return out


def args(mission: Path, *extra: str, drone: int = 0) -> list[str]:
    base = ["--manifest", str(mission / "manifest.json")]
    return [*base, "--clue", str(mission / "clues" / f"drone-{drone}.json"), *extra]


def refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("swarmd: error: ") and err.count("\n") == 1, err
    return err


def test_missing_required_flags(capsys: pytest.CaptureFixture[str]) -> None:
    assert "--manifest" in refused([], capsys)


def test_unknown_flag(mission: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert "--warp" in refused(args(mission, "--warp"), capsys)


def test_missing_manifest_names_the_path(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = refused(["--manifest", str(tmp_path / "nope.json"), "--clue", "x.json"], capsys)
    assert "nope.json" in err and "no such file" in err


def test_corrupt_manifest(
    tmp_path: Path, mission: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "manifest.json"
    bad.write_text("{ not json")
    argv = ["--manifest", str(bad), "--clue", str(mission / "clues" / "drone-0.json")]
    assert "not valid json" in refused(argv, capsys)


def test_tampered_manifest_does_not_verify(
    tmp_path: Path, mission: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads((mission / "manifest.json").read_text())
    data["tolerance_m"] += 1.0
    bad = tmp_path / "manifest.json"
    bad.write_text(json.dumps(data))
    argv = ["--manifest", str(bad), "--clue", str(mission / "clues" / "drone-0.json")]
    assert "signature" in refused(argv, capsys)


def test_clue_of_another_mission(
    tmp_path: Path, mission: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = tmp_path / "other"
    write_mission(other, plan_mission(PlanRequest(drones=4, dim=2, seed=6, waypoints=1, faults=0)))
    argv = ["--manifest", str(mission / "manifest.json")]
    argv += ["--clue", str(other / "clues" / "drone-0.json")]
    assert "another mission" in refused(argv, capsys)


@pytest.mark.parametrize(
    ("flag", "value", "needle"),
    [
        ("--time-scale", "0", "--time-scale"),
        ("--time-scale", "nan", "--time-scale"),
        ("--time-scale", "fast", "invalid float"),
        ("--lease", "-1", "--lease"),
        ("--start-wait", "-3", "--start-wait"),
        ("--mode", "router", "--mode"),
        ("--vehicle", "warp", "unknown backend 'warp'"),
        ("--zenoh-connect", "bogus", "endpoint 'bogus' must be <protocol>/<address>"),
        ("--zenoh-listen", "/127.0.0.1:7447", "must be <protocol>/<address>"),
        ("--test-drop-fraction", "1.5", "--test-drop-fraction must be in [0, 1)"),
        ("--test-drop-fraction", "nan", "--test-drop-fraction must be in [0, 1)"),
    ],
)
def test_bad_values(
    mission: Path, flag: str, value: str, needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert needle in refused(args(mission, flag, value), capsys)


def test_missing_zenoh_config(mission: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert "no such file" in refused(args(mission, "--zenoh-config", "/nonexistent.json5"), capsys)


def test_invalid_zenoh_config(
    tmp_path: Path, mission: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "zenoh.json5"
    bad.write_text("{ mode: 'client', no_such_section: { x: 1 } }")
    assert "--zenoh-config" in refused(args(mission, "--zenoh-config", str(bad)), capsys)


def test_log_in_a_missing_directory(mission: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert "does not exist" in refused(args(mission, "--log", "/no/such/dir/d0.jsonl"), capsys)


@pytest.mark.parametrize("entry", ["swarmd.cli", "adversary.cli"])
def test_drone_processes_do_not_load_openssl(entry: str) -> None:
    # 3.3 MiB of every drone's resident set (swarmd.without_openssl); a fresh
    # interpreter, as the launcher starts them, since this one has hashlib already.
    probe = (
        f"import {entry}, hashlib, numpy.random, sys; numpy.random.default_rng(); "
        "hashlib.sha256(b'x'); print('libcrypto' in open('/proc/self/maps').read())"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_a_drone_never_loads_numpy_random() -> None:
    # 2.2-6.6 MiB of a drone's resident set (swarmd.core.randomness): its nonces, its
    # RANSAC draws (30 reports are too many for the exhaustive search) and its
    # vehicle's GNSS noise all come from elsewhere.
    probe = """
import sys
import numpy as np
import swarmd.cli
from swarmd.core.geometry import Solution, solve
from swarmd.daemon import SystemRandomness
from swarmd.vehicle.base import VehicleSpec, make_vehicle
angles = np.linspace(0.0, 6.0, 30)
points = np.column_stack([50 * np.cos(angles), 50 * np.sin(angles), 0.3 * angles])
rng = SystemRandomness()
result = solve(points, [0.0, 0.0, 1.0], tolerance_m=2.0, threshold=25, rng=rng)
assert isinstance(result, Solution) and result.method == "ransac", result
assert len(rng.bytes(16)) == 16
vehicle = make_vehicle("kinematic", VehicleSpec(0, 3, (0.0, 0.0, 0.0), 15.0, 1.0, 0.5, 7))
vehicle.goto((30.0, 0.0, 0.0))
assert any(type(e).__name__ == "Fix" for e in vehicle.poll(5.0))
print("numpy.random" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_system_randomness_draws_in_range_and_covers_it() -> None:
    draws = SystemRandomness().integers(3, 10, size=(500, 4))
    assert draws.shape == (500, 4) and draws.dtype == np.intp
    assert set(np.unique(draws).tolist()) == set(range(3, 10))
