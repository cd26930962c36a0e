"""Nothing ahead of the Reveal (swarmd.disclosure): the rule alone, then a whole
mission on the fake network with every telemetry sample and every GCS packet a drone
sends checked against the points its Reveals publish."""

from __future__ import annotations

import math
import random
from pathlib import Path
from typing import Any

import msgpack
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from launcher.planning.plan import PlannedMission, PlanRequest, plan_mission
from swarmd.codec import Decoder, unframe
from swarmd.core.messages import DroneId, Reveal
from swarmd.daemon import Daemon
from swarmd.disclosure import PositionDisclosure
from swarmd.gcs import HEADING_UNKNOWN, GCSTelemetry
from swarmd.geodesy import geodetic_to_enu
from swarmd.transport import keys
from swarmd.vehicle.base import spec_for
from swarmd.vehicle.kinematic import KinematicVehicle
from tests.unit.swarmd.test_daemon import FakeClock, FakeNetwork, fly, make_daemon


class Standing:
    """A vehicle that is wherever the test puts it."""

    def __init__(self, *pos: float) -> None:
        self.position_enu_m = pos


def test_the_launch_point_is_shown_until_the_first_flight() -> None:
    vehicle = Standing(0.0, 0.0)
    shown = PositionDisclosure(vehicle, steps=2)  # type: ignore[arg-type]
    vehicle.position_enu_m = (1.0, 2.0)
    assert shown.position_enu_m() == (1.0, 2.0) and not shown.withholding


def test_a_flight_to_a_secret_point_holds_the_last_public_position() -> None:
    vehicle = Standing(0.0, 0.0)
    shown = PositionDisclosure(vehicle, steps=2)  # type: ignore[arg-type]
    shown.flying(0)
    vehicle.position_enu_m = (50.0, 60.0)  # flying, then at its point, measuring, committing
    assert shown.position_enu_m() == (0.0, 0.0) and shown.withholding
    shown.revealed(0)
    assert shown.position_enu_m() == (50.0, 60.0) and not shown.withholding
    assert shown.changes == 2


def test_only_the_reveal_of_the_step_flown_to_discloses() -> None:
    vehicle = Standing(0.0, 0.0)
    shown = PositionDisclosure(vehicle, steps=3)  # type: ignore[arg-type]
    shown.flying(0)
    vehicle.position_enu_m = (5.0, 5.0)
    shown.flying(1)  # withdrew at step 0 (jammed): its step-0 point stays its own
    vehicle.position_enu_m = (9.0, 9.0)
    shown.revealed(0)  # a late reveal of step 0 (a hook's) does not open step 1
    assert shown.position_enu_m() == (0.0, 0.0)
    shown.revealed(1)
    assert shown.position_enu_m() == (9.0, 9.0)


@pytest.mark.parametrize("leg", [2, -1])  # the final leg, and home after an abort
def test_a_flight_to_a_public_place_changes_nothing(leg: int) -> None:
    vehicle = Standing(0.0, 0.0)
    shown = PositionDisclosure(vehicle, steps=2)  # type: ignore[arg-type]
    shown.flying(leg)
    vehicle.position_enu_m = (3.0, 4.0)
    assert shown.position_enu_m() == (3.0, 4.0)
    shown.flying(1)
    shown.flying(-1)  # aborted before its Reveal: still withheld on the way home
    vehicle.position_enu_m = (0.0, 1.0)
    assert shown.position_enu_m() == (3.0, 4.0)


# ---- a whole mission -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def planned() -> PlannedMission:
    return plan_mission(PlanRequest(drones=5, dim=2, seed=21, waypoints=3, faults=0))


