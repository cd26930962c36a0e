"""GNSS attacks on the stand-in's simulated GPS, through its SIM_GPS parameters."""

from __future__ import annotations

import math
import random

import pytest

from swarmd.vehicle.ardupilot_simgps import RFExposure
from swarmd.vehicle.base import VehicleSpec
from swarmd.vehicle.kinematic import KinematicVehicle
from swarmd.vehicle.rf import Emitter
from tests.fakes.arducopter import FakeConfig
from tests.fakes.arducopter_rig import Rig, fixes

EARTH_M_PER_DEG = 111_320.0


def jammer(on: bool = True, pos: tuple[float, ...] = (0.0, 0.0)) -> Emitter:
    return Emitter("jam-1", "jam", pos, 100.0, on)


def spoofer(on: bool = True, max_m: float = 10.0) -> Emitter:
    return Emitter("spoof-1", "spoof", (0.0, 0.0), 100.0, on, (1.0, 0.0), max_m)


def airborne(naming: str | None = "new", **config: object) -> Rig:
    rig = Rig(FakeConfig(ekf_ready_s=2.0, naming=naming, **config))  # type: ignore[arg-type]
    assert rig.prepare()
    rig.fly(0.5)
    return rig


def sets_of(rig: Rig, name: str) -> list[float]:
    return [value for _, n, value in rig.copter.record.param_sets if n == name]


@pytest.mark.parametrize(
    ("naming", "switch", "jammed", "clear"),
    [("new", "SIM_GPS1_ENABLE", 0.0, 1.0), ("old", "SIM_GPS_DISABLE", 1.0, 0.0)],
)
def test_a_jammer_disables_the_sitl_gps_and_the_fixes_stop(
    naming: str, switch: str, jammed: float, clear: float
) -> None:
    rig = airborne(naming)
    assert fixes(rig.fly(1.0))
    rig.vehicle.sense_rf(jammer(), rig.now_s)
    rig.fly(0.5)
    assert sets_of(rig, switch) == [jammed]
    assert fixes(rig.fly(3.0)) == []
    assert any("GPS fix lost (fix_type 1)" in n for n in rig.notes)
    rig.vehicle.sense_rf(jammer(on=False), rig.now_s)
    rig.fly(0.5)
    assert sets_of(rig, switch) == [jammed, clear]
    assert len(fixes(rig.fly(1.0))) >= 4


def test_a_jammer_out_of_range_sets_nothing() -> None:
    rig = airborne()
    rig.vehicle.sense_rf(jammer(pos=(500.0, 0.0)), rig.now_s)
    assert len(fixes(rig.fly(2.0))) >= 8
    assert rig.copter.record.param_sets == []


def test_a_spoofer_glitches_the_gps_and_pulls_the_airframe_away() -> None:
    rig = airborne()
    rig.vehicle.goto((0.0, 0.0))
    rig.vehicle.sense_rf(spoofer(), rig.now_s)
    rig.fly(5.0)
    lon_deg = rig.copter.params["SIM_GPS1_GLTCH_Y"]
    east_m = lon_deg * EARTH_M_PER_DEG * math.cos(math.radians(rig.copter.config.home[0]))
    assert east_m == pytest.approx(5.0, abs=0.5)
    assert abs(rig.copter.params["SIM_GPS1_GLTCH_X"]) < 1e-7  # no drift north
    # The EKF follows the GPS, so it believes it holds the target while it drifts west.
    assert rig.vehicle.position_enu_m == pytest.approx((0.0, 0.0), abs=0.5)
    assert rig.copter.pos[0] == pytest.approx(-5.0, abs=0.7)
    rig.fly(10.0)
    assert rig.copter.pos[0] == pytest.approx(-10.0, abs=0.5)  # capped at max = 10 m
    for fix in fixes(rig.fly(1.0)):
        assert math.dist(fix.pos_enu_m, (0.0, 0.0)) < 1.5  # the fixes say "on target"
    rig.vehicle.sense_rf(spoofer(on=False), rig.now_s)
    rig.fly(3.0)
    assert rig.copter.params["SIM_GPS1_GLTCH_Y"] == 0.0
    assert rig.copter.pos[0] == pytest.approx(0.0, abs=0.5)


def test_a_real_vehicle_ignores_emitters_and_says_so_once() -> None:
    rig = airborne(naming=None)
    rig.vehicle.sense_rf(jammer(), rig.now_s)
    rig.vehicle.sense_rf(jammer(), rig.now_s + 1)
    assert len(fixes(rig.fly(2.0))) >= 8
    ignored = [n for n in rig.notes if "ignored" in n]
    assert ignored == ["emitter jam-1 ignored: no SIM_GPS parameters (a real vehicle)"]
    assert rig.copter.record.param_sets == []


def test_parameters_lost_from_the_list_are_asked_for_again() -> None:
    rig = airborne(lose_param_every=5)
    table = rig.vehicle.prep.params
    assert table is not None and table.complete and set(table.values) == set(rig.copter.params)
    reads = [m for m in rig.ours.sent if m.get_type() == "PARAM_REQUEST_READ"]
    assert len(reads) == len(rig.copter.params) // 5


def test_an_emitter_heard_before_the_vehicle_connects_still_acts() -> None:
    rig = Rig(FakeConfig(ekf_ready_s=2.0))
    rig.vehicle.sense_rf(jammer(), 0.0)
    assert rig.prepare()
    rig.fly(1.0)
    assert sets_of(rig, "SIM_GPS1_ENABLE") == [0.0]


def test_exposure_matches_the_kinematic_vehicle() -> None:
    """The same emitter timeline gives the same offset as the built-in vehicle."""
    spec = VehicleSpec(0, 2, (0.0, 0.0), 15.0, 1.0, 0.0, 1)
    kinematic = KinematicVehicle(spec, random.Random(1))
    exposure = RFExposure(dim=2)
    timeline = [
        (0.0, Emitter("s", "spoof", (10.0, 0.0), 50.0, True, (0.5, -0.25), 4.0)),
        (3.0, Emitter("t", "spoof", (0.0, 5.0), 50.0, True, (0.0, 1.0), 0.0)),
        (5.0, Emitter("x", "spoof", (0.0, 0.0), 50.0, True, (1.0, 1.0, 1.0), 0.0)),  # 3-D
        (6.0, Emitter("s", "spoof", (10.0, 0.0), 50.0, False)),
    ]
    for t_s, emitter in timeline:
        kinematic.poll(t_s)
        kinematic.sense_rf(emitter, t_s)
        exposure.sense(emitter)
        exposure.update(kinematic.true_position_enu_m, t_s)
        for probe_s in (t_s, t_s + 0.5):
            kinematic.poll(probe_s)
            exposure.update(kinematic.true_position_enu_m, probe_s)
            assert exposure.spoof_offset(probe_s) == pytest.approx(kinematic.spoof_offset())
    assert not exposure.jammed((0.0, 0.0))
