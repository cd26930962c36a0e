"""The compose file of a mission (launcher.runner.compose, `swarm deploy compose`).

Checked on the document it writes: who mounts which clue and log, which network each
service is on, and what the files it stages look like. No Docker needed.
"""

from __future__ import annotations

import argparse
import json
import os
import stat
from pathlib import Path
from typing import Any

import pytest

from launcher.cli import run as run_cli
from launcher.cli import swarm
from launcher.planning.plan import PlanRequest, plan_mission, write_mission
from launcher.runner import compose
from launcher.runner.faults import Fault, Group, check_schedule
from swarmd.mission import Manifest, load_manifest

DRONES = 7


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mission")
    write_mission(out, plan_mission(PlanRequest(drones=DRONES, dim=2, seed=3, waypoints=2)))
    return out


def spec_of(mission: Path, *flags: str) -> tuple[Manifest, Any]:
    parser = argparse.ArgumentParser()
    run_cli.add_arguments(parser)
    args = parser.parse_args([str(mission), *flags])
    manifest = load_manifest(mission / "manifest.json")
    return manifest, run_cli.swarm_spec(args, manifest)


def document(mission: Path, *flags: str, faults: tuple[Fault, ...] = ()) -> dict[str, Any]:
    manifest, spec = spec_of(mission, *flags)
    schedule = check_schedule(faults, manifest, runner="containers") if faults else None
    plan = compose.ComposePlan.create(spec, manifest, schedule, image="geoswarm:test")
    return compose.document(plan, mission / "deploy")


def test_one_router_and_one_container_per_drone_on_one_network(mission: Path) -> None:
    services = document(mission, "--zombies", "2")["services"]
    assert set(services) == {"router", *(f"drone-{i}" for i in range(DRONES))}
    roles = [s["labels"]["org.geoswarm.role"] for s in services.values()]
    assert roles.count("zombie") == 2 and roles.count("drone") == DRONES - 2
    for name, service in services.items():
        assert service["networks"] == ["mission"] and "network_mode" not in service
        assert service["user"] != "0:0" and service["init"] is True
        if name != "router":
            assert service["command"][-2:] == ["--zenoh-connect", "tcp/router:7447"]
            assert service["depends_on"] == {"router": {"condition": "service_healthy"}}
            assert service["restart"] == "no"  # a crashed drone stays down
    assert services["router"]["restart"] == "on-failure"
    assert "healthcheck" in services["router"] and "stop_grace_period" in services["drone-0"]


def test_each_clue_and_log_is_mounted_for_its_own_drone_alone(mission: Path) -> None:
    doc = document(mission, "--zombies", "2")
    for i in range(DRONES):
        clue = f"drone-{i}-clue"
        holders = [n for n, s in doc["services"].items() if clue in s.get("secrets", [])]
        assert holders == [f"drone-{i}"]
        log = f"../results/logs/drone-{i}.jsonl:/logs/drone-{i}.jsonl"
        assert [n for n, s in doc["services"].items() if log in s.get("volumes", [])] == holders
        assert doc["secrets"][f"drone-{i}-clue"] == {"file": f"./secrets/drone-{i}.json"}
    for name, service in doc["services"].items():
        if name != "router":
            assert "../manifest.json:/mission/manifest.json:ro" in service["volumes"]


def test_a_partition_lays_the_swarm_out_in_sites(mission: Path) -> None:
    groups = (Group("big", (0, 1, 2, 3, 4)), Group("small", (5, 6)))
    doc = document(mission, faults=(Fault("partition", at_s=1.0, groups=groups),))
    services = doc["services"]
    assert set(doc["networks"]) == {"site-big", "site-small", "backbone"}
    assert services["router-big"]["networks"] == ["site-big", "backbone"]
    assert services["router-small"]["command"][-2:] == ["--connect", "tcp/router-big:7447"]
    assert services["drone-6"]["networks"] == ["site-small"]
    assert services["drone-6"]["command"][-1] == "tcp/router-small:7447"
    assert services["drone-0"]["depends_on"] == {"router-big": {"condition": "service_healthy"}}


def test_net_admin_only_where_netem_needs_it(mission: Path) -> None:
    netem = Fault("netem", at_s=0.0, drones=(1, 4), delay_ms=100.0)
    services = document(mission, faults=(netem,))["services"]
    assert sorted(n for n, s in services.items() if "cap_add" in s) == ["drone-1", "drone-4"]
    assert services["drone-1"]["cap_add"] == ["NET_ADMIN"]


def test_write_stages_private_clue_copies_and_empty_logs(mission: Path) -> None:
    manifest, spec = spec_of(mission)
    plan = compose.ComposePlan.create(spec, manifest, None, image="geoswarm:test")
    (spec.log_dir).mkdir(parents=True, exist_ok=True)
    (spec.log_dir / "drone-0.jsonl").write_text("an old run\n")
    path = compose.write(plan)
    assert path == mission / "deploy" / "docker-compose.yml"
    text = path.read_text()
    assert text.startswith("services:\n  router:\n") and '"no"' in text
    for i in range(DRONES):
        copy = mission / "deploy" / "secrets" / f"drone-{i}.json"
        assert copy.read_bytes() == (mission / "clues" / f"drone-{i}.json").read_bytes()
        assert stat.S_IMODE(copy.stat().st_mode) == 0o400
        log = spec.log_dir / f"drone-{i}.jsonl"
        assert log.read_text() == ""
        expected = plan.owner or (os.getuid(), os.getgid())
        assert (copy.stat().st_uid, log.stat().st_uid) == (expected[0], expected[0])
    uid = int(plan.user.split(":")[0])
    assert uid != 0 and (uid == os.getuid() or os.getuid() == 0)


def test_the_compose_command_writes_the_file_and_refuses_bad_input(
    mission: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "elsewhere" / "swarm.yml"
    assert swarm.main(["deploy", "compose", str(mission), "--zombies", "1", "--out", str(out)]) == 0
    assert f"compose file: {out}" in capsys.readouterr().out
    assert "../../" in out.read_text()  # paths relative to the file, wherever it is
    bad = tmp_path / "faults.json"
    bad.write_text(json.dumps({"faults": [{"kind": "kill", "drones": [99], "at_s": 1}]}))
    assert swarm.main(["deploy", "compose", str(mission), "--faults", str(bad)]) == 2
    assert "no such drone" in capsys.readouterr().err
    assert swarm.main(["deploy", "compose", str(tmp_path)]) == 2
    assert "no manifest.json" in capsys.readouterr().err
