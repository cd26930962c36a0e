"""`swarm sim DIR`, through `launcher.cli.main([...])`: exit codes and summary.json.

Exit 0 on success, 1 on a failed or aborted mission, 2 on bad usage or input. One small
mission (n = 9, d = 2, K = 2; budget f = 2, paper bound 3) is planned once with
`swarm plan`; tests that corrupt it work on a copy.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from launcher.cli import main

DRONES, DIM = 9, 2
STEP_KEYS = {
    "step",
    "true_waypoint_enu_m",
    "decided",
    "max_error_m",
    "median_error_m",
    "wrong_decisions",
    "inliers",
    "outliers",
    "exclusions",
    "decisions",
}


@pytest.fixture(scope="module")
def planned_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "mission"
    argv = ["plan", "--out", str(out), "--drones", str(DRONES), "--dim", str(DIM)]
    assert main([*argv, "--waypoints", "2", "--seed", "3"]) == 0
    return out


@pytest.fixture
def mission_dir(planned_dir: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "mission"
    shutil.copytree(planned_dir, copy)
    return copy


def budget(directory: Path) -> int:
    manifest = json.loads((directory / "manifest.json").read_text())
    assert isinstance(manifest["fault_budget"], int)
    return manifest["fault_budget"]


def summary(directory: Path) -> dict[str, Any]:
    document = json.loads((directory / "results" / "summary.json").read_text())
    assert isinstance(document, dict)
    return document


def test_a_good_run_exits_0_and_writes_the_documented_summary(
    mission_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    zombies = budget(mission_dir)
    argv = ["sim", str(mission_dir), "--zombies", str(zombies), "--strategy", "tangent"]
    assert main([*argv, "--seed", "4", "--json"]) == 0
    written = summary(mission_dir)
    assert json.loads(capsys.readouterr().out) == written
    assert written["success"] is True and written["outcome"] == "success"
    assert len(written["liars"]) == zombies
    assert isinstance(written["rejections"], dict)
    assert all(isinstance(v, int) for v in written["rejections"].values())
    honest = {str(d) for d in range(DRONES)} - {str(d) for d in written["liars"]}
    for step in written["steps"]:
        assert set(step) >= STEP_KEYS
        assert len(step["true_waypoint_enu_m"]) == DIM
        assert set(step["decisions"]) == honest  # every honest drone: a decision or null
        for decision in step["decisions"].values():
            assert decision is not None
            assert 0 <= decision["error_m"] <= written["error_bound_m"]
            assert len(decision["waypoint_enu_m"]) == DIM
        assert set(step["outliers"]) <= set(written["liars"])
        assert all(isinstance(i, int) for i in step["inliers"])
        assert all(len(pair) == 2 for pair in step["exclusions"])


def test_the_table_is_printed_without_json(
    mission_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["sim", str(mission_dir), "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "SUCCESS" in out and "summary.json" in out and "refused messages" in out


def test_an_equivocator_shows_in_the_exclusions(mission_dir: Path) -> None:
    argv = ["sim", str(mission_dir), "--zombies", "1", "--strategy", "equivocate"]
    assert main([*argv, "--loss", "0.0", "--json"]) == 0
    (liar,) = summary(mission_dir)["liars"]
    # It lies from step 0. Drones that decided fly on at once, so the proof comes from
    # the step-0 decisions they check while flying: in step 0 or step 1.
    first, second = (step["exclusions"] for step in summary(mission_dir)["steps"][:2])
    assert [liar, "equivocation"] in first + second


def test_an_over_budget_run_that_aborts_exits_1(mission_dir: Path) -> None:
    # Silent liars one over the budget: the honest reports alone are fewer than T.
    zombies = budget(mission_dir) + 1
    manifest = json.loads((mission_dir / "manifest.json").read_text())
    assert DRONES - zombies < manifest["threshold"]
    argv = ["sim", str(mission_dir), "--zombies", str(zombies), "--strategy", "withhold"]
    assert main([*argv, "--seed", "2", "--json"]) == 1
    written = summary(mission_dir)
    assert written["success"] is False and written["outcome"] == "aborted"
    assert written["wrong_decisions"] == 0 and written["aborted_at_steps"]
    assert any(d is None for step in written["steps"] for d in step["decisions"].values())


@pytest.mark.parametrize(
    "flags",
    [
        ["--zombies", "-1"],
        ["--zombies", str(DRONES + 1)],
        ["--zombies", "two"],
        ["--loss", "1.5"],
        ["--loss", "-0.1"],
        ["--loss", "0.05", "--burst", "0.5"],
        ["--loss", "0.05", "--burst", "nan"],
        ["--strategy", "bribe"],
        ["--from-step", "2"],
        ["--no-such-flag"],
    ],
)
def test_bad_flags_exit_2(
    mission_dir: Path, flags: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["sim", str(mission_dir), *flags]) == 2
    assert capsys.readouterr().err
    assert not (mission_dir / "results").exists()


def test_a_missing_mission_directory_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["sim", str(tmp_path / "nowhere")]) == 2
    assert "manifest.json" in capsys.readouterr().err


def test_no_arguments_at_all_exits_2() -> None:
    assert main(["sim"]) == 2


def test_a_corrupted_manifest_exits_2(mission_dir: Path) -> None:
    (mission_dir / "manifest.json").write_text('{"format": "geoswarm.manifest/1", ')
    assert main(["sim", str(mission_dir)]) == 2


def test_a_tampered_manifest_fails_its_signature_and_exits_2(
    mission_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = mission_dir / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest["error_bound_m"] *= 10  # a forger loosening the bound
    path.write_text(json.dumps(manifest))
    assert main(["sim", str(mission_dir)]) == 2
    assert "signature" in capsys.readouterr().err


def test_a_missing_clue_exits_2(mission_dir: Path) -> None:
    (mission_dir / "clues" / "drone-4.json").unlink()
    assert main(["sim", str(mission_dir)]) == 2
