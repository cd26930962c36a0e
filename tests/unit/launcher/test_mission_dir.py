"""The launcher's checks of a mission directory, and a summary that counts only drones
that flew."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from launcher.cli.run import own_log
from launcher.mission_dir import check_writable, load_mission_dir
from launcher.planning.output import write_mission
from launcher.planning.plan import PlanRequest, plan_mission
from launcher.results.logs import DroneLog
from swarmd.core.messages import DroneId
from swarmd.errors import ConfigError, MissionError


@pytest.fixture(scope="module")
def planned_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mission")
    write_mission(out, plan_mission(PlanRequest(drones=7, dim=2, seed=0, waypoints=2)))
    return out


@pytest.fixture
def mission(planned_dir: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(planned_dir, tmp_path / "m"))


def test_a_good_mission_loads_every_clue_in_order(mission: Path) -> None:
    loaded = load_mission_dir(mission)
    assert [c.drone_id for c in loaded.clues] == list(range(7))


def test_another_drones_clue_in_a_file_is_refused(mission: Path) -> None:
    shutil.copy(mission / "clues" / "drone-3.json", mission / "clues" / "drone-5.json")
    with pytest.raises(MissionError, match=r"drone-5.json: holds drone 3's clue, not drone 5's"):
        load_mission_dir(mission)


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda p: p.write_bytes(p.read_bytes()[:100]), "not valid json"),
        (lambda p: p.write_bytes(b"\xff\x00garbage"), "drone-2"),
        (lambda p: p.unlink(), "missing"),
        (lambda p: p.write_text("[]"), "expected an object"),
    ],
)
def test_a_damaged_clue_is_refused(mission: Path, damage: object, message: str) -> None:
    damage(mission / "clues" / "drone-2.json")  # type: ignore[operator]
    with pytest.raises(MissionError, match=message):
        load_mission_dir(mission)


def test_a_clue_of_another_mission_is_refused(mission: Path, tmp_path: Path) -> None:
    other = tmp_path / "other"
    write_mission(other, plan_mission(PlanRequest(drones=7, dim=2, seed=5, waypoints=2)))
    shutil.copy(other / "clues" / "drone-1.json", mission / "clues" / "drone-1.json")
    with pytest.raises(MissionError, match=r"drone-1\.json"):
        load_mission_dir(mission)


def test_a_log_of_another_drone_or_mission_does_not_count() -> None:
    impostor = DroneLog(drone=DroneId(3), mission_id="m1", started_wall=1.0, finished=True)
    assert not own_log(impostor, DroneId(5), "m1").finished
    stranger = DroneLog(drone=DroneId(5), mission_id="m2", started_wall=1.0, finished=True)
    assert not own_log(stranger, DroneId(5), "m1").finished
    never_started = DroneLog(drone=DroneId(5), finished=True)
    assert not own_log(never_started, DroneId(5), "m1").finished
    own = DroneLog(drone=DroneId(5), mission_id="m1", started_wall=1.0, finished=True)
    assert own_log(own, DroneId(5), "m1").finished
    silent = own_log(DroneLog(), DroneId(4), "m1")  # no line yet: still names its drone
    assert silent.drone == 4 and not silent.finished


def test_check_writable_refuses_a_path_below_a_file(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(ConfigError, match="cannot write there"):
        check_writable(tmp_path / "f" / "results", "results directory")
    check_writable(tmp_path / "new" / "results", "results directory")
    assert list((tmp_path / "new" / "results").iterdir()) == []