def fly_watched(planned: PlannedMission, tmp_path: Path) -> tuple[FakeNetwork, list[Any]]:
    """Fly the mission; every GCS packet of every drone, each with how many bus
    publishes its drone had made when it was sent (so the two channels interleave)."""
    network = FakeNetwork(FakeClock())
    gcs_sent: list[tuple[int, int, bytes]] = []
    daemons: list[Daemon] = []
    for i in range(planned.manifest.drones):
        vehicle = KinematicVehicle(spec_for(planned.manifest, i, seed=i), random.Random(i))
        shown = PositionDisclosure(vehicle, planned.manifest.waypoints)

        def send(data: bytes, i: int = i) -> None:
            # The bus exists by the time anything is sent: make_daemon joins it.
            gcs_sent.append((i, len(network.buses[DroneId(i)].sent), data))

        gcs = GCSTelemetry(
            DroneId(i), vehicle, planned.manifest.origin, send, clock=network.clock,
            disclosure=shown,
        )  # fmt: skip
        daemons.append(
            make_daemon(
                planned,
                network,
                i,
                tmp_path,
                vehicle=vehicle,
                disclosure=shown,
                on_telemetry=gcs.on_telemetry,
            )
        )
    assert set(fly(daemons, network.clock).values()) == {daemons[0].status}
    return network, gcs_sent


def reveals(planned: PlannedMission, sent: list[tuple[str, bytes]]) -> dict[int, tuple[int, Any]]:
    """step -> (index in `sent` of the drone's first Reveal of it, the revealed point)."""
    decoder = Decoder.from_manifest(planned.manifest)
    first: dict[int, tuple[int, Any]] = {}
    for index, (key, payload) in enumerate(sent):
        if "/reveal/" not in key:
            continue
        message = decoder.decode(unframe(payload, planned.manifest.drones))
        assert isinstance(message, Reveal)
        first.setdefault(message.header.step, (index, message.pos_enu_m))
    return first


def test_no_channel_shows_a_point_before_its_reveal(
    planned: PlannedMission, tmp_path: Path
) -> None:
    network, gcs_sent = fly_watched(planned, tmp_path)
    m = planned.manifest
    tolerance_m = m.tolerance_m
    parser = mavlink2.MAVLink(None)
    for drone in range(m.drones):
        sent = network.buses[DroneId(drone)].sent
        points = reveals(planned, sent)
        assert sorted(points) == list(range(m.waypoints))
        telemetry = [
            (i, tuple(msgpack.unpackb(p)["pos_enu_m"]))
            for i, (k, p) in enumerate(sent)
            if k == keys.telemetry(m.mission_id, DroneId(drone))
        ]
        gcs = []
        for who, index, data in gcs_sent:
            for msg in parser.parse_buffer(data) or []:
                if who == drone and msg.get_type() == "GLOBAL_POSITION_INT":
                    pos = geodetic_to_enu(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000, m.origin)
                    gcs.append((index, tuple(pos[:2]), msg))
        assert len(telemetry) > 20 and len(gcs) > 20
        for step, (revealed_at, point) in points.items():
            before = [p for i, p in telemetry if i < revealed_at]
            before += [p for i, p, _ in gcs if i <= revealed_at]  # sent before the Reveal
            assert min(math.dist(p, point) for p in before) > tolerance_m, (drone, step)
            # Not where it is heading either: a held position is shown at rest.
            moving = [g for i, _, g in gcs if i <= revealed_at and g.hdg != HEADING_UNKNOWN]
            assert all(_aims_away(g, p0, point) for g, p0 in _with_pos(moving, m.origin))
            # After it, the true track again: the drone is shown at its point (the last
            # step's decision can come before the next telemetry tick).
            after = [p for i, p in telemetry if i > revealed_at]
            if step < m.waypoints - 1:
                assert min(math.dist(p, point) for p in after) < tolerance_m, (drone, step)


def _with_pos(msgs: list[Any], origin: Any) -> list[tuple[Any, tuple[float, ...]]]:
    return [
        (g, tuple(geodetic_to_enu(g.lat / 1e7, g.lon / 1e7, g.alt / 1000, origin)[:2]))
        for g in msgs
    ]


def _aims_away(msg: Any, pos: tuple[float, ...], point: tuple[float, ...]) -> bool:
    """Whether a moving drone's velocity points more than 10 degrees off `point`."""
    to_point = (point[0] - pos[0], point[1] - pos[1])
    velocity = (msg.vy / 100, msg.vx / 100)  # (east, north)
    cos = (to_point[0] * velocity[0] + to_point[1] * velocity[1]) / (
        math.hypot(*to_point) * math.hypot(*velocity)
    )
    return bool(cos < math.cos(math.radians(10)))
