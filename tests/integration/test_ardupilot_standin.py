"""The ardupilot backend over real TCP on 127.0.0.1, against the ArduCopter stand-in.

The stand-in runs in a thread at speedup 10 (`tests.fakes.arducopter_tcp`), the
backend opens it with pymavlink exactly as it would open a SITL's port 5760, and
every wait polls against a generous deadline.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from swarmd.cli import main
from swarmd.core import events as ev
from swarmd.errors import VehicleError
from swarmd.geodesy import enu_to_geodetic
from swarmd.mission import Origin, load_manifest
from swarmd.vehicle.ardupilot import ArduPilotVehicle
from swarmd.vehicle.autopilot import AutopilotOptions, AutopilotState
from swarmd.vehicle.base import VehicleEvent, VehicleSpec
from swarmd.vehicle.rf import Emitter
from tests.fakes.arducopter import LAND, RTL, FakeArduCopter, FakeConfig
from tests.fakes.arducopter_tcp import StandinServer
from tests.integration.conftest import Processes, free_port

SPEEDUP = 10.0
DEADLINE_S = 30.0  # wall: generous on a loaded two-core machine


class Flight:
    """A backend on a stand-in, and the mission clock at SPEEDUP."""

    def __init__(self, server: StandinServer, options: AutopilotOptions | None = None) -> None:
        self.server = server
        self.notes: list[str] = []
        spec = VehicleSpec(
            0, 2, (0.0, 0.0), 10.0, 1.0, 0.5, 1,
            origin=Origin(*server.config.home),
            autopilot=options or AutopilotOptions(server.url),
        )  # fmt: skip
        self.vehicle = ArduPilotVehicle(spec, note=self.notes.append)
        self.t0 = time.monotonic()

    def now_s(self) -> float:
        return (time.monotonic() - self.t0) * SPEEDUP

    def prepare(self) -> None:
        assert self.vehicle.prepare(DEADLINE_S)
        self.t0 = time.monotonic()

    def poll_until(
        self, done: Callable[[list[VehicleEvent]], bool], what: str
    ) -> list[VehicleEvent]:
        events: list[VehicleEvent] = []
        end = time.monotonic() + DEADLINE_S
        while not done(events):
            if time.monotonic() > end:
                pytest.fail(f"timed out waiting for {what}; notes: {self.notes[-5:]}")
            events += self.vehicle.poll(self.now_s())
            time.sleep(0.01)
        return events

    def copter(self) -> FakeArduCopter:
        copter = self.server.copter
        assert copter is not None
        return copter


@pytest.fixture
def flight() -> Iterator[Flight]:
    with StandinServer(FakeConfig(ekf_ready_s=10.0), speedup=SPEEDUP) as server:
        f = Flight(server)
        try:
            f.prepare()
            yield f
        finally:
            f.vehicle.finish()
            f.vehicle.close()


def arrived(events: list[VehicleEvent]) -> bool:
    return any(isinstance(e, ev.Arrived) for e in events)


def test_takeoff_goto_and_land_over_tcp(flight: Flight) -> None:
    assert flight.copter().airborne and flight.copter().armed
    flight.vehicle.goto((60.0, 40.0))
    events = flight.poll_until(arrived, "arrival")
    assert math.dist(flight.vehicle.position_enu_m, (60.0, 40.0)) <= 1.0
    got = flight.poll_until(lambda e: sum(isinstance(x, ev.Fix) for x in e) >= 10, "fixes")
    assert all(math.dist(f.pos_enu_m, (60.0, 40.0)) < 2.0 for f in got if isinstance(f, ev.Fix))
    assert any(isinstance(e, ev.Fix) for e in events)
    flight.vehicle.finish()
    assert flight.copter().mode == LAND
    landed = AutopilotState.LANDED
    flight.poll_until(lambda _: flight.vehicle.autopilot_state is landed, "landing")
    assert not flight.copter().armed and flight.copter().pos[2] == 0.0


def test_a_dropped_link_is_lost_then_back(flight: Flight) -> None:
    flight.server.act(lambda c: c.drop_link())
    started = time.monotonic()
    flight.poll_until(lambda _: flight.vehicle.fault is not None, "the loss")
    assert 2.5 < time.monotonic() - started < 10.0  # ~3 s without a HEARTBEAT
    fault = flight.vehicle.fault
    assert fault is not None and fault.kind == "lost" and not fault.final
    flight.server.act(lambda c: c.restore_link())
    flight.poll_until(lambda _: flight.vehicle.fault is None, "the link back")


def test_a_closed_link_is_lost_for_good(flight: Flight) -> None:
    flight.server.act(lambda c: c.hang_up())
    flight.poll_until(lambda _: flight.vehicle.fault is not None, "the loss")
    fault = flight.vehicle.fault
    assert fault is not None and fault.kind == "lost" and fault.final


def test_a_pilot_taking_over_is_never_fought(flight: Flight) -> None:
    flight.vehicle.goto((300.0, 0.0))
    flight.poll_until(lambda _: len(flight.copter().record.setpoints) >= 2, "setpoints")
    flight.server.act(lambda c: c.pilot(RTL))
    flight.poll_until(lambda _: flight.vehicle.fault is not None, "the takeover")
    assert flight.vehicle.autopilot_state is AutopilotState.PILOT
    sent = len(flight.copter().record.setpoints)
    flight.poll_until(lambda _: not flight.copter().armed, "the RTL landing")
    flight.vehicle.finish()
    assert len(flight.copter().record.setpoints) == sent and flight.copter().mode == RTL


def test_a_jammer_reaches_the_simulated_gps(flight: Flight) -> None:
    flight.poll_until(lambda e: any(isinstance(x, ev.Fix) for x in e), "a fix")
    flight.vehicle.sense_rf(Emitter("j", "jam", (0.0, 0.0), 50.0), flight.now_s())
    flight.poll_until(lambda _: not flight.copter().gps_enabled, "SIM_GPS1_ENABLE = 0")
    flight.poll_until(lambda _: any("fix lost" in n for n in flight.notes), "a report, no fix")
    start = flight.vehicle.autopilot_time_s
    assert start is not None
    ten_periods = flight.poll_until(
        lambda _: (flight.vehicle.autopilot_time_s or 0.0) >= start + 2.0, "ten GPS periods"
    )
    assert [e for e in ten_periods if isinstance(e, ev.Fix)] == []


def test_a_sitl_falling_behind_is_measured() -> None:
    with StandinServer(FakeConfig(ekf_ready_s=10.0), speedup=SPEEDUP, rate=0.8) as server:
        f = Flight(server)
        f.prepare()
        f.poll_until(lambda _: (f.vehicle.clock_drift_s or 0) > 8.0, "a drift of 8 s")
        drift = f.vehicle.clock_drift_s
        assert drift is not None and drift == pytest.approx(0.2 * f.now_s(), rel=0.3)
        f.vehicle.finish()
        f.vehicle.close()


def test_a_port_nobody_listens_on_is_a_clear_error() -> None:
    url = f"tcp:127.0.0.1:{free_port()}"
    spec = VehicleSpec(
        0, 2, (0.0, 0.0), 10.0, 1.0, 0.5, 1,
        origin=Origin(47.0, 8.0, 400.0),
        autopilot=AutopilotOptions(url, connect_timeout_s=2.0),
    )  # fmt: skip
    vehicle = ArduPilotVehicle(spec, note=lambda _: None)
    with pytest.raises(VehicleError, match=r"no HEARTBEAT .* within 2 s .*cannot open"):
        vehicle.prepare(10.0)


@pytest.fixture
def restored_signals() -> Iterator[None]:
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for signo, handler in saved.items():
            signal.signal(signo, handler)


def test_swarmd_names_the_arming_refusal_and_exits_2(
    mission: Path, restored_signals: None, capsys: pytest.CaptureFixture[str]
) -> None:
    config = FakeConfig(ekf_ready_s=10_000.0, position_s=1.0)
    with StandinServer(config, speedup=SPEEDUP) as server:
        argv = ["--manifest", f"{mission}/manifest.json", "--clue", f"{mission}/clues/drone-0.json"]
        argv += ["--vehicle", "ardupilot", "--mavlink", server.url, "--ready-timeout", "3"]
        assert main(argv) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[-1].startswith("swarmd: error: vehicle not ready after 3 s (waiting_ekf")
    assert "arm: FAILED (PreArm: Need Position Estimate)" in err[-1]


# ---- a whole mission ---------------------------------------------------------------------


@pytest.mark.integration
def test_five_drones_fly_a_mission_on_five_standin_autopilots(
    procs: Processes, mission: Path
) -> None:
    manifest = load_manifest(mission / "manifest.json")
    home = enu_to_geodetic(manifest.launch_enu_m, manifest.origin)  # all start at A
    config = FakeConfig(ekf_ready_s=20.0, speed_m_s=manifest.timing.cruise_speed_m_s, home=home)
    port = free_port()
    with contextlib.ExitStack() as stack:
        servers = [stack.enter_context(StandinServer(config, speedup=SPEEDUP)) for _ in range(5)]
        procs.router("router", port)
        drones = [
            procs.swarmd(
                mission, i, port, "--time-scale", str(SPEEDUP),
                "--vehicle", "ardupilot", "--mavlink", servers[i].url,
            )
            for i in range(5)
        ]  # fmt: skip
        for i, proc in enumerate(drones):
            try:
                code = proc.wait(timeout=300)
            except subprocess.TimeoutExpired:
                pytest.fail(f"drone {i} still running after 300 s")
            assert code == 0, procs.output(f"drone-{i}")
        copters = [s.copter for s in servers]
    truth = json.loads((mission / "truth.json").read_text())["waypoints_enu_m"]
    for i, copter in enumerate(copters):
        assert copter is not None and copter.record.modes[-1][1] == "LAND"
        assert len(copter.record.setpoints) >= 2  # it flew the steps' legs
        records = [json.loads(line) for line in (procs.workdir / f"drone-{i}.jsonl").open()]
        decided = [r for r in records if r["event"] == "decided"]
        assert sorted(r["step"] for r in decided) == [0, 1]
        for r in decided:
            assert math.dist(r["waypoint_enu_m"], truth[r["step"]]) < manifest.error_bound_m
        assert "airborne at" in procs.output(f"drone-{i}")
