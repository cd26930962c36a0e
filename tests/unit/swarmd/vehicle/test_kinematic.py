"""The built-in vehicle: flight limits, arrival, GNSS noise, fix loss, jamming, spoofing."""

from __future__ import annotations

import contextlib
import json
import math
import random
import runpy
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmd.core import events as ev
from swarmd.errors import VehicleError
from swarmd.vehicle import rf
from swarmd.vehicle.base import VehicleSpec, make_vehicle
from swarmd.vehicle.kinematic import KinematicOptions, KinematicVehicle

SPEC = VehicleSpec(
    drone=0,
    dim=2,
    launch_enu_m=(0.0, 0.0),
    cruise_speed_m_s=15.0,
    arrival_tolerance_m=1.0,
    sigma_m=2.0,
    seed=1,
)


def vehicle(options: KinematicOptions | None = None, seed: int = 1) -> KinematicVehicle:
    return KinematicVehicle(SPEC, random.Random(seed), options)


def run(v: KinematicVehicle, until_s: float, dt_s: float = 0.1) -> list[ev.Arrived | ev.Fix]:
    out: list[ev.Arrived | ev.Fix] = []
    t = v.t_s
    while t < until_s:
        t = min(until_s, t + dt_s)
        out += v.poll(t)
    return out


def jammer(on: bool = True, range_m: float = 50.0) -> rf.Emitter:
    return rf.Emitter("j1", "jam", (300.0, 0.0), range_m, on)


def test_flight_respects_speed_and_acceleration_and_arrives_once() -> None:
    v = vehicle()
    v.goto((300.0, 0.0))
    speeds, arrivals, t = [], [], 0.0
    while t < 40.0:
        t += 0.05
        arrivals += [e for e in v.poll(t) if isinstance(e, ev.Arrived)]
        speeds.append(float(np.linalg.norm(v.velocity)))
    assert len(arrivals) == 1
    assert max(speeds) <= SPEC.cruise_speed_m_s + 1e-9
    accel = np.sort(np.abs(np.diff(speeds)) / 0.05)
    limit = KinematicOptions().max_accel_m_s2
    assert accel[-2] <= limit + 1e-6
    assert accel[-1] <= 2 * limit + 1e-6  # the last stop onto the target (one discrete step)
    ideal_s = 300.0 / SPEC.cruise_speed_m_s
    brake_s = SPEC.cruise_speed_m_s / KinematicOptions().max_accel_m_s2
    assert ideal_s <= arrivals[0].now <= ideal_s + brake_s + 1.0
    assert math.dist(v.true_position_enu_m, (300.0, 0.0)) <= SPEC.arrival_tolerance_m


def test_poll_granularity_does_not_change_the_flight() -> None:
    coarse, fine = vehicle(), vehicle()
    for v in (coarse, fine):
        v.goto((120.0, -50.0))
    run(coarse, 30.0, dt_s=3.0)
    run(fine, 30.0, dt_s=0.01)
    assert math.dist(coarse.true_position_enu_m, fine.true_position_enu_m) < 1e-9


def test_a_fix_every_period_with_sigma_bias_per_leg() -> None:
    v = vehicle()
    fixes = [e for e in run(v, 10.0) if isinstance(e, ev.Fix)]
    assert len(fixes) == round(10.0 / KinematicOptions().fix_period_s)
    biases = []
    for _ in range(400):  # one bias per goto: the spread of leg means is σ per axis
        v.goto((0.0, 0.0))
        start = v.t_s
        window = [e for e in run(v, start + 1.0) if isinstance(e, ev.Fix)]
        biases.append(np.mean([f.pos_enu_m for f in window], axis=0))
    assert np.std(np.array(biases)) == pytest.approx(SPEC.sigma_m, rel=0.15)


def test_fix_loss_drops_about_that_fraction() -> None:
    v = vehicle(KinematicOptions(fix_loss=0.5))
    fixes = [e for e in run(v, 200.0) if isinstance(e, ev.Fix)]
    assert 0.4 < len(fixes) / 1000 < 0.6


def test_a_jammer_in_range_stops_fixes_until_it_switches_off() -> None:
    v = vehicle()
    v.goto((300.0, 0.0))
    run(v, 30.0)
    v.sense_rf(jammer(), v.t_s)
    assert not [e for e in run(v, 40.0) if isinstance(e, ev.Fix)]
    v.sense_rf(jammer(on=False), v.t_s)
    assert [e for e in run(v, 41.0) if isinstance(e, ev.Fix)]


def test_a_jammer_out_of_range_does_nothing() -> None:
    v = vehicle()
    v.sense_rf(jammer(range_m=100.0), 0.0)  # we sit 300 m away
    assert [e for e in run(v, 2.0) if isinstance(e, ev.Fix)]


def test_a_spoofer_pulls_the_drone_while_its_fixes_look_on_target() -> None:
    v = vehicle()
    v.goto((100.0, 0.0))
    run(v, 20.0)
    drift = (0.0, 2.0)  # the believed position runs north at 2 m/s ...
    v.sense_rf(rf.Emitter("s1", "spoof", (100.0, 0.0), 500.0, True, drift, 0.0), v.t_s)
    start = v.t_s
    events = run(v, start + 30.0)
    offset = np.subtract(v.position_enu_m, v.true_position_enu_m)
    assert offset == pytest.approx((0.0, 60.0), abs=0.5)
    # ... so the drone flies south to hold what it believes is its target.
    assert v.true_position_enu_m == pytest.approx((100.0, -60.0), abs=1.5)
    last = [e.pos_enu_m for e in events if isinstance(e, ev.Fix)][-5:]
    assert np.mean(last, axis=0) == pytest.approx((100.0, 0.0), abs=4 * SPEC.sigma_m)


