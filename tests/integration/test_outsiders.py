"""`swarm run --outsiders FILE`: every outsider mode against a real 7-drone mission.

Each test flies the same small mission (7 drones, d = 2, 2 waypoints, f = 1) with
`swarm run DIR --json` as a subprocess, one outsider mode at a time, and checks what
the issue asks of the swarm: the mission completes, no honest drone decides wrong,
and what the outsider sent was refused and counted by reason in summary.json. The
outsider's own stats (in the summary) show that it connected and did send. Under
TLS (`swarm run --tls`) one run starts every mode at once: each is refused at
connect (stats `connected: false`, exit 1) and the mission completes.

Nothing is timed here: the figures (wall time and RSS against an undisturbed run,
the flood rate achieved) are benchmarks/outsiders.py's.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from launcher import cli

pytestmark = [pytest.mark.integration, pytest.mark.timeout(420)]

SCALE = "20"
RUN_S = 360.0  # wall deadline for one mission under attack, start-up included
FLOOD = {"mode": "flood", "rate_hz": 5000, "for_s": 20}


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("outsiders") / "m"
    argv = ["plan", "--out", str(out), "--drones", "7", "--dim", "2", "--waypoints", "2"]
    assert cli.main([*argv, "--faults", "1", "--seed", "5"]) == 0
    return out


@pytest.fixture
def fly(mission: Path, tmp_path: Path) -> Iterator[Any]:
    """fly(outsiders, *flags) -> (exit code, summary): one `swarm run` to its end."""
    started: list[subprocess.Popen[bytes]] = []

    def run(outsiders: list[dict[str, Any]], *flags: str) -> tuple[int, dict[str, Any]]:
        schedule = tmp_path / "outsiders.json"
        schedule.write_text(json.dumps({"outsiders": outsiders}))
        argv = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--json"]
        argv += ["--time-scale", SCALE, "--outsiders", str(schedule), *flags]
        with (tmp_path / "run.out").open("wb") as out:
            popen = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT,
                                     start_new_session=True)  # fmt: skip
        started.append(popen)
        code = popen.wait(timeout=RUN_S)
        summary = json.loads((mission / "results" / "summary.json").read_text())
        return code, summary

    try:
        yield run
    finally:
        for popen in started:
            if popen.poll() is None:
                os.killpg(popen.pid, signal.SIGKILL)
                popen.wait()


def outsider(summary: dict[str, Any], name: str) -> dict[str, Any]:
    (report,) = [o for o in summary["outsider_attacks"] if o["planned"]["name"] == name]
    assert report["stats"] is not None, f"{name} wrote no stats"
    return dict(report["stats"])


def assert_unharmed(code: int, summary: dict[str, Any]) -> None:
    """The issue's bar for every attack: the mission completes, nobody decides wrong."""
    assert code == 0, summary.get("outcome")
    assert summary["success"] and summary["wrong_decisions"] == 0
    assert summary["honest_finished"] == summary["honest_total"] == 7


def rejected(summary: dict[str, Any], *reasons: str) -> int:
    """Refusals for `reasons`, by insiders or (counted apart) outsiders."""
    apart = summary.get("outsiders", {})
    counts = [summary["rejections"], apart if isinstance(apart, dict) else {}]
    return sum(int(c.get(r, 0)) for c in counts for r in reasons)


def test_sniff_hears_every_reveal_and_no_position_before_it(fly: Any) -> None:
    code, summary = fly([{"mode": "sniff"}])
    assert_unharmed(code, summary)
    heard = outsider(summary, "sniff")["eavesdropper"]
    assert heard["reveals_heard"] == 7 * 2  # an open router hands an eavesdropper everything
    assert heard["drones_seen"] == list(range(7)) and heard["samples"]["telemetry"] > 0
    assert heard["leaks_before_reveal"] == 0, heard["leaks"]  # swarmd.disclosure holds


def test_replays_in_the_same_step_and_later_are_refused(fly: Any) -> None:
    code, summary = fly([{"mode": "replay", "rate_hz": 300}])
    assert_unharmed(code, summary)
    stats = outsider(summary, "replay")
    assert stats["replayed_same_step"] > 0 and stats["replayed_later"] > 0
    assert rejected(summary, "replay", "duplicate", "stale_step") > 0


def test_forgeries_under_real_ids_fail_the_mac(fly: Any) -> None:
    code, summary = fly([{"mode": "forge", "rate_hz": 300}])
    assert_unharmed(code, summary)
    assert outsider(summary, "forge")["sent"] > 0
    assert rejected(summary, "bad_mac") > 0


def test_garbage_is_refused_by_reason(fly: Any) -> None:
    code, summary = fly([{"mode": "garbage", "rate_hz": 1000}])
    assert_unharmed(code, summary)
    assert set(outsider(summary, "garbage")["by_family"]) == {"protocol", "rf", "telemetry"}
    assert rejected(summary, "malformed", "bad_version", "unknown_sender", "wrong_type") > 0
    assert rejected(summary, "bad_rf") > 0


