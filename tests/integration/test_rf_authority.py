"""Only emitters the mission launched act on the RF topic (issue 19 §3).

A 7-drone `swarm run` with one launched jammer over one drone's step-1 point, while a
keyless outsider puts issue 19's jammer (range 10^9 m, which once aborted every
drone) and a plausible one (5 km, self-signed) on the RF topic all mission long. The
launched one still acts (its drone withdraws at step 1, and only then); the forged
ones act on nobody, and every drone counts them as refused RF samples.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

from swarmd.crypto import Signer
from swarmd.mission import load_manifest
from swarmd.rfauth import EmitterAuthorisation, issue
from swarmd.transport import keys
from swarmd.transport.session_config import zenoh_config
from swarmd.transport.zenoh_bus import publisher_session
from swarmd.vehicle import rf
from tests.integration.conftest import wait_until
from tests.integration.test_swarm_run import (
    START_S,
    Runs,
    assert_safe,
    copy_mission,
    log_events,
    lonely_point,
    mission_2d,  # noqa: F401 - the module's fixture
    runs,  # noqa: F401 - the module's fixture
)

pytestmark = pytest.mark.integration


def forged(mission_id: str, emitter: rf.Emitter) -> bytes:
    """`emitter`, with an authorisation the forger signed itself (any range it likes)."""
    key = Signer.generate()
    auth = EmitterAuthorisation(
        mission_id,
        emitter.emitter_id,
        emitter.kind,
        bytes.fromhex(key.public_hex),
        emitter.range_m,
        time.time() + 3600.0,
    )
    signed = issue(key, auth)
    return rf.encode(emitter, sent_s=time.time(), authorisation=signed, sign=key.sign)


class Outsider:
    """Puts forged jammers on a router's RF topic every 0.1 s, in a thread."""

    def __init__(self, endpoint: str, mission_id: str) -> None:
        self.endpoint, self.mission_id = endpoint, mission_id
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        config = zenoh_config("client", connect=[self.endpoint], multicast=False)
        huge = rf.Emitter("outsider-jam", "jam", (0.0, 0.0), 1e9)
        plausible = rf.Emitter("outsider-5k", "jam", (0.0, 0.0), 5000.0)
        with publisher_session(config) as put:
            while not self._stop.wait(0.1):
                for e in (huge, plausible):
                    put(
                        keys.gnss_emitter(self.mission_id, e.emitter_id), forged(self.mission_id, e)
                    )
                    self.sent += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=30)


def test_a_forged_jammer_of_any_range_acts_on_nobody_while_a_launched_one_does(
    mission_2d: Path,  # noqa: F811
    tmp_path: Path,
    runs: Runs,  # noqa: F811
) -> None:
    mission = copy_mission(mission_2d, tmp_path / "rf")
    mission_id = load_manifest(mission / "manifest.json").mission_id
    victim, point, clearance = lonely_point(mission, step=1)
    reach = 15.0
    assert clearance > 3 * reach, "the planned geometry no longer leaves room for one jammer"
    jammer = {"emitter_id": "jam-1", "kind": "jam", "pos_enu_m": point, "range_m": reach}
    emitters = tmp_path / "emitters.json"
    emitters.write_text(json.dumps({"emitters": [jammer]}))
    run = runs.start(mission, "--emitters", str(emitters))

    def router_endpoint() -> str | None:
        argv = next((p["argv"] for p in run.processes() if p["role"] == "router"), None)
        return None if argv is None else str(argv[argv.index("--listen") + 1])

    wait_until(lambda: router_endpoint() is not None, START_S, "the router to start")
    outsider = Outsider(str(router_endpoint()), mission_id)
    try:
        code, summary = run.finish()
    finally:
        outsider.close()
    assert outsider.sent > 50
    assert code == 0, summary["outcome"]
    assert_safe(summary)
    assert summary["honest_finished"] == summary["honest_total"] == 7
    withdrew = {
        d: [(e["step"], e["reason"]) for e in log_events(mission, d) if e["event"] == "withdrew"]
        for d in range(7)
    }
    assert withdrew.pop(victim) == [(1, "no_fix")]  # the launched jammer acts, once
    assert not any(withdrew.values())  # the forged ones, never
    for d in range(7):
        [exit_] = [e for e in log_events(mission, d) if e["event"] == "exit"]
        refused = exit_["rejections"].get("bad_rf", 0) + exit_.get("outsiders", {}).get("bad_rf", 0)
        assert refused > 10, (d, exit_)
    credential = mission / "emitters" / "jam-1.json"
    assert credential.stat().st_mode & 0o077 == 0  # the launcher's authorisation is private
