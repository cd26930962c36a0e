"""`swarm run DIR --outsiders FILE`: a bad schedule is refused before anything starts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from launcher import cli


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run-outsiders") / "m"
    argv = ["plan", "--out", str(out), "--drones", "5", "--dim", "2", "--waypoints", "1"]
    assert cli.main([*argv, "--faults", "0", "--seed", "2"]) == 0
    return out


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ({"outsiders": [{"mode": "flood", "rate": 5}]}, "unknown key(s) rate"),
        ({"outsiders": [{"mode": "wiretap"}]}, "mode must be one of"),
        ({"attackers": []}, "unknown key(s) attackers"),
        (None, "no such file"),
    ],
)
def test_a_bad_schedule_exits_2_with_one_line_and_starts_nothing(
    mission: Path,
    tmp_path: Path,
    content: object,
    words: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    schedule = tmp_path / "outsiders.json"
    if content is not None:
        schedule.write_text(json.dumps(content))
    assert cli.main(["run", str(mission), "--outsiders", str(schedule)]) == 2
    err = capsys.readouterr().err
    assert words in err and err.strip().count("\n") == 0
    assert not (mission / "results" / "processes.json").exists()
