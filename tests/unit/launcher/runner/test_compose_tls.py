"""The compose file under TLS (the containers' default): who gets which key. No Docker."""

from __future__ import annotations

import argparse
import stat
from pathlib import Path
from typing import Any

import pytest
from cryptography import x509

from launcher.cli import run as run_cli
from launcher.planning.plan import PlanRequest, plan_mission, write_mission
from launcher.runner import compose
from launcher.runner.faults import Fault, Group, check_schedule
from swarmd.errors import ConfigError
from swarmd.mission import load_manifest

DRONES = 5


@pytest.fixture
def mission(tmp_path: Path) -> Path:
    write_mission(tmp_path, plan_mission(PlanRequest(drones=DRONES, dim=2, seed=3, waypoints=1)))
    emitters = tmp_path / "emitters.json"
    jam = '{"emitter_id": "jam-1", "kind": "jam", "pos_enu_m": [900.0, 900.0], "range_m": 1.0}'
    emitters.write_text('{"emitters": [' + jam + "]}")
    return tmp_path


def plan_of(mission: Path, *flags: str, faults: tuple[Fault, ...] = ()) -> compose.ComposePlan:
    parser = argparse.ArgumentParser()
    run_cli.add_arguments(parser)
    args = parser.parse_args([str(mission), "--containers", *flags])
    manifest = load_manifest(mission / "manifest.json")
    spec = run_cli.swarm_spec(args, manifest)
    schedule = check_schedule(faults, manifest, runner="containers") if faults else None
    return compose.ComposePlan.create(spec, manifest, schedule, image="geoswarm:test")


def services(plan: compose.ComposePlan) -> dict[str, Any]:
    return dict(compose.document(plan, plan.mission_dir / "deploy")["services"])


def test_containers_use_tls_by_default_each_service_its_own_key(mission: Path) -> None:
    plan = plan_of(mission, "--zombies", "1", "--emitters", str(mission / "emitters.json"))
    assert plan.spec.tls_dir == (mission / "tls").resolve()
    found = services(plan)
    for i in range(DRONES):
        drone = found[f"drone-{i}"]
        assert drone["command"][-2:] == ["--tls", "/run/secrets"]
        assert drone["secrets"] == [f"drone-{i}-clue", "ca.pem", f"drone-{i}.pem", f"drone-{i}.key"]
    router = found["router"]
    assert router["command"][-4:] == [
        "--tls",
        "/run/secrets",
        "--manifest",
        "/mission/manifest.json",
    ]
    assert router["secrets"] == ["ca.pem", "router.pem", "router.key", "emitter-jam-1.pem"]
    emitter = found["emitter-jam-1"]
    credential = "emitter-jam-1-credential"  # its RF authorisation (swarmd.rfauth)
    assert emitter["secrets"] == [credential, "ca.pem", "emitter-jam-1.pem", "emitter-jam-1.key"]
    assert emitter["command"][-4:-2] == ["--credential", f"/run/secrets/{credential}"]
    assert emitter["command"][-2:] == ["--tls", "/run/secrets"]
    everything = [s for service in found.values() for s in service.get("secrets", [])]
    assert "ca.key" not in everything
    keys = [s for s in everything if s.endswith(".key")]
    assert len(keys) == len(set(keys))  # each key in one service alone


def test_write_stages_the_keys_privately_and_never_the_ca_key(mission: Path) -> None:
    plan = plan_of(mission)
    path = compose.write(plan)
    staged = path.parent / "secrets"
    assert not (staged / "ca.key").exists()
    for name in ("ca.pem", "router.key", "drone-0.key", "drone-4.pem"):
        copy = staged / name
        assert copy.read_bytes() == (mission / "tls" / name).read_bytes()
        assert stat.S_IMODE(copy.stat().st_mode) == 0o400
    assert 'ca.pem:\n    file: "./secrets/ca.pem"' in path.read_text()


def test_a_partition_gets_a_router_certificate_naming_every_site(mission: Path) -> None:
    groups = (Group("big", (0, 1, 2)), Group("small", (3, 4)))
    plan = plan_of(mission, faults=(Fault("partition", at_s=1.0, groups=groups),))
    compose.write(plan)
    cert = x509.load_pem_x509_certificate((mission / "tls" / "router.pem").read_bytes())
    sans = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert {"router-big", "router-small"} <= set(sans.get_values_for_type(x509.DNSName))
    assert services(plan)["router-small"]["command"][-6:-4] == ["--connect", "tcp/router-big:7447"]


def test_no_tls_opts_out_and_contradictions_are_refused(mission: Path) -> None:
    plan = plan_of(mission, "--no-tls")
    assert plan.spec.tls_dir is None and not (mission / "tls").exists()
    assert "--tls" not in services(plan)["drone-0"]["command"]
    with pytest.raises(ConfigError, match="contradict"):
        plan_of(mission, "--tls", "--no-tls")
