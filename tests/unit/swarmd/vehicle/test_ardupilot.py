"""The ardupilot backend against the ArduCopter stand-in, in memory on a fake clock.

Every test drives the real backend (`swarmd.vehicle.ardupilot`) through real MAVLink
bytes (`MemoryLink`) to `tests.fakes.arducopter`; no socket, no sleep.
"""

from __future__ import annotations

import math
import re

import pymap3d
import pytest

from swarmd.errors import VehicleError
from swarmd.mission import Origin
from swarmd.vehicle import mavlink_messages as mm
from swarmd.vehicle.autopilot import AutopilotOptions, AutopilotState, AutopilotVehicle
from swarmd.vehicle.base import make_vehicle
from tests.fakes.arducopter import BRAKE, GUIDED, LAND, LOITER, RTL, FakeConfig
from tests.fakes.arducopter_rig import URL, Rig, arrivals, fixes


def flying(config: FakeConfig | None = None, **kwargs: object) -> Rig:
    rig = Rig(config, **kwargs)  # type: ignore[arg-type]
    assert rig.prepare()
    return rig


def state_of(rig: Rig) -> AutopilotState:
    return rig.vehicle.autopilot_state  # read afresh (mypy narrows a repeated property)


# ---- connecting -------------------------------------------------------------------------


def test_no_heartbeat_is_a_clear_error_naming_the_url() -> None:
    rig = Rig(options=AutopilotOptions(URL, connect_timeout_s=5.0))
    rig.copter.drop_link()
    with pytest.raises(VehicleError, match=r"tcp:127.0.0.1:5760: no HEARTBEAT .* within 5 s"):
        rig.prepare()
    assert 5.0 <= rig.wall_s < 5.1


def test_a_link_that_cannot_open_is_retried_then_named() -> None:
    rig = Rig(options=AutopilotOptions(URL, connect_timeout_s=3.0))

    def refuse(url: str) -> object:
        rig.opened += 1
        raise VehicleError(f"--mavlink {url}: cannot open (Connection refused)")

    rig.vehicle.prep.opener = refuse  # type: ignore[assignment]
    with pytest.raises(VehicleError, match="Connection refused"):
        rig.prepare()
    assert 12 <= rig.opened <= 13  # four times a second until the connect timeout


@pytest.mark.parametrize(
    ("config", "message"),
    [
        (FakeConfig(autopilot=12), "not ArduPilot"),  # PX4
        (FakeConfig(mav_type=1), "not a copter"),  # a fixed wing
    ],
)
def test_only_an_ardupilot_copter_is_flown(config: FakeConfig, message: str) -> None:
    with pytest.raises(VehicleError, match=message):
        Rig(config).prepare()


def test_the_streams_are_asked_for_with_set_message_interval() -> None:
    rig = flying()
    assert rig.copter.record.intervals == {33: 0.2, 24: 0.2, 1: 1.0, 193: 1.0}
    acks = [r for r in rig.copter.record.commands if r[1] == mm.CMD_SET_MESSAGE_INTERVAL]
    assert [result for _, _, result in acks] == [mm.RESULT_ACCEPTED] * 4
    assert rig.vehicle.prep.target == mm.Target(1, 1)


# ---- taking off ---------------------------------------------------------------------------


def test_guided_then_arm_retried_through_prearm_refusals_then_takeoff_at_once() -> None:
    rig = flying(FakeConfig(ekf_ready_s=20.0, position_s=5.0))
    assert rig.vehicle.autopilot_state is AutopilotState.FLYING and rig.vehicle.ready
    assert (1.0, 4.0) in [p[:2] for p in rig.commands_sent(mm.CMD_DO_SET_MODE)]
    assert len(rig.commands_sent(mm.CMD_COMPONENT_ARM_DISARM)) >= 10  # every 1 s from ~6 s
    assert any("PreArm: Need Position Estimate" in n for n in rig.notes)
    record = rig.copter.record.commands
    arm_t = next(t for t, c, r in record if c == mm.CMD_COMPONENT_ARM_DISARM and r == 0)
    takeoff_t = next(t for t, c, _ in record if c == mm.CMD_NAV_TAKEOFF)
    assert arm_t >= 20.0 and takeoff_t - arm_t < 0.1
    assert rig.commands_sent(mm.CMD_NAV_TAKEOFF)[0][6] == 20.0
    assert rig.copter.pos[2] >= 19.0 and rig.copter.mode == GUIDED