def test_a_flood_harms_nobody(fly: Any) -> None:
    # A quarter of the 2 x 10^4/s, on a slower clock: this checks behaviour on
    # a loaded 2-core machine; the full rate's figures are benchmarks/outsiders.py's.
    code, summary = fly([FLOOD], "--time-scale", "5")
    stats = outsider(summary, "flood")
    assert stats["sent"] > 0 and set(stats["by_family"]) == {"protocol", "liveliness", "rf"}
    assert_unharmed(code, summary)


def test_impersonated_tokens_change_nothing(fly: Any) -> None:
    code, summary = fly([{"mode": "impersonate"}])
    assert_unharmed(code, summary)
    assert len(outsider(summary, "impersonate")["tokens"]) == 3


def test_fake_emitters_move_nobody(fly: Any) -> None:
    code, summary = fly([{"mode": "rf", "rate_hz": 500}])
    assert outsider(summary, "rf")["sent"] > 0
    assert_unharmed(code, summary)


def test_under_tls_every_outsider_is_refused_at_connect(fly: Any) -> None:
    modes = ["sniff", "replay", "forge", "garbage", "flood", "impersonate", "rf"]
    # A slower clock: seven more processes start on a loaded machine, and each must
    # be up and refused before the mission ends (their stats say so).
    code, summary = fly([{"mode": m} for m in modes], "--tls", "--time-scale", "8")
    assert_unharmed(code, summary)
    for mode in modes:
        stats = outsider(summary, mode)
        assert not stats["connected"] and stats["sent"] == 0, stats
    exits = {p["name"]: p["exit_code"] for p in summary["processes"] if p["role"] == "outsider"}
    assert exits == {f"outsider-{m}": 1 for m in modes}


def test_under_tls_a_stolen_certificate_reaches_only_its_own_keys(
    mission: Path, tmp_path: Path
) -> None:
    """A forger holding drone 3's certificate (not its clue) gets in, but the router's
    ACL lets it put under drone 3's keys alone: its forgeries claiming the six other
    ids never arrive, and those under 3's own keys still fail the MAC."""
    argv = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--json", "--tls"]
    argv += ["--time-scale", "8"]
    (mission / "results" / "processes.json").unlink(missing_ok=True)  # not the last run's
    with (tmp_path / "run.out").open("wb") as out:
        run = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    forger: subprocess.Popen[bytes] | None = None
    try:
        router = wait_for_router(mission, run)
        tls = mission / "tls"
        stats = tmp_path / "forge.json"
        forge = [sys.executable, "-m", "adversary.cli", "outsider", "forge", "--rate", "200"]
        forge += ["--for", "10", "--manifest", str(mission / "manifest.json")]
        forge += ["--stats", str(stats), "--zenoh-connect", router, "--tls-ca", str(tls / "ca.pem")]
        forge += ["--tls-cert", str(tls / "drone-3.pem"), "--tls-key", str(tls / "drone-3.key")]
        forger = subprocess.Popen(forge, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        assert forger.wait(timeout=120) == 0
        code = run.wait(timeout=RUN_S)
    finally:
        if forger is not None and forger.poll() is None:
            forger.kill()
            forger.wait()
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
    summary = json.loads((mission / "results" / "summary.json").read_text())
    assert_unharmed(code, summary)
    sent = json.loads(stats.read_text())
    assert sent["connected"] and sent["sent"] > 100
    # Without the ACL each forgery reaches the six other drones: 6 x sent refusals.
    # With it only those under drone 3's keys (a seventh of them) arrive at all.
    assert 0 < rejected(summary, "bad_mac") < 6 * sent["sent"] / 3


def wait_for_router(mission: Path, run: subprocess.Popen[bytes]) -> str:
    """The router's endpoint, from processes.json, once the launcher has written it."""
    path = mission / "results" / "processes.json"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and run.poll() is None:
        with contextlib.suppress(OSError, ValueError):
            for proc in json.loads(path.read_text()):
                if proc["role"] == "router":
                    argv = proc["argv"]
                    return str(argv[argv.index("--listen") + 1])
        time.sleep(0.1)
    pytest.fail("the launcher never reported its router")


def test_a_dead_drone_kept_alive_by_a_stolen_token_costs_no_decision(
    fly: Any, tmp_path: Path
) -> None:
    """Drone 0 is killed at step 1 while an impersonator holds a token with its id:
    its peers keep it as a member and wait out its deadlines, and still decide right."""
    faults = tmp_path / "faults.json"
    kill = {"kind": "kill", "drones": [0], "at_step": 1, "at_phase": "commit"}
    faults.write_text(json.dumps({"faults": [kill]}))
    code, summary = fly([{"mode": "impersonate"}], "--faults", str(faults))
    assert code == 0, summary.get("outcome")
    assert summary["success"] and summary["wrong_decisions"] == 0
    assert summary["lost"] == [0] and summary["honest_finished"] == 6
