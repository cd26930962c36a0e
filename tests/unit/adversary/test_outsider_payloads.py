"""What the outsider sends (adversary.outsider_payloads) against the drones' own decoders,
and what its eavesdropper learns (adversary.eavesdrop). Pure: no sockets, no sleeps."""

from __future__ import annotations

import random

import msgpack
import pytest

from adversary import outsider_payloads as pay
from adversary.eavesdrop import Eavesdropper, family_of
from launcher.planning.plan import PlannedMission, PlanRequest, plan_mission
from swarmd import codec
from swarmd.core.messages import DroneId, Header, MessageKind, Reveal
from swarmd.core.reasons import Reason
from swarmd.crypto import PairwiseMacs, Signer
from swarmd.errors import PeerMisbehaved
from swarmd.transport import keys
from swarmd.vehicle import rf


@pytest.fixture(scope="module")
def mission() -> PlannedMission:
    return plan_mission(PlanRequest(drones=5, dim=2, seed=3, waypoints=2, faults=0))


def target(mission: PlannedMission) -> pay.Target:
    m = mission.manifest
    return pay.Target(m.mission_id, m.drones, m.dim, tuple(m.drone_keys), m.commit_reveal)


def receiver(mission: PlannedMission, me: int) -> tuple[codec.Decoder, PairwiseMacs]:
    m = mission.manifest
    signer = Signer.from_hex(mission.clues[me].private_key)
    return codec.Decoder.from_manifest(m), PairwiseMacs(signer, m.drone_keys, me, m.mission_id)


def test_every_forged_phase_parses_but_fails_the_mac(mission: PlannedMission) -> None:
    forger = pay.Forger(target(mission), Signer.generate())
    decoder, macs = receiver(mission, 0)
    rng = random.Random(1)
    for phase in pay.PHASES:
        header = Header(mission.manifest.mission_id, 0, 0, DroneId(2))
        frame = forger.frame(forger.message(rng, header, phase))
        with pytest.raises(PeerMisbehaved) as caught:
            decoder.decode_frame(frame, macs)
        assert caught.value.reason == Reason.BAD_MAC and caught.value.sender is None


def test_a_stolen_clue_forges_frames_the_drones_accept(mission: PlannedMission) -> None:
    stolen = mission.clues[3]
    signer = Signer.from_hex(stolen.private_key)
    forger = pay.Forger(target(mission), signer, DroneId(stolen.drone_id))
    decoder, macs = receiver(mission, 0)
    key, frame = forger.forged(random.Random(2), step=1)
    message, _ = decoder.decode_frame(frame, macs)
    assert message.header.sender == 3 and key.endswith("/3")


def test_garbage_is_refused_with_a_reason_never_an_exception(mission: PlannedMission) -> None:
    decoder, macs = receiver(mission, 1)
    rng, t = random.Random(4), target(mission)
    reasons = set()
    for _ in range(2000):
        raw = pay.lookalike(rng, t, 0) if rng.random() < 0.5 else pay.noise(rng)
        with pytest.raises(PeerMisbehaved) as caught:
            decoder.decode_frame(raw, macs)
        reasons.add(caught.value.reason)
    assert {Reason.MALFORMED, Reason.BAD_VERSION, Reason.UNKNOWN_SENDER} <= reasons
    assert max(len(pay.noise(rng)) for _ in range(3000)) > codec.MAX_ENVELOPE_BYTES


def test_rf_lookalikes_never_decode_as_they_were_built(mission: PlannedMission) -> None:
    rng, t = random.Random(5), target(mission)
    for _ in range(500):
        key, raw = pay.rf_lookalike(rng, t, 1.0e9)
        assert key.startswith(keys.all_gnss_emitters(t.mission).removesuffix("*"))
        try:
            rf.decode(raw)
        except rf.RFFormatError:
            continue
        body = msgpack.unpackb(raw, raw=False)  # decodes: the broken field was a plausible one
        assert body["t"] in (-1.0, 1.0e9)


def test_the_wide_jammer_is_the_one_message_of_the_issue(mission: PlannedMission) -> None:
    key, raw = pay.emitter(random.Random(6), target(mission), "wide_jam", 0, 1.0e9)
    e = rf.decode(raw).emitter
    assert e.kind == "jam" and e.range_m == pay.WIDE_RANGE_M and key.endswith("/outsider-jam")


def test_the_eavesdropper_decodes_reveals_and_finds_a_leak(mission: PlannedMission) -> None:
    m = mission.manifest
    signer = Signer.from_hex(mission.clues[2].private_key)
    macs = PairwiseMacs(signer, m.drone_keys, 2, m.mission_id)
    point = (120.0, -40.0)
    reveal = Reveal(Header(m.mission_id, 1, 0, DroneId(2)), point, b"\1" * 16)
    frame = codec.frame(codec.encode(reveal, signer), macs)
    ear = Eavesdropper(codec.Decoder.from_manifest(m), m.tolerance_m)
    telemetry = {"drone": 2, "step": 1, "phase": "commit", "pos_enu_m": [121.0, -40.5]}
    ear.hear(keys.telemetry(m.mission_id, DroneId(2)), msgpack.packb(telemetry), 10.0)
    far = {"drone": 2, "step": 1, "phase": "commit", "pos_enu_m": [0.0, 0.0]}
    ear.hear(keys.telemetry(m.mission_id, DroneId(2)), msgpack.packb(far), 10.5)
    record = ear.hear(keys.message(m.mission_id, 1, MessageKind.REVEAL, DroneId(2)), frame, 12.0)
    assert record["pos_enu_m"] == list(point) and record["sender"] == 2
    after = {"drone": 2, "step": 1, "phase": "decide", "pos_enu_m": list(point)}
    ear.hear(keys.telemetry(m.mission_id, DroneId(2)), msgpack.packb(after), 13.0)
    report = ear.report()
    assert report["leaks"] == [{"drone": 2, "step": 1, "lead_s": 2.0, "error_m": 1.118}]
    assert report["reveals_heard"] == 1 and report["samples"]["telemetry"] == 3


def test_a_withheld_position_is_no_leak(mission: PlannedMission) -> None:
    m = mission.manifest
    ear = Eavesdropper(codec.Decoder.from_manifest(m), m.tolerance_m)
    launch = {"drone": 0, "step": 0, "phase": "measure", "pos_enu_m": list(m.launch_enu_m)}
    ear.hear(keys.telemetry(m.mission_id, DroneId(0)), msgpack.packb(launch), 1.0)
    ear.hear(keys.telemetry(m.mission_id, DroneId(0)), b"\xc1not msgpack", 1.5)
    assert ear.report()["leaks_before_reveal"] == 0
    assert ear.report()["undecoded"] == {"telemetry": 1}


def test_key_families() -> None:
    assert family_of("m", "geoswarm/m/s/0/commit/1") == "protocol"
    assert family_of("m", "geoswarm/m/env/gnss/x") == "rf"
    assert family_of("m", "geoswarm/m/telemetry/1") == "telemetry"
    assert family_of("m", "geoswarm/other/s/0/commit/1") == "other"
    assert family_of("m", "geoswarm/m/zzz") == "other"