@pytest.mark.parametrize("refusal", [mm.RESULT_FAILED, mm.RESULT_TEMPORARILY_REJECTED])
def test_an_arming_refusal_that_does_not_clear_names_the_reason(refusal: int) -> None:
    rig = Rig(FakeConfig(ekf_ready_s=1000.0, position_s=1.0, arm_refusal=refusal))
    with pytest.raises(VehicleError) as caught:
        rig.prepare(timeout_s=30.0)
    text = str(caught.value)
    assert "not ready after 30 s (waiting_ekf" in text
    assert f"arm: {mm.result_name(refusal)} (PreArm: Need Position Estimate)" in text
    assert not rig.copter.armed


def test_a_refused_takeoff_then_auto_disarm_arms_again() -> None:
    rig = flying(FakeConfig(ekf_ready_s=4.0, refuse_takeoffs=2, auto_disarm_s=1.5))
    assert any("disarmed before the take-off completed" in n for n in rig.notes)
    arms = [r for r in rig.copter.record.commands if r[1] == mm.CMD_COMPONENT_ARM_DISARM]
    assert [r for _, _, r in arms].count(mm.RESULT_ACCEPTED) == 2
    assert rig.vehicle.ready and rig.copter.airborne


def test_the_rc_mode_switch_on_the_ground_only_makes_us_ask_for_guided_again() -> None:
    rig = flying(FakeConfig(ekf_ready_s=8.0, mode_switch_s=3.0))
    assert any("switched to STABILIZE on the ground" in n for n in rig.notes)
    assert [mode for _, mode in rig.copter.record.modes[:3]] == ["GUIDED", "STABILIZE", "GUIDED"]
    assert rig.copter.record.modes[1][0] == pytest.approx(3.0)
    assert rig.vehicle.fault is None and rig.copter.mode == GUIDED


def test_a_stop_request_ends_preparation_without_error() -> None:
    rig = Rig(FakeConfig(ekf_ready_s=1000.0))
    assert rig.vehicle.prepare(60.0, lambda: rig.wall_s > 2.0) is False
    assert not rig.vehicle.ready


def test_a_pilot_switching_mode_during_the_climb_is_an_error() -> None:
    rig = Rig(FakeConfig(ekf_ready_s=2.0))

    def stop_at_takeoff() -> bool:
        if rig.copter.armed and rig.copter.airborne and rig.copter.mode == GUIDED:
            rig.copter.pilot(LOITER)
        return False

    with pytest.raises(VehicleError, match=r"pilot while preparing: .*LOITER"):
        rig.vehicle.prepare(60.0, stop_at_takeoff)


# ---- flying and measuring -----------------------------------------------------------------


def test_goto_streams_position_targets_at_1_hz_until_arrival() -> None:
    rig = flying()
    rig.vehicle.goto((60.0, -30.0))
    before = len(rig.copter.record.setpoints)
    events = rig.fly(15.0)
    rows = rig.copter.record.setpoints[before:]
    assert {(frame, mask) for _, frame, mask, _ in rows} == {(6, 0x0DF8)}
    [arrived] = arrivals(events)
    flight_s = arrived.now - 0.0
    assert 6.0 < flight_s < 9.0  # 67 m at 10 m/s
    assert abs(len(rows) - math.ceil(flight_s)) <= 1  # about 1 Hz, none after arrival
    assert math.dist(rig.vehicle.position_enu_m, (60.0, -30.0)) <= 1.0
    assert rig.copter.pos[2] == pytest.approx(20.0, abs=0.01)


