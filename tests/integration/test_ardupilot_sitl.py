"""The ardupilot backend against a real ArduCopter SITL (only where one is installed).

Set GEOSWARM_ARDUCOPTER to an `arducopter` SITL binary to run these; CI has none,
so they skip. The copter default parameters are found next to the binary's source
tree (Tools/autotest/default_params/copter.parm) or given in
GEOSWARM_ARDUCOPTER_DEFAULTS. Each test starts its own SITL instance in a fresh
directory, on an instance number whose ports (5760 + 10·i ... 5763 + 10·i) are free,
and kills it when the test ends. Run with `-s` to see the measured GPS noise.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import socket
import statistics
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from pymavlink import mavutil

from swarmd.core import events as ev
from swarmd.mission import Origin
from swarmd.vehicle import mavlink_messages as mm
from swarmd.vehicle.ardupilot import ArduPilotVehicle
from swarmd.vehicle.autopilot import AutopilotOptions, AutopilotState
from swarmd.vehicle.base import VehicleEvent, VehicleSpec
from swarmd.vehicle.rf import Emitter

BINARY = os.environ.get("GEOSWARM_ARDUCOPTER", "")
pytestmark = pytest.mark.skipif(
    not BINARY, reason="GEOSWARM_ARDUCOPTER is not set to an arducopter SITL binary"
)
SPEEDUP = 10.0
HOME = Origin(-35.363261, 149.165230, 584.0)  # ArduPilot's usual SITL field, CMAC
DEADLINE_S = 120.0  # wall: a SITL on a loaded two-core machine


def defaults_file() -> Path:
    given = os.environ.get("GEOSWARM_ARDUCOPTER_DEFAULTS")
    if given:
        return Path(given)
    for parent in Path(BINARY).resolve().parents:
        candidate = parent / "Tools" / "autotest" / "default_params" / "copter.parm"
        if candidate.is_file():
            return candidate
    pytest.skip("no copter.parm next to the SITL binary; set GEOSWARM_ARDUCOPTER_DEFAULTS")


def port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_instance() -> int:
    for instance in range(20, 80):
        if all(port_free(5760 + 10 * instance + k) for k in range(4)):
            return instance
    pytest.skip("no free SITL instance number between 20 and 79")


@dataclass
class SITL:
    """A running SITL instance."""

    proc: subprocess.Popen[bytes]
    instance: int

    @property
    def url(self) -> str:
        return f"tcp:127.0.0.1:{5760 + 10 * self.instance}"

    @property
    def gcs_url(self) -> str:
        """The instance's second port, free for a ground station (or a pilot)."""
        return f"tcp:127.0.0.1:{5762 + 10 * self.instance}"


@pytest.fixture
def sitl(tmp_path: Path) -> Iterator[SITL]:
    instance = free_instance()
    home = f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m},0"
    argv = [BINARY, "-w", "--model", "+", "--speedup", str(SPEEDUP), f"-I{instance}"]
    argv += ["--sysid", "1", "--home", home, "--defaults", str(defaults_file())]
    out = (tmp_path / "sitl.out").open("wb")
    proc = subprocess.Popen(argv, cwd=tmp_path, stdout=out, stderr=subprocess.STDOUT)
    out.close()
    try:
        yield SITL(proc, instance)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signal.SIGCONT)  # a test may have stopped it
        proc.kill()
        proc.wait(timeout=30)


class Flight:
    def __init__(self, url: str, dim: int = 2) -> None:
        self.notes: list[str] = []
        spec = VehicleSpec(
            0, dim, (0.0,) * dim, 10.0, 1.0, 0.5, 1,
            origin=HOME, autopilot=AutopilotOptions(url, connect_timeout_s=60.0),
        )  # fmt: skip
        self.vehicle = ArduPilotVehicle(spec, note=self.notes.append)
        self.t0 = time.monotonic()

    def now_s(self) -> float:
        return (time.monotonic() - self.t0) * SPEEDUP

    def prepare(self) -> None:
        assert self.vehicle.prepare(DEADLINE_S), self.notes
        self.t0 = time.monotonic()

    def poll_until(
        self, done: Callable[[list[VehicleEvent]], bool], what: str, timeout_s: float = 60.0
    ) -> list[VehicleEvent]:
        events: list[VehicleEvent] = []
        end = time.monotonic() + timeout_s
        while not done(events):
            if time.monotonic() > end:
                pytest.fail(f"timed out waiting for {what}; notes: {self.notes[-8:]}")
            events += self.vehicle.poll(self.now_s())
            time.sleep(0.01)
        return events

    def poll_for(self, wall_s: float) -> list[VehicleEvent]:
        end = time.monotonic() + wall_s
        return self.poll_until(lambda _: time.monotonic() >= end, f"{wall_s} s", wall_s + 5)

    def state(self) -> AutopilotState:
        return self.vehicle.autopilot_state


@pytest.fixture
def flight(sitl: SITL) -> Iterator[Flight]:
    """A backend airborne on the SITL; handed to its on-finish action at the end."""
    f = Flight(sitl.url)
    try:
        f.prepare()
        yield f
    finally:
        f.vehicle.finish()
        f.vehicle.close()


