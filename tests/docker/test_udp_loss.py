"""Real packet loss over Zenoh's UDP transport: the protocol's recovery, not TCP's.

Over tcp/ links TCP retransmits a lost packet and the protocol sees only a delay.
Over udp/ (`swarm run --transport udp`) zenoh retransmits nothing, even for
messages published reliably: a datagram the network drops is a message lost for
every receiver. This flies a 7-drone, d = 2, 5-waypoint mission in containers over
udp/ with netem loss on every drone's outgoing packets from step 0 on (kernel netem,
or the NFQUEUE stand-in where the kernel has no sch_netem, which counts what it
dropped), and asserts it completes with no wrong decision *and* that the drones
recovered what was lost (asks answered, commitments vouched for): with recovery
broken, the counters stay at zero and the lost messages stay missing.

The loss starts at step 0, once every drone has joined, not before: zenoh does not
retransmit its declarations either, and a lost subscriber or token declaration
deafens a drone for the whole run (docs/deploy.md, "Real packet loss over UDP").
About 50 s after the image is built.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.docker.conftest import Runs, assert_safe, copy_mission, plan

pytestmark = [pytest.mark.docker, pytest.mark.timeout(900)]

DRONES = 7
LOSS_PCT = 10.0
WAYPOINTS = 5
# Lost messages the recovery shows: a reveal or decision asked for and sent again, a
# commitment accepted on its revealers' vouching. At 3 waypoints one run of four at 10 %
# asked only once (the stand-in dropped some 25 packets a run, keep-alives among them);
# 5 waypoints give it more to lose for 6 s more.
RECOVERED = ("asks_sent", "answers_sent", "commits_vouched", "copies_relayed")


@pytest.fixture(scope="module")
def mission7(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("m7")
    return plan(directory, drones=DRONES, dim=2, waypoints=WAYPOINTS, faults=1, seed=1)


def test_a_mission_over_udp_with_real_packet_loss_completes_by_recovering(
    mission7: Path, tmp_path: Path, runs: Runs
) -> None:
    mission = copy_mission(mission7, tmp_path / "udp-loss")
    loss = {"kind": "netem", "drones": list(range(DRONES)), "at_step": 0, "loss_pct": LOSS_PCT}
    run = runs.start(mission, "--transport", "udp", "--no-tls", faults=[loss])
    code, summary = run.finish()
    fault = summary["faults"][0]
    assert fault["error"] is None and fault["applied_at_s"] is not None, fault
    assert "netem" in fault["detail"] or "NFQUEUE" in fault["detail"]
    assert summary["config"]["transport"] == "udp"
    assert code == 0, summary["outcome"]
    assert summary["success"] and summary["honest_finished"] == DRONES
    assert_safe(summary)
    recovery = summary["recovery"]
    print(f"\nrecovery at {LOSS_PCT:g} % loss over udp/: {recovery}; {fault['detail']}")
    if "NFQUEUE" in fault["detail"]:  # the stand-in counts what it dropped; kernel netem not
        dropped = re.search(r"dropped (\d+) of (\d+) packets", fault["detail"])
        assert dropped is not None and int(dropped[1]) > 0, fault["detail"]
    assert sum(recovery.get(k, 0) for k in RECOVERED) > 0, recovery
    assert recovery.get("asks_sent", 0) > 0 or recovery.get("commits_vouched", 0) > 0, recovery