def test_a_hovering_drone_flies_back_once_a_spoofer_lets_go() -> None:
    # A drone at rest on its target skips integration; the end of a capture must
    # still wake it, or it would hover where the spoofer left it.
    v = vehicle()
    v.goto((100.0, 0.0))
    run(v, 20.0)
    assert v.resting
    v.sense_rf(rf.Emitter("s1", "spoof", (100.0, 0.0), 500.0, True, (0.0, 2.0), 20.0), v.t_s)
    run(v, v.t_s + 30.0)
    assert v.true_position_enu_m == pytest.approx((100.0, -20.0), abs=1.5)
    v.sense_rf(rf.Emitter("s1", "spoof", (100.0, 0.0), 500.0, False), v.t_s)
    run(v, v.t_s + 30.0)
    assert v.true_position_enu_m == pytest.approx((100.0, 0.0), abs=0.01) and v.resting


def test_a_resting_drone_gives_the_same_fixes_as_an_integrating_one() -> None:
    fast, slow = vehicle(), vehicle()
    for v in (fast, slow):
        v.goto((50.0, 0.0))
    run(fast, 30.0)
    run(slow, 30.0)
    slow.resting = False  # force the integrator through the hover
    tail_fast, tail_slow = run(fast, 40.0), run(slow, 40.0)
    assert tail_fast == tail_slow and fast.true_position_enu_m == slow.true_position_enu_m


def test_a_spoofer_offset_is_capped_and_ends_out_of_range() -> None:
    v = vehicle()
    spoof = rf.Emitter("s1", "spoof", (0.0, 0.0), 500.0, True, (3.0, 0.0), 10.0)
    v.sense_rf(spoof, 0.0)
    run(v, 30.0)
    assert float(np.linalg.norm(v.spoof_offset())) == pytest.approx(10.0)
    v.sense_rf(rf.Emitter("s1", "spoof", (0.0, 0.0), 500.0, False), v.t_s)
    assert float(np.linalg.norm(v.spoof_offset())) == 0.0


def test_the_registry_builds_by_name_and_refuses_unknown_names() -> None:
    assert isinstance(make_vehicle("kinematic", SPEC), KinematicVehicle)
    with pytest.raises(VehicleError, match="unknown vehicle 'warp'"):
        make_vehicle("warp", SPEC)


def signed(e: rf.Emitter, sent_s: float = 1.0e9) -> bytes:
    """`e` on the wire, with a stand-in authorisation (rf.decode does not check it)."""
    return rf.encode(e, sent_s=sent_s, authorisation=b"auth", sign=lambda data: bytes(64))


def test_rf_round_trip() -> None:
    e = rf.Emitter("s-2", "spoof", (1.0, 2.0, 3.0), 250.0, True, (0.5, 0.0, 0.0), 80.0)
    message = rf.decode(signed(e, 1.5e9))
    assert (message.emitter, message.sent_s, message.authorisation) == (e, 1.5e9, b"auth")
    assert message.signed == rf.signed_bytes(e, 1.5e9, b"auth")
    longest = rf.Emitter("x" * rf.MAX_ID_CHARS, "spoof", (1e9,) * 3, 1e4, True, (1e3,) * 3, 1.0)
    assert len(signed(longest)) + 300 <= rf.MAX_RF_BYTES  # room for a real authorisation


@pytest.mark.parametrize(
    "raw",
    [
        b"",
        b"\xc1",
        b"\x90",
        signed(jammer()).replace(b"jam", b"zap"),
        signed(rf.Emitter("j", "jam", (0.0, 0.0), -1.0)),
        rf.encode(jammer(), sent_s=1.0, authorisation=b"", sign=lambda data: bytes(64)),
        rf.encode(jammer(), sent_s=1.0, authorisation=b"a", sign=lambda data: bytes(63)),
        b"\x81\xa1v\x01",
        bytes(rf.MAX_RF_BYTES + 1),
    ],
)
def test_rf_decode_rejects_bad_input(raw: bytes) -> None:
    with pytest.raises(rf.RFFormatError):
        rf.decode(raw)


@given(st.binary(max_size=300))
def test_rf_decode_raises_only_its_own_error(raw: bytes) -> None:
    with contextlib.suppress(rf.RFFormatError):
        rf.decode(raw)


def test_benchmark_prints_its_figures(capsys: pytest.CaptureFixture[str]) -> None:
    script = Path(__file__).resolve().parents[4] / "benchmarks" / "vehicle.py"
    main = runpy.run_path(str(script))["main"]
    assert main(["--legs", "1"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["polls_in_flight"] > 100
    assert figures["flight_us_per_poll"] > 0 and figures["hover_us_per_poll"] > 0
    with pytest.raises(SystemExit) as refused:
        main(["--legs", "0"])
    assert refused.value.code == 2
