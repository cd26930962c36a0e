"""The mission authority is pinned by each drone's clue (issue 19 §3).

The attack: edit a planned manifest (no fault budget, a 500 m tolerance) and re-sign it
with a fresh key. Its signature verifies against the key it carries, so only the pin in
the clue can tell; `swarmd` and `swarm sim` must refuse it with one line and exit 2.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from launcher.cli.swarm import main as swarm_main
from launcher.planning.plan import PlanRequest, plan_mission, write_mission
from swarmd.cli import main as swarmd_main
from swarmd.config import to_mapping
from swarmd.crypto import Signer
from swarmd.errors import MissionError
from swarmd.mission import Manifest, check_authority, load_clue, load_manifest


@pytest.fixture
def mission(tmp_path: Path) -> Path:
    planned = plan_mission(PlanRequest(drones=5, dim=2, seed=7, waypoints=1, faults=1))
    write_mission(tmp_path, planned)
    return tmp_path


def resign(mission: Path, *, weaken: bool = True) -> None:
    """The attack: no fault budget and a 500 m tolerance (the threshold to match, so
    the manifest stays self-consistent), signed with a key of our own."""
    path = mission / "manifest.json"
    forged = load_manifest(path)
    if weaken:
        forged = dataclasses.replace(
            forged, fault_budget=0, threshold=forged.m_star + 1, tolerance_m=500.0
        )
    path.write_text(json.dumps(to_mapping(forged.signed_by(Signer.generate()))))


def clue_path(mission: Path, drone: int = 0) -> Path:
    return mission / "clues" / f"drone-{drone}.json"


def test_a_planned_clue_pins_its_manifest(mission: Path) -> None:
    manifest = load_manifest(mission / "manifest.json")
    clue = load_clue(clue_path(mission), manifest)
    assert clue.authority_key == manifest.authority_key


def test_a_resigned_manifest_loads_alone_but_not_with_a_clue(mission: Path) -> None:
    resign(mission)
    forged = load_manifest(mission / "manifest.json")  # self-consistent: it verifies
    assert (forged.fault_budget, forged.tolerance_m) == (0, 500.0)
    with pytest.raises(MissionError, match="not signed by the mission authority"):
        load_clue(clue_path(mission), forged)


def test_an_unchanged_manifest_resigned_by_another_key_is_refused(mission: Path) -> None:
    resign(mission, weaken=False)
    with pytest.raises(MissionError, match="not signed by the mission authority"):
        load_clue(clue_path(mission), load_manifest(mission / "manifest.json"))


def test_a_manifest_claiming_the_pinned_key_with_a_bad_signature_is_refused(
    mission: Path,
) -> None:
    manifest = load_manifest(mission / "manifest.json")
    tampered: Manifest = dataclasses.replace(manifest, tolerance_m=500.0)  # signature kept
    with pytest.raises(MissionError, match="not signed"):
        check_authority(tampered, manifest.authority_key, "clue")


def test_a_clue_of_the_older_format_is_refused_with_a_replan_line(mission: Path) -> None:
    path = clue_path(mission)
    old = json.loads(path.read_text())
    del old["authority_key"]
    old["format"] = "geoswarm.clue/1"
    path.write_text(json.dumps(old))
    with pytest.raises(MissionError, match="re-plan the mission"):
        load_clue(path, load_manifest(mission / "manifest.json"))


def test_a_current_clue_without_its_pin_is_refused(mission: Path) -> None:
    path = clue_path(mission)
    clue = json.loads(path.read_text())
    del clue["authority_key"]
    path.write_text(json.dumps(clue))
    with pytest.raises(MissionError, match="pins no mission authority"):
        load_clue(path, load_manifest(mission / "manifest.json"))


def test_a_pin_that_is_no_key_is_refused_by_name(mission: Path) -> None:
    with pytest.raises(MissionError, match="authority_key"):
        check_authority(load_manifest(mission / "manifest.json"), "zz", "clue")


def test_swarmd_refuses_the_resigned_manifest_with_exit_2(
    mission: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    resign(mission)
    argv = ["--manifest", str(mission / "manifest.json"), "--clue", str(clue_path(mission))]
    assert swarmd_main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not signed by the mission authority" in err


def test_swarm_sim_refuses_the_resigned_manifest_with_exit_2(
    mission: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    resign(mission)
    assert swarm_main(["sim", str(mission)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not signed by the mission authority" in err
    assert not (mission / "results").exists()  # nothing flown, nothing written


def test_swarm_sim_still_flies_the_planned_mission(mission: Path) -> None:
    assert swarm_main(["sim", str(mission), "--json"]) == 0
