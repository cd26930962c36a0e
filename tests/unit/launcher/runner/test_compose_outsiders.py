"""Outsiders in containers: each attacker a service with public files only. No Docker."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import pytest

from adversary import cli as adversary_cli
from launcher.cli import run as run_cli
from launcher.planning.plan import PlanRequest, plan_mission, write_mission
from launcher.runner import compose
from swarmd.mission import load_manifest

SCHEDULE = {
    "outsiders": [
        {"mode": "sniff"},
        {"mode": "flood", "name": "flood-1", "rate_hz": 5000, "keys": ["protocol", "rf"]},
    ]
}


@pytest.fixture
def mission(tmp_path: Path) -> Path:
    write_mission(tmp_path, plan_mission(PlanRequest(drones=5, dim=2, seed=3, waypoints=1)))
    (tmp_path / "outsiders.json").write_text(json.dumps(SCHEDULE))
    return tmp_path


def plan_of(mission: Path, *flags: str) -> compose.ComposePlan:
    parser = argparse.ArgumentParser()
    run_cli.add_arguments(parser)
    argv = [str(mission), "--containers", "--outsiders", str(mission / "outsiders.json")]
    args = parser.parse_args([*argv, *flags])
    manifest = load_manifest(mission / "manifest.json")
    spec = run_cli.swarm_spec(args, manifest)
    return compose.ComposePlan.create(spec, manifest, None, image="geoswarm:test")


def services(plan: compose.ComposePlan) -> dict[str, Any]:
    return dict(compose.document(plan, plan.mission_dir / "deploy")["services"])


@pytest.mark.parametrize("tls", [True, False])
def test_each_outsider_is_a_service_holding_nothing_secret(mission: Path, tls: bool) -> None:
    plan = plan_of(mission, *([] if tls else ["--no-tls"]))
    found = services(plan)
    assert {"outsider-sniff", "outsider-flood-1"} <= set(found)
    for name in ("outsider-sniff", "outsider-flood-1"):
        service = found[name]
        assert service["secrets"] == (["ca.pem"] if tls else [])  # the CA is public
        assert service["volumes"] == [
            "../manifest.json:/mission/manifest.json:ro",
            "../results/logs/outsiders:/logs",  # not the drones' logs
        ]
        assert service["labels"] == {compose.ROLE_LABEL: "outsider"}
        assert service["networks"] == [plan.sites[0].network]
        assert service["depends_on"] == {"router": {"condition": "service_healthy"}}
        command = service["command"]
        assert command[:2] == ["swarm-adversary", "outsider"]
        assert not {"--tls-cert", "--tls-key", "--stolen-clue", "--zenoh-config"} & set(command)
        assert ("--tls-ca" in command) == tls
        args = adversary_cli.build_parser().parse_args(command[1:])  # it parses as it runs
        assert args.stats == Path(f"/logs/{name}.json")
    flood = found["outsider-flood-1"]["command"]
    assert flood[flood.index("--rate") + 1] == "5000.0"
    assert flood[flood.index("--keys") + 1] == "protocol,rf"
    sniff = found["outsider-sniff"]["command"]
    assert sniff[sniff.index("--out") + 1] == "/logs/outsider-sniff.jsonl"


def test_write_gives_the_outsiders_a_fresh_folder_of_their_own(mission: Path) -> None:
    plan = plan_of(mission)
    folder = compose.outsider_logs(plan.spec.log_dir)
    folder.mkdir(parents=True)
    (folder / "outsider-sniff.json").write_text('{"an old run": true}')
    compose.write(plan)
    assert folder.is_dir() and list(folder.iterdir()) == []
    expected_uid = plan.owner[0] if plan.owner else folder.stat().st_uid
    assert folder.stat().st_uid == expected_uid


def test_without_outsiders_there_is_no_outsider_service(mission: Path) -> None:
    parser = argparse.ArgumentParser()
    run_cli.add_arguments(parser)
    args = parser.parse_args([str(mission), "--containers"])
    manifest = load_manifest(mission / "manifest.json")
    plan = compose.ComposePlan.create(
        run_cli.swarm_spec(args, manifest), manifest, None, image="geoswarm:test"
    )
    assert not [name for name in services(plan) if name.startswith("outsider")]
