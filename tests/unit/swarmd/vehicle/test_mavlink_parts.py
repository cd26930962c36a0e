"""The MAVLink pieces under the autopilot backends, and the `swarmd` flags for them."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from launcher.planning.plan import PlanRequest, plan_mission, write_mission
from swarmd.cli import main
from swarmd.errors import ConfigError
from swarmd.vehicle import mavlink_messages as mm
from swarmd.vehicle.autopilot import AutopilotClock, AutopilotOptions, check_mavlink_url
from swarmd.vehicle.mavlink_commands import CommandQueue
from swarmd.vehicle.mavlink_link import memory_link_pair, split_serial
from swarmd.vehicle.mavlink_messages import MAVLinkMessage, Target

TARGET = Target(3, 1)


# ---- messages and links -------------------------------------------------------------------


def test_a_position_target_survives_the_wire() -> None:
    ours, theirs = memory_link_pair()
    ours.send(mm.position_target(TARGET, 47.3977421, 8.5455938, 20.0, 1234))
    [msg] = theirs.receive()
    assert msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
    assert (msg.target_system, msg.target_component) == (3, 1)
    assert (msg.coordinate_frame, msg.type_mask) == (6, 0x0DF8)
    assert (msg.lat_int, msg.lon_int, msg.alt) == (473977421, 85455938, 20.0)
    assert msg.get_srcSystem() == 255 and theirs.receive() == []


def test_set_mode_and_message_interval_parameters() -> None:
    mode = mm.set_mode(TARGET, mm.GUIDED)
    assert (mode.command, mode.param1, mode.param2) == (176, 1.0, 4.0)
    interval = mm.set_message_interval(TARGET, mm.MSG_GPS_RAW_INT, 0.2)
    assert (interval.command, interval.param1, interval.param2) == (511, 24.0, 200_000.0)
    with pytest.raises(ValueError, match="7 parameters"):
        mm.command_long(TARGET, 1, *range(8))
    assert mm.mode_name(4) == "GUIDED" and mm.mode_name(99) == "MODE_99"


def test_a_cut_or_closed_memory_link_delivers_nothing() -> None:
    ours, theirs = memory_link_pair()
    theirs.cut = True
    ours.send(mm.heartbeat_gcs())
    assert theirs.receive() == []
    theirs.cut = False
    theirs.close()
    assert ours.closed
    ours.send(mm.heartbeat_gcs())
    assert theirs.receive() == []


@pytest.mark.parametrize(
    ("url", "device", "baud"),
    [
        ("/dev/ttyUSB0,57600", "/dev/ttyUSB0", 57600),
        ("/dev/ttyACM0", "/dev/ttyACM0", 115200),
        ("tcp:127.0.0.1:5760", "tcp:127.0.0.1:5760", 115200),
    ],
)
def test_a_serial_url_carries_its_baud_rate(url: str, device: str, baud: int) -> None:
    assert split_serial(url) == (device, baud)


@pytest.mark.parametrize("url", ["flight.tlog", "logs/00000001.BIN", "csv:x.csv", "hello"])
def test_urls_that_are_no_vehicle_are_refused(url: str) -> None:
    with pytest.raises(ConfigError, match="--mavlink"):
        check_mavlink_url(url)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"altitude_m": 2.0}, "at least 5"),
        ({"altitude_m": math.nan}, "at least 5"),
        ({"on_finish": "crash"}, "--on-finish"),
        ({"ready_timeout_s": 0.0}, "ready_timeout_s"),
    ],
)
def test_bad_autopilot_options_are_refused(changes: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        AutopilotOptions("udpin:0.0.0.0:14550", **changes)  # type: ignore[arg-type]


# ---- commands and their acks --------------------------------------------------------------


def ack(command: int, result: int) -> MAVLinkMessage:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    return mavlink2.MAVLink_command_ack_message(command, result)


def test_one_command_per_id_is_in_flight_and_acks_are_matched() -> None:
    sent: list[MAVLinkMessage] = []
    queue = CommandQueue(sent.append)
    queue.submit("stream 33", mm.set_message_interval(TARGET, 33, 0.2), 0.0)
    queue.submit("stream 24", mm.set_message_interval(TARGET, 24, 0.2), 0.0)
    queue.submit("arm", mm.arm(TARGET), 0.0)
    assert [m.command for m in sent] == [511, 400]
    assert queue.pending("stream 24")
    outcome = queue.on_ack(ack(511, mm.RESULT_ACCEPTED), 0.1)
    assert outcome.label == "stream 33" and outcome.accepted
    assert [m.param1 for m in sent if m.command == 511] == [33.0, 24.0]
    refused = queue.on_ack(ack(400, mm.RESULT_FAILED), 0.1)
    assert (refused.label, refused.describe()) == ("arm", "arm: FAILED")
    assert queue.on_ack(ack(22, 0), 0.2).label == "unexpected"


def test_an_unanswered_command_is_resent_with_its_confirmation_then_given_up() -> None:
    sent: list[MAVLinkMessage] = []
    queue = CommandQueue(sent.append, ack_timeout_s=1.0, tries=3)
    queue.submit("takeoff", mm.takeoff(TARGET, 20.0), 0.0)
    assert queue.tick(0.5) == []
    assert queue.on_ack(ack(22, mm.RESULT_IN_PROGRESS), 0.9).result == mm.RESULT_IN_PROGRESS
    assert queue.tick(1.5) == [] and len(sent) == 1  # IN_PROGRESS restarted the wait
    assert queue.tick(2.0) == [] and queue.tick(3.0) == []
    assert [m.confirmation for m in sent] == [2, 2, 2]  # one object, resent twice
    [gave_up] = queue.tick(4.0)
    assert gave_up.result is None and gave_up.describe() == "takeoff: no COMMAND_ACK"
    assert len(sent) == 3 and not queue.pending("takeoff")


# ---- swarmd's flags -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mission")
    write_mission(out, plan_mission(PlanRequest(drones=4, dim=2, seed=5, waypoints=1, faults=0)))
    return out


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--vehicle", "ardupilot"], "--vehicle ardupilot and --mavlink URL go together"),
        (["--mavlink", "tcp:127.0.0.1:5760"], "go together"),
        (["--vehicle", "ardupilot", "--mavlink", "x.tlog"], "a log file"),
        (["--vehicle", "ardupilot", "--mavlink", "tcp:1:2", "--altitude-m", "1"], "at least 5"),
        (["--vehicle", "ardupilot", "--mavlink", "tcp:1:2", "--ready-timeout", "0"], "positive"),
        (["--vehicle", "ardupilot", "--mavlink", "tcp:1:2", "--on-finish", "x"], "invalid choice"),
    ],
)
def test_swarmd_refuses_bad_autopilot_flags(
    mission: Path, extra: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--manifest", str(mission / "manifest.json")]
    argv += ["--clue", str(mission / "clues" / "drone-0.json"), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("swarmd: error: ") and err.count("\n") == 1 and message in err


def test_a_kinematic_drone_does_not_load_pymavlink() -> None:
    code = "import sys, swarmd.cli, swarmd.vehicle; print('pymavlink' in sys.modules)"
    argv = [sys.executable, "-c", code]
    out = subprocess.run(argv, check=False, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stderr


def test_the_autopilot_clock_measures_drift_and_anchors_again_after_a_reboot() -> None:
    notes: list[str] = []
    clock = AutopilotClock(notes.append)
    assert clock.drift_s is None and clock.mission_time_s() is None
    clock.reading(10.0, 100.0)  # anchored: mission 10 s is autopilot 100 s
    clock.reading(20.0, 109.0)
    assert clock.drift_s == pytest.approx(1.0) and clock.mission_time_s() == pytest.approx(19.0)
    clock.reading(30.0, 117.0)
    assert clock.drift_s == pytest.approx(3.0)
    assert notes == [
        "the autopilot's clock is +1.0 s off the mission clock",
        "the autopilot's clock is +3.0 s off the mission clock",
    ]
    clock.reading(31.0, 2.0)  # it rebooted
    assert clock.drift_s == 0.0 and "rebooted" in notes[-1]