def fixes(events: list[VehicleEvent]) -> list[ev.Fix]:
    return [e for e in events if isinstance(e, ev.Fix)]


def arrived(events: list[VehicleEvent]) -> bool:
    return any(isinstance(e, ev.Arrived) for e in events)


def test_sitl_takeoff_goto_measure_and_land(flight: Flight) -> None:
    assert flight.state() is AutopilotState.FLYING
    flight.vehicle.goto((50.0, 0.0))
    flight.poll_until(arrived, "arrival")
    flight.poll_for(2.0)  # settle
    got = fixes(flight.poll_until(lambda e: len(fixes(e)) >= 50, "50 fixes"))
    east, north = [f.pos_enu_m[0] for f in got], [f.pos_enu_m[1] for f in got]
    sigma_m = (statistics.stdev(east), statistics.stdev(north))
    print(f"\nSITL GPS at hover: σ {sigma_m[0]:.3f} / {sigma_m[1]:.3f} m (e / n), "
          f"clock drift {flight.vehicle.clock_drift_s:+.2f} s")  # fmt: skip
    assert math.dist((statistics.mean(east), statistics.mean(north)), (50.0, 0.0)) < 1.0
    assert max(sigma_m) < 0.5
    flight.vehicle.finish()
    flight.poll_until(lambda _: flight.state() is AutopilotState.LANDED, "landing", 120.0)


def test_sitl_jamming_stops_the_fixes_and_the_ekf_failsafe_lands(flight: Flight) -> None:
    flight.poll_until(lambda e: len(fixes(e)) >= 5, "fixes")
    flight.vehicle.sense_rf(Emitter("j", "jam", (0.0, 0.0), 100.0), flight.now_s())
    flight.poll_until(lambda _: any("fix lost" in n for n in flight.notes), "the fix lost")
    assert fixes(flight.poll_for(1.0)) == []
    flight.poll_until(lambda _: flight.vehicle.fault is not None, "the EKF failsafe")
    fault = flight.vehicle.fault
    assert fault is not None and fault.kind == "pilot" and "LAND" in fault.reason
    flight.poll_until(lambda _: flight.state() is AutopilotState.LANDED, "landing", 120.0)


def test_sitl_spoofing_glitches_the_gps_and_the_fixes_stay_on_target(flight: Flight) -> None:
    flight.vehicle.goto((0.0, 0.0))
    flight.poll_for(1.0)
    spoofer = Emitter("s", "spoof", (0.0, 0.0), 100.0, True, (1.0, 0.0), 10.0)
    flight.vehicle.sense_rf(spoofer, flight.now_s())
    flight.poll_for(3.0)  # 30 simulated s: the offset is at its 10 m cap
    params = flight.vehicle.prep.params
    assert params is not None
    lon_deg = params.values["SIM_GPS1_GLTCH_Y"]
    east_m = lon_deg * 111_320.0 * math.cos(math.radians(HOME.lat_deg))
    assert east_m == pytest.approx(10.0, abs=0.5)
    got = fixes(flight.poll_for(1.0))
    assert got and all(math.dist(f.pos_enu_m, (0.0, 0.0)) < 2.0 for f in got)
    assert flight.vehicle.fault is None


def test_sitl_a_frozen_autopilot_is_lost_then_back(sitl: SITL, flight: Flight) -> None:
    os.kill(sitl.proc.pid, signal.SIGSTOP)
    flight.poll_until(lambda _: flight.vehicle.fault is not None, "the loss", 20.0)
    fault = flight.vehicle.fault
    assert fault is not None and fault.kind == "lost" and not fault.final
    os.kill(sitl.proc.pid, signal.SIGCONT)
    flight.poll_until(lambda _: flight.vehicle.fault is None, "the link back", 20.0)
    assert flight.state() is AutopilotState.FLYING
    drift = flight.vehicle.clock_drift_s
    assert drift is not None and drift > 10.0  # the mission clock ran on while it was frozen


def test_sitl_a_pilot_switching_to_rtl_is_never_fought(sitl: SITL, flight: Flight) -> None:
    os.environ["MAVLINK20"] = "1"
    pilot = mavutil.mavlink_connection(sitl.gcs_url, source_system=254, retries=5)
    try:
        assert pilot.wait_heartbeat(timeout=30) is not None
        flight.vehicle.goto((-40.0, 40.0))
        flight.poll_for(1.0)
        pilot.mav.command_long_send(1, 1, mm.CMD_DO_SET_MODE, 0, 1, mm.RTL, 0, 0, 0, 0, 0)
        flight.poll_until(lambda _: flight.vehicle.fault is not None, "the takeover", 20.0)
        fault = flight.vehicle.fault
        assert fault is not None and fault.kind == "pilot" and "RTL" in fault.reason
        assert flight.poll_for(2.0) == []
        flight.vehicle.finish()  # nothing: the pilot is in charge
        flight.poll_until(lambda _: flight.state() is AutopilotState.LANDED, "RTL", 120.0)
    finally:
        pilot.close()
