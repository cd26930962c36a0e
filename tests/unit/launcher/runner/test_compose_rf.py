"""The compose file gives each emitter container its launcher-issued RF credential
(swarmd.rfauth) as a secret of its own; the drones accept what it signs. No Docker."""

from __future__ import annotations

import json
import time
from pathlib import Path

from launcher.runner import compose
from swarmd.mission import load_clue, load_manifest
from swarmd.rfauth import load_credential
from swarmd.rfenv import RFEnvironment
from swarmd.vehicle import rf
from tests.unit.launcher.runner.test_compose_tls import mission, plan_of  # noqa: F401


def test_an_emitter_container_gets_a_credential_drones_accept(mission: Path) -> None:  # noqa: F811
    plan = plan_of(mission, "--emitters", str(mission / "emitters.json"))
    path = compose.write(plan)
    staged = path.parent / "secrets" / "emitter-jam-1-credential.json"
    assert staged.stat().st_mode & 0o777 == 0o400
    document = compose.document(plan, path.parent)
    assert "emitter-jam-1-credential" in document["secrets"]
    assert "emitter-jam-1-credential" in document["services"]["emitter-jam-1"]["secrets"]
    manifest = load_manifest(mission / "manifest.json")
    credential = load_credential(staged, manifest.mission_id, "jam-1")
    clue = load_clue(mission / "clues" / "drone-0.json", manifest)
    drone = RFEnvironment.pinned(manifest.mission_id, clue.authority_key)
    [entry] = json.loads((mission / "emitters.json").read_text())["emitters"]
    jam = rf.Emitter(entry["emitter_id"], "jam", tuple(entry["pos_enu_m"]), entry["range_m"])
    raw = rf.encode(
        jam,
        sent_s=time.time(),
        authorisation=credential.authorisation_bytes,
        sign=credential.signer.sign,
    )
    assert drone.admit(raw) == jam
