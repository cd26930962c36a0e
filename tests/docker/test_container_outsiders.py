"""`swarm run --containers --outsiders`: keyless attackers in containers of their own.

Open (`--no-tls`): a sniffer hears the mission and no position before its Reveal, a
forger's frames fail the MAC, and the mission completes. Under TLS (the containers'
default): every outsider is refused at connect. About 2 minutes once the image is built.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from tests.docker.conftest import Runs, assert_safe, copy_mission, plan

pytestmark = [pytest.mark.docker, pytest.mark.timeout(1200)]

ATTACKS = [{"mode": "sniff"}, {"mode": "forge", "rate_hz": 300}]


@pytest.fixture(scope="module")
def mission5(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return plan(tmp_path_factory.mktemp("m5"), drones=5, dim=2, waypoints=2, faults=1, seed=9)


def fly(runs: Runs, mission: Path, *flags: str) -> tuple[int, dict[str, Any]]:
    schedule = mission.parent / f"{mission.name}-outsiders.json"
    schedule.write_text(json.dumps({"outsiders": ATTACKS}))
    run = runs.start(mission, "--outsiders", str(schedule), *flags)
    return run.finish()


def stats_of(summary: dict[str, Any], name: str) -> dict[str, Any]:
    (report,) = [o for o in summary["outsider_attacks"] if o["planned"]["name"] == name]
    assert report["stats"] is not None, f"{name} wrote no stats"
    return dict(report["stats"])


def test_open_outsiders_hear_everything_and_fool_nobody(
    mission5: Path, tmp_path: Path, runs: Runs
) -> None:
    mission = copy_mission(mission5, tmp_path / "open")
    code, summary = fly(runs, mission, "--no-tls")
    assert code == 0 and summary["success"], summary["outcome"]
    assert_safe(summary)
    heard = stats_of(summary, "sniff")["eavesdropper"]
    assert heard["reveals_heard"] == 5 * 2 and heard["leaks_before_reveal"] == 0
    assert (mission / "results" / "logs" / "outsiders" / "outsider-sniff.jsonl").stat().st_size
    assert stats_of(summary, "forge")["sent"] > 0
    assert summary["outsiders"].get("bad_mac", 0) > 0  # refused apart from the insiders
    roles = {p["name"]: p["role"] for p in summary["processes"]}
    assert roles["outsider-sniff"] == roles["outsider-forge"] == "outsider"


def test_under_tls_every_outsider_is_refused_at_connect(
    mission5: Path, tmp_path: Path, runs: Runs
) -> None:
    mission = copy_mission(mission5, tmp_path / "tls")
    code, summary = fly(runs, mission)
    assert code == 0 and summary["success"], summary["outcome"]
    assert_safe(summary)
    for name in ("sniff", "forge"):
        stats = stats_of(summary, name)
        assert not stats["connected"] and stats["sent"] == 0, stats
