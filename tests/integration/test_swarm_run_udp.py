"""`swarm run --transport udp`: every drone's link to Zenoh over UDP, on 127.0.0.1.

A mission flown with the router and with peers over udp/ links (loopback loses
nothing: this checks the links, not the loss; tests/docker/test_udp_loss.py flies
real packet loss), the compose file it writes, and the flag combinations refused
(UDP cannot carry TLS) with one line and exit 2 before anything starts.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from launcher import cli
from launcher.cli import run as run_cli
from launcher.runner import compose
from swarmd.errors import ConfigError
from swarmd.mission import load_manifest
from swarmd.transport import tls
from swarmd.transport.session_config import RX_LIMIT_BYTES, UDP_BATCH_BYTES, zenoh_config
from tests.integration.test_swarm_run import Runs, assert_safe, copy_mission, plan

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]


@pytest.fixture(scope="module")
def mission_2d(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return plan(tmp_path_factory.mktemp("m2d"), drones=7, dim=2, waypoints=2, faults=1, seed=1)


@pytest.fixture
def runs() -> Iterator[Runs]:
    started = Runs()
    try:
        yield started
    finally:
        started.cleanup()


def dialled(runs: Runs) -> set[str]:
    """The protocols every drone's command line dialled with --zenoh-connect."""
    found = set()
    for proc in runs.started[-1].processes():
        argv = proc["argv"]
        found |= {argv[i + 1].split("/")[0] for i, a in enumerate(argv) if a == "--zenoh-connect"}
    return found


@pytest.mark.parametrize("topology", ["router", "peer"])
def test_a_mission_flies_over_udp_links(
    topology: str, mission_2d: Path, tmp_path: Path, runs: Runs
) -> None:
    mission = copy_mission(mission_2d, tmp_path / topology)
    code, summary = runs.start(mission, "--transport", "udp", "--topology", topology).finish()
    assert code == 0, summary["outcome"]
    assert summary["success"] and summary["honest_finished"] == 7
    assert_safe(summary)
    assert summary["config"]["transport"] == "udp"
    assert dialled(runs) == {"udp"}


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--transport", "udp", "--tls"], "cannot carry TLS"),
        (["--transport", "udp", "--containers"], "add --no-tls"),
        (["--transport", "udp", "--containers", "--tls"], "cannot carry TLS"),
        (["--transport", "quic"], "invalid choice"),
    ],
)
def test_udp_with_tls_is_refused_before_anything_starts(
    flags: list[str], needle: str, mission_2d: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["run", str(mission_2d), *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err.splitlines()[-1] and "Traceback" not in err  # argparse: usage first
    assert not (mission_2d / "results" / "processes.json").exists()


def compose_document(mission: Path, *flags: str) -> dict[str, Any]:
    parser = argparse.ArgumentParser()
    run_cli.add_arguments(parser)
    args = parser.parse_args([str(mission), "--containers", *flags])
    manifest = load_manifest(mission / "manifest.json")
    spec = run_cli.swarm_spec(args, manifest)
    plan_ = compose.ComposePlan.create(spec, manifest, None, image="geoswarm:test")
    return compose.document(plan_, mission / "deploy")


def test_containers_over_udp_dial_the_router_on_udp_which_also_listens_on_tcp(
    mission_2d: Path,
) -> None:
    services = compose_document(mission_2d, "--transport", "udp", "--no-tls")["services"]
    router = services["router"]["command"]
    listens = [router[i + 1] for i, a in enumerate(router) if a == "--listen"]
    assert listens == ["tcp/0.0.0.0:7447", "udp/0.0.0.0:7447"]  # tcp/: the healthcheck
    for i in range(7):
        assert services[f"drone-{i}"]["command"][-2:] == ["--zenoh-connect", "udp/router:7447"]
        assert "--tls" not in services[f"drone-{i}"]["command"]


def test_deploy_compose_writes_udp_links_and_refuses_them_under_tls(
    mission_2d: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "compose.yml"
    argv = ["deploy", "compose", str(mission_2d), "--transport", "udp", "--out", str(out)]
    assert cli.main(argv) == 2
    assert capsys.readouterr().err.strip().endswith("add --no-tls") and not out.exists()
    assert cli.main([*argv, "--no-tls"]) == 0
    assert "udp/router:7447" in out.read_text()


def test_a_drone_on_udp_batches_one_datagram_per_frame_and_refuses_tls() -> None:
    def batch(endpoint: str) -> int:
        config = zenoh_config("client", connect=[endpoint])
        return int(config.get_json("transport/link/tx/batch_size"))

    assert batch("udp/10.0.0.1:7447") == UDP_BATCH_BYTES < 1472  # one IPv4 frame of 1500
    assert batch("tcp/10.0.0.1:7447") == RX_LIMIT_BYTES
    files = tls.TLSFiles(Path("ca.pem"), Path("drone-0.pem"), Path("drone-0.key"))
    with pytest.raises(ConfigError, match="cannot carry TLS"):
        zenoh_config("client", connect=["udp/10.0.0.1:7447"], tls_files=files)