def test_arrival_waits_until_the_copter_holds_its_point() -> None:
    rig = flying()
    rig.vehicle.goto((40.0, 0.0))
    rig.fly(10.0, dt_s=0.02, until=lambda events: bool(arrivals(events)))
    assert rig.copter.pos[0] == pytest.approx(40.0, abs=0.01)  # not 1 m short at 10 m/s
    assert rig.copter.velocity == [0.0, 0.0, 0.0]


def test_fixes_come_from_gps_raw_int_in_the_mission_frame() -> None:
    # The mission origin lies 100 m west and 50 m south of the copter's home.
    home = FakeConfig().home
    lat, lon, alt = pymap3d.enu2geodetic(-100.0, -50.0, -5.0, *home)
    rig = flying(origin=Origin(float(lat), float(lon), float(alt)))
    got = fixes(rig.fly(2.0))
    assert 8 <= len(got) <= 11  # GPS_RAW_INT at 5 Hz
    for fix in got:
        assert fix.now <= rig.now_s
        assert math.dist(fix.pos_enu_m, (100.0, 50.0)) < 2.0  # σ = 0.3 m
    assert rig.vehicle.position_enu_m == pytest.approx((100.0, 50.0), abs=0.01)


def test_a_3d_mission_flies_at_the_origin_altitude_plus_up_never_below_the_floor() -> None:
    rig = flying(dim=3)
    rig.vehicle.goto((10.0, 0.0, 35.0))
    assert len(arrivals(rig.fly(15.0))) == 1
    assert rig.copter.pos[2] == pytest.approx(35.0, abs=1.0)
    rig.vehicle.goto((0.0, 0.0, -20.0))  # below home: flown at 5 m, never reached
    assert arrivals(rig.fly(20.0)) == []
    assert rig.copter.pos[2] == pytest.approx(5.0, abs=0.1)
    assert any("flying at 5.0 m instead" in n for n in rig.notes)


def test_the_autopilot_clock_drift_is_measured() -> None:
    rig = flying(FakeConfig(ekf_ready_s=2.0), rate=0.9)  # a SITL at 90 % of its speedup
    rig.fly(50.0)
    drift = rig.vehicle.clock_drift_s
    assert drift is not None and drift == pytest.approx(5.0, abs=0.5)
    assert any(re.search(r"clock is \+4\.\d s off the mission clock", n) for n in rig.notes)


# ---- faults -------------------------------------------------------------------------------


def test_a_silent_link_is_a_lost_vehicle_that_can_come_back() -> None:
    rig = flying()
    rig.vehicle.goto((100.0, 0.0))
    rig.copter.drop_link()
    events = rig.fly(3.5)
    fault = rig.vehicle.fault
    assert fault is not None and fault.kind == "lost" and not fault.final
    assert state_of(rig) is AutopilotState.LOST and events == []
    rig.copter.restore_link()
    events = rig.fly(15.0, until=lambda events: bool(arrivals(events)))
    assert rig.vehicle.fault is None and state_of(rig) is AutopilotState.FLYING
    assert len(arrivals(events)) == 1


def test_a_lost_link_becomes_final() -> None:
    rig = flying()
    rig.copter.drop_link()
    rig.fly(31.0)
    fault = rig.vehicle.fault
    assert fault is not None and fault.kind == "lost" and fault.final


def test_a_closed_link_is_lost_at_once_and_for_good() -> None:
    rig = flying()
    rig.copter.hang_up()
    rig.fly(0.2)
    fault = rig.vehicle.fault
    assert fault is not None and (fault.kind, fault.final) == ("lost", True)
    assert "closed" in fault.reason


