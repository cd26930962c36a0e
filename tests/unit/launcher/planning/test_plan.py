"""The planner: files, formats, spread, certificate, refusals and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from launcher.cli import main
from launcher.planning.certificate import max_fault_budget
from launcher.planning.plan import PlanRequest, plan_mission, spread_units, write_mission
from swarmd.errors import MissionError, PlanningError
from swarmd.mission import load_clue, load_manifest, load_truth


@pytest.fixture(scope="module")
def mission_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mission")
    assert (
        main(
            [
                "plan",
                "--out",
                str(out),
                "--drones",
                "13",
                "--dim",
                "3",
                "--waypoints",
                "3",
                "--seed",
                "4",
            ]
        )
        == 0
    )
    return out


def test_plan_writes_public_secret_and_truth_files(mission_dir: Path) -> None:
    manifest = load_manifest(mission_dir / "manifest.json")
    truth = load_truth(mission_dir / "truth.json", manifest)
    assert (manifest.drones, manifest.dim, manifest.waypoints) == (13, 3, 3)
    assert manifest.threshold == manifest.fault_budget + manifest.m_star + 1
    assert manifest.drones > 2 * manifest.fault_budget + manifest.m_star + manifest.slack
    clue_files = sorted((mission_dir / "clues").glob("drone-*.json"))
    assert len(clue_files) == 13
    assert all(p.stat().st_mode & 0o077 == 0 for p in clue_files)  # secrets are private
    assert not list(mission_dir.rglob(".*"))  # no temporary files left behind
    clue = json.loads(clue_files[0].read_text())
    assert set(clue) == {
        "format",
        "mission_id",
        "drone_id",
        "private_key",
        "steps",
        "authority_key",
    }
    assert clue["authority_key"] == manifest.authority_key  # the pin
    assert set(clue["steps"][0]) == {"offset_enu_m"}
    assert len(truth.waypoints_enu_m) == 3


def test_clues_put_every_drone_on_the_hidden_sphere(mission_dir: Path) -> None:
    manifest = load_manifest(mission_dir / "manifest.json")
    truth = load_truth(mission_dir / "truth.json", manifest)
    clues = [load_clue(mission_dir / "clues" / f"drone-{i}.json", manifest) for i in range(13)]
    previous = [manifest.launch_enu_m, *truth.waypoints_enu_m[:-1]]
    for s, step in enumerate(truth.steps):
        points = np.array([np.add(previous[s], c.steps[s].offset_enu_m) for c in clues])
        dist = np.linalg.norm(points - step.centre_enu_m, axis=1)
        np.testing.assert_allclose(dist, step.radius_m, rtol=1e-9)
        q = np.add(step.centre_enu_m, step.radius_m * np.array(manifest.steps[s].direction))
        np.testing.assert_allclose(q, truth.waypoints_enu_m[s], atol=1e-6)


def test_3d_layout_spreads_elevations_and_never_forms_a_ring() -> None:
    units = spread_units(40, 3, 45.0, np.random.default_rng(0))
    np.testing.assert_allclose(np.linalg.norm(units, axis=1), 1.0)
    elevation = np.degrees(np.arcsin(units[:, 2]))
    assert elevation.max() >= 20 and elevation.min() <= -20 and elevation.max() <= 45
    assert len(np.unique(np.round(elevation, 3))) == 40
    angles = np.sort(np.arctan2(*spread_units(12, 2, 45.0, np.random.default_rng(1)).T[::-1]))
    np.testing.assert_allclose(np.diff(angles), 2 * np.pi / 12, atol=1e-9)


def test_requested_budget_raises_radius_or_refuses_with_what_works() -> None:
    small = plan_mission(PlanRequest(drones=21, dim=3, seed=1, waypoints=2))
    bigger = plan_mission(
        PlanRequest(drones=21, dim=3, seed=1, waypoints=2, faults=small.manifest.fault_budget + 1)
    )
    assert bigger.manifest.fault_budget == small.manifest.fault_budget + 1
    assert max(s.radius_m for s in bigger.truth.steps) > max(s.radius_m for s in small.truth.steps)
    with pytest.raises(PlanningError, match=r"largest certified budget is f = \d+.*--faults"):
        plan_mission(PlanRequest(drones=21, dim=3, seed=1, waypoints=2, faults=9))


def test_fault_budget_formula() -> None:
    assert max_fault_budget(21, 3, 0) == 8  # the paper's n > 2f + d
    assert max_fault_budget(21, 3, 1) == 8
    assert max_fault_budget(20, 3, 0) == 8
    assert max_fault_budget(4, 3, 0) == 0


def test_manifest_tampering_and_unknown_keys_are_refused(mission_dir: Path, tmp_path: Path) -> None:
    data = json.loads((mission_dir / "manifest.json").read_text())
    data["fault_budget"] += 1
    data["threshold"] += 1
    (tmp_path / "tampered.json").write_text(json.dumps(data))
    with pytest.raises(MissionError, match="signature"):
        load_manifest(tmp_path / "tampered.json")
    data = json.loads((mission_dir / "manifest.json").read_text())
    data["timing"]["comit_timeout_s"] = 3
    (tmp_path / "typo.json").write_text(json.dumps(data))
    with pytest.raises(MissionError, match="comit_timeout_s"):
        load_manifest(tmp_path / "typo.json")
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(MissionError, match="not valid"):
        load_manifest(tmp_path / "junk.json")


def test_clue_from_another_drone_key_is_refused(mission_dir: Path, tmp_path: Path) -> None:
    manifest = load_manifest(mission_dir / "manifest.json")
    clue = json.loads((mission_dir / "clues" / "drone-0.json").read_text())
    clue["drone_id"] = 1
    (tmp_path / "c.json").write_text(json.dumps(clue))
    with pytest.raises(MissionError, match="does not match"):
        load_clue(tmp_path / "c.json", manifest)


def test_path_file_in_enu_and_geodetic(tmp_path: Path) -> None:
    enu = tmp_path / "enu.json"
    enu.write_text(json.dumps({"waypoints_enu_m": [[100, 0], [200, 50]]}))
    assert (
        main(
            [
                "plan",
                "--out",
                str(tmp_path / "a"),
                "--drones",
                "7",
                "--dim",
                "2",
                "--path",
                str(enu),
            ]
        )
        == 0
    )
    truth = json.loads((tmp_path / "a" / "truth.json").read_text())
    np.testing.assert_allclose(truth["waypoints_enu_m"], [[100, 0], [200, 50]], atol=1e-6)
    geo = tmp_path / "geo.json"
    geo.write_text(json.dumps({"waypoints_geodetic": [[46.5206, 6.6323, 410.0]]}))
    out = tmp_path / "b"
    assert main(["plan", "--out", str(out), "--drones", "7", "--dim", "3", "--path", str(geo)]) == 0
    north = json.loads((out / "truth.json").read_text())["waypoints_enu_m"][0][1]
    assert north == pytest.approx(100.0, abs=1.0)  # 0.0009° of latitude ≈ 100 m


@pytest.mark.parametrize(
    "flags",
    [
        ["--drones", "3", "--dim", "3"],
        ["--drones", "9", "--dim", "4"],
        ["--drones", "9", "--faults", "many"],
        ["--drones", "9", "--faults", "-1"],
        ["--drones", "9", "--origin", "1,2"],
        ["--drones", "9", "--launch", "0,nan,0"],
        ["--drones", "9", "--radius-min", "500", "--radius-max", "100"],
        ["--drones", "9", "--sigma", "-1"],
        ["--drones", "9", "--waypoints", "0"],
        ["--drones", "nine"],
    ],
)
def test_bad_flags_exit_2(
    flags: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["plan", "--out", str(tmp_path / "m"), *flags]) == 2
    assert "error" in capsys.readouterr().err
    assert not (tmp_path / "m" / "manifest.json").exists()


@pytest.mark.parametrize(
    "content",
    [
        "[]",
        "{}",
        '{"waypoints_enu_m": []}',
        '{"waypoints_enu_m": [[1, 2, 3]]}',
        '{"waypoints_enu_m": [["a", 1]]}',
        '{"waypoints_enu_m": [[1, 2]], "extra": 1}',
        "not json",
    ],
)
def test_bad_path_files_exit_2(content: str, tmp_path: Path) -> None:
    path = tmp_path / "p.json"
    path.write_text(content)
    assert (
        main(
            [
                "plan",
                "--out",
                str(tmp_path / "m"),
                "--drones",
                "7",
                "--dim",
                "2",
                "--path",
                str(path),
            ]
        )
        == 2
    )


def test_existing_mission_is_not_overwritten_without_force(mission_dir: Path) -> None:
    before = (mission_dir / "manifest.json").read_bytes()
    assert main(["plan", "--out", str(mission_dir), "--drones", "7"]) == 2
    assert (mission_dir / "manifest.json").read_bytes() == before


def test_write_mission_is_atomic_per_file(tmp_path: Path) -> None:
    planned = plan_mission(PlanRequest(drones=7, dim=2, seed=0, waypoints=1))
    write_mission(tmp_path, planned)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "authority.json",
        "clues",
        "manifest.json",
        "truth.json",
    ]
