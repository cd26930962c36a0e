"""Nothing ahead of the Reveal, on a real bus (issue 19 §3, `swarmd.disclosure`).

Five real `swarmd` processes fly the conftest's mission through a real router, each
with `--gcs` towards one UDP port. The test listens to everything they publish: a
Zenoh client subscribed to `geoswarm/**` and the GCS socket, each sample stamped with
the wall clock when it arrived. A drone logs `revealed` (wall time) just after its
Reveal is on the bus, so a sample that arrived before that was sent before it. None
of them, telemetry or MAVLink, may show a position within the mission's tolerance of
a point before that point's Reveal.
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import msgpack
import pytest
import zenoh
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from swarmd import eventlog as el
from swarmd.codec import Decoder, unframe
from swarmd.core.messages import Reveal
from swarmd.geodesy import geodetic_to_enu
from swarmd.mission import load_manifest
from swarmd.transport.session_config import zenoh_config
from tests.integration.conftest import Processes, endpoint, free_port

pytestmark = pytest.mark.integration
DRONES = 5  # the conftest's mission
Heard = list[tuple[float, str, bytes]]  # (arrival wall s, key or "gcs", payload)


class GCSSocket:
    """Every datagram that reaches a UDP port, with its arrival time, in a thread."""

    def __init__(self, heard: Heard) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = int(self.sock.getsockname()[1])
        self.heard, self._stop = heard, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            self.heard.append((time.time(), "gcs", data))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=10)
        self.sock.close()


def listen_and_fly(procs: Processes, mission: Path) -> Heard:
    heard: Heard = []
    port = free_port()
    procs.router("router", port)
    config = zenoh_config("client", connect=[endpoint(port)], multicast=False)
    gcs = GCSSocket(heard)
    with zenoh.open(config) as session:
        session.declare_subscriber(
            "geoswarm/**",
            lambda s: heard.append((time.time(), str(s.key_expr), s.payload.to_bytes())),
        )
        drones = [
            procs.swarmd(mission, i, port, "--time-scale", "10", "--gcs",
                         f"udpout:127.0.0.1:{gcs.port}")
            for i in range(DRONES)
        ]  # fmt: skip
        for i, proc in enumerate(drones):
            try:
                assert proc.wait(timeout=300) == 0, procs.output(f"drone-{i}")
            except subprocess.TimeoutExpired:
                pytest.fail(f"drone {i} still running after 300 s")
    gcs.close()
    return list(heard)


def positions(heard: Heard, mission_id: str, drone: int, origin: Any) -> list[tuple[float, Any]]:
    """(arrival, ENU position) of every telemetry sample and GLOBAL_POSITION_INT of `drone`."""
    out: list[tuple[float, Any]] = []
    parser = mavlink2.MAVLink(None)
    for t, key, payload in heard:
        if key == f"geoswarm/{mission_id}/telemetry/{drone}":
            out.append((t, tuple(msgpack.unpackb(payload)["pos_enu_m"])))
        elif key == "gcs":
            for m in parser.parse_buffer(payload) or []:
                if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == drone + 1:
                    enu = geodetic_to_enu(m.lat / 1e7, m.lon / 1e7, m.alt / 1000, origin)
                    out.append((t, tuple(enu[:2])))
    return out


def test_no_published_position_is_near_a_point_before_its_reveal(
    procs: Processes, mission: Path
) -> None:
    os.environ["MAVLINK20"] = "1"
    heard = listen_and_fly(procs, mission)
    manifest = load_manifest(mission / "manifest.json")
    decoder = Decoder.from_manifest(manifest)
    points: dict[tuple[int, int], Any] = {}
    for _, key, payload in heard:
        if "/reveal/" in key:
            m = decoder.decode(unframe(payload, manifest.drones))
            assert isinstance(m, Reveal)
            points.setdefault((int(m.header.sender), m.header.step), m.pos_enu_m)
    assert len(points) == DRONES * manifest.waypoints  # the listener heard every Reveal
    for drone in range(DRONES):
        entries = el.read_log(procs.workdir / f"drone-{drone}.jsonl")
        revealed: dict[int, float] = {}
        for e in entries:
            if isinstance(e.record, el.Revealed):
                revealed.setdefault(e.record.step, e.t_wall_s)
        shown = positions(heard, manifest.mission_id, drone, manifest.origin)
        assert len(shown) > 20
        for step, at in revealed.items():
            point = points[(drone, step)]
            before = [p for t, p in shown if t < at]
            assert before and min(math.dist(p, point) for p in before) > manifest.tolerance_m
        # And the drone is shown at its step-0 point once that is public.
        after = [p for t, p in shown if revealed[0] < t < revealed[1]]
        assert min(math.dist(p, points[(drone, 0)]) for p in after) < manifest.tolerance_m
