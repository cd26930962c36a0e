"""MAVLink telemetry out (swarmd.gcs): the packets parse back with pymavlink, carry the
drone's system id and its position on WGS-84, and say what the core decided."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pymap3d
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from launcher.planning.plan import PlanRequest, plan_mission, write_mission
from swarmd import cli as swarmd_cli
from swarmd.core import events as ev
from swarmd.core.messages import DroneId
from swarmd.errors import ConfigError
from swarmd.gcs import (
    HEADING_UNKNOWN,
    GCSEncoder,
    GCSTelemetry,
    parse_gcs_url,
    status_of,
    system_id,
)
from swarmd.mission import Origin
from swarmd.observers import check_gcs_url
from swarmd.vehicle.autopilot import AutopilotState
from tests.fakes.vehicles import FakeClock, PlacedAutopilot, PlacedVehicle

ORIGIN = Origin(46.5197, 6.6323, 400.0)


def parse(chunks: list[bytes]) -> list[Any]:
    parser = mavlink2.MAVLink(None)
    out: list[Any] = []
    for chunk in chunks:
        out += parser.parse_buffer(chunk) or []
    assert all(m.get_type() != "BAD_DATA" for m in out)
    return out


def of_type(msgs: list[Any], kind: str) -> list[Any]:
    return [m for m in msgs if m.get_type() == kind]


@pytest.mark.parametrize(
    "url", ["udp:127.0.0.1:14550", "udpout:127.0.0.1", "udpout::14550", "tcp:h:1",
            "udpout:h:0", "udpout:h:65536", "udpout:h:x"],
)  # fmt: skip
def test_a_gcs_url_must_be_udpout_host_port(url: str) -> None:
    with pytest.raises(ConfigError, match="expected udpout:HOST:PORT"):
        check_gcs_url(url)


def test_a_good_gcs_url_and_the_system_ids() -> None:
    assert parse_gcs_url("udpout:127.0.0.1:14550") == ("127.0.0.1", 14550)
    assert [system_id(DroneId(i)) for i in (0, 1, 254)] == [1, 2, 255]
    with pytest.raises(ConfigError, match="no MAVLink system id"):
        system_id(DroneId(255))


def test_the_encoder_packs_what_pymavlink_reads_back() -> None:
    enc = GCSEncoder(7)
    pos = (120.0, -35.5, 42.0)
    raw = [enc.heartbeat(active=True, armed=True), enc.position(pos, (3.0, 4.0, 1.0), ORIGIN, 1234)]
    raw.append(enc.text(6, "x" * 80))
    heartbeat, position, text = parse(raw)
    assert {m.get_srcSystem() for m in (heartbeat, position, text)} == {7}
    assert [m.get_seq() for m in (heartbeat, position, text)] == [0, 1, 2]
    assert (heartbeat.type, heartbeat.system_status, heartbeat.base_mode & 128) == (2, 4, 128)
    lat, lon, alt = pymap3d.enu2geodetic(*pos, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
    assert position.lat == round(lat * 1e7) and position.lon == round(lon * 1e7)
    assert position.alt == round(alt * 1000) and position.relative_alt == 42000
    assert (position.vx, position.vy, position.vz) == (400, 300, -100)  # north, east, down
    assert position.hdg == round(math.degrees(math.atan2(3.0, 4.0)) * 100)
    assert position.time_boot_ms == 1234
    assert text.text == "x" * 50


def test_what_each_action_says() -> None:
    a, b = DroneId(0), DroneId(3)
    assert status_of(ev.Decided(2, 0, (1.0, -2.25), (a,), (b,), False)) == (
        6, "step 2 decided 1.0,-2.2")  # fmt: skip
    assert status_of(ev.Decided(2, 1, (1.0, 2.0), (a,), (), True)) == (6, "step 2 adopted 1.0,2.0")
    assert status_of(ev.Abstained(1, 0, "ambiguous")) == (4, "step 1 abstained: ambiguous")
    assert status_of(ev.Excluded(b, "equivocation")) == (5, "excluded drone 3: equivocation")
    assert status_of(ev.Aborted(4, "retries")) == (2, "aborted at step 4: retries")
    assert status_of(ev.Withdrew(1, 0, "no_fix")) == (4, "step 1 withdrew: no_fix")
    assert status_of(ev.Finished((0.0, 0.0))) == (6, "mission finished")
    assert status_of(ev.FlyTo((0.0, 0.0), 1)) is None


def test_heartbeats_at_1_hz_positions_every_tick_and_a_text_per_decision() -> None:
    sent: list[bytes] = []
    clock, vehicle = FakeClock(), PlacedVehicle((0.0, 0.0))
    gcs = GCSTelemetry(DroneId(4), vehicle, ORIGIN, sent.append, clock=clock)
    for tick in range(8):  # 2 s of telemetry ticks, flying east at 10 mission m/s
        vehicle.position_enu_m = (2.5 * tick, 0.0)
        gcs.on_telemetry(0.25 * tick)
        clock.advance(0.25)
    gcs.on_action(ev.Decided(0, 0, (1.0, 1.0), (), (), False), 2.0)
    gcs.on_action(ev.FlyTo((9.0, 9.0), 1), 2.0)  # not reported
    msgs = parse(sent)
    assert {m.get_srcSystem() for m in msgs} == {5}
    assert len(of_type(msgs, "HEARTBEAT")) == 2
    positions = of_type(msgs, "GLOBAL_POSITION_INT")
    assert len(positions) == 8 and positions[0].hdg == HEADING_UNKNOWN
    assert {(p.vx, p.vy) for p in positions[1:]} == {(0, 1000)}  # 10 m/s east
    assert [t.text for t in of_type(msgs, "STATUSTEXT")] == ["step 0 decided 1.0,1.0"]


def test_an_autopilot_reports_no_position_until_airborne() -> None:
    sent: list[bytes] = []
    vehicle = PlacedAutopilot(autopilot_state=AutopilotState.WAITING_EKF)
    gcs = GCSTelemetry(DroneId(0), vehicle, ORIGIN, sent.append, clock=FakeClock())
    gcs.on_telemetry(None)
    [heartbeat] = parse(sent)
    assert heartbeat.get_type() == "HEARTBEAT" and heartbeat.base_mode & 128 == 0
    assert heartbeat.system_status == 3  # standby: the mission clock is not running
    vehicle.autopilot_state = AutopilotState.FLYING
    gcs.on_telemetry(None)
    assert of_type(parse(sent), "GLOBAL_POSITION_INT")


def test_swarmd_refuses_a_bad_gcs_url_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    write_mission(tmp_path, plan_mission(PlanRequest(drones=5, dim=2, seed=3, waypoints=2)))
    argv = ["--manifest", str(tmp_path / "manifest.json")]
    argv += ["--clue", str(tmp_path / "clues" / "drone-0.json"), "--gcs", "tcp:127.0.0.1:14550"]
    assert swarmd_cli.main(argv) == 2
    said = "--gcs tcp:127.0.0.1:14550: expected udpout:HOST:PORT, where the GCS listens"
    assert capsys.readouterr().err == f"swarmd: error: {said}\n"