@pytest.mark.parametrize("mode", [RTL, LAND, LOITER])
def test_a_mode_we_did_not_ask_for_hands_over_and_we_never_fight(mode: int) -> None:
    rig = flying()
    rig.vehicle.goto((200.0, 0.0))
    rig.fly(2.0)
    rig.copter.pilot(mode)
    rig.fly(1.5)
    fault = rig.vehicle.fault
    assert fault is not None and (fault.kind, fault.final) == ("pilot", True)
    assert mm.mode_name(mode) in fault.reason
    assert rig.vehicle.autopilot_state is AutopilotState.PILOT
    sent = len(rig.ours.sent)
    events = rig.fly(10.0)
    rig.vehicle.finish()
    commanded = [m.get_type() for m in rig.ours.sent[sent:] if m.get_type() != "HEARTBEAT"]
    assert commanded == [] and events == []
    assert rig.copter.mode == mode


def test_a_jam_failsafe_landing_is_a_failsafe_in_charge() -> None:
    from swarmd.vehicle.rf import Emitter

    rig = flying(FakeConfig(ekf_ready_s=2.0, ekf_failsafe_s=2.0))
    rig.vehicle.sense_rf(Emitter("j", "jam", (0.0, 0.0), 100.0), rig.now_s)
    rig.fly(5.0)
    fault = rig.vehicle.fault
    assert fault is not None and fault.kind == "pilot" and "LAND" in fault.reason


def test_a_disarm_in_flight_we_did_not_ask_for_is_a_fault() -> None:
    rig = flying()
    rig.copter._disarm("crashed")  # the stand-in's own way down
    rig.fly(1.5)
    fault = rig.vehicle.fault
    assert fault is not None and fault.kind == "disarmed"
    assert rig.vehicle.autopilot_state is AutopilotState.LANDED


# ---- the end ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("on_finish", "mode", "state"),
    [
        ("land", LAND, AutopilotState.LANDING),
        ("rtl", RTL, AutopilotState.RETURNING),
        ("hold", BRAKE, AutopilotState.HOLDING),
    ],
)
def test_on_finish_hands_the_vehicle_to_its_end_mode(
    on_finish: str, mode: int, state: AutopilotState
) -> None:
    rig = flying(options=AutopilotOptions(URL, on_finish=on_finish))  # type: ignore[arg-type]
    rig.vehicle.goto((30.0, 0.0))
    rig.fly(10.0)
    rig.vehicle.finish()
    assert rig.copter.mode == mode and rig.vehicle.autopilot_state is state
    assert rig.commands_sent(mm.CMD_DO_SET_MODE)[-1][:2] == (1.0, float(mode))
    sent = len(rig.copter.record.setpoints)
    rig.fly(40.0)
    assert len(rig.copter.record.setpoints) == sent  # no target after the hand-over
    if mode in (LAND, RTL):
        assert not rig.copter.armed and rig.vehicle.autopilot_state is AutopilotState.LANDED
        assert rig.vehicle.fault is None


def test_a_refused_hold_falls_back_to_land() -> None:
    options = AutopilotOptions(URL, on_finish="hold")
    rig = flying(FakeConfig(ekf_ready_s=2.0, refused_modes=frozenset({BRAKE})), options=options)
    rig.vehicle.finish()
    assert rig.copter.mode == LAND
    assert any("falls back to LAND" in n for n in rig.notes)


def test_finish_on_the_ground_sends_nothing() -> None:
    rig = Rig(FakeConfig(ekf_ready_s=1000.0))
    assert rig.vehicle.prepare(10.0, lambda: rig.wall_s > 3.0) is False
    rig.vehicle.finish()
    assert (1.0, float(LAND)) not in [p[:2] for p in rig.commands_sent(mm.CMD_DO_SET_MODE)]


# ---- the registry and the protocol --------------------------------------------------------


def test_the_backend_is_registered_and_implements_the_autopilot_protocol() -> None:
    rig = Rig()
    vehicle = make_vehicle("ardupilot", rig.vehicle.spec)
    assert isinstance(vehicle, AutopilotVehicle)
    assert vehicle.autopilot_state is AutopilotState.CONNECTING
    assert vehicle.poll(0.0) == [] and vehicle.position_enu_m == (0.0, 0.0)
