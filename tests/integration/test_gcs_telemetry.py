"""`swarm run --gcs udpout:127.0.0.1:PORT`: a MAVLink listener (what MAVProxy's
`--master=udpin:...` is) sees every drone as its own system, where its log says it
is whenever that is public (`swarmd.disclosure`: not from a flight to a step's point
until the drone's Reveal of it), and hears what it decided. Kinematic drones: no
autopilot is needed for this."""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from swarmd import eventlog as el
from swarmd.geodesy import geodetic_to_enu
from swarmd.mission import load_manifest

DRONES = 5  # the conftest's mission
MARGIN_S = 0.3  # wall: a logged point this close to a Fly or a Reveal may fall either side


def _disclosed(entries: list[Any], entry: Any, steps: int) -> bool:
    """Whether the log shows `entry` as a Position logged clear of every withheld
    window: from a Fly of step s (0 <= s < K) to the Reveal of step s."""
    if not isinstance(entry.record, el.Position):
        return False
    t = entry.t_wall_s
    flights = [e for e in entries if isinstance(e.record, el.Fly) and 0 <= e.record.step < steps]
    reveals = [e for e in entries if isinstance(e.record, el.Revealed)]
    for fly in flights:
        ends = [r.t_wall_s for r in reveals if r.record.step == fly.record.step]
        until = min(ends, default=math.inf)
        if fly.t_wall_s - MARGIN_S <= t <= until + MARGIN_S:
            return False
    return True


class Listener:
    """Every MAVLink message that reaches a UDP port, collected in a thread."""

    def __init__(self) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind(("127.0.0.1", 0))
            self.port = int(probe.getsockname()[1])
        os.environ["MAVLINK20"] = "1"
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}")
        self.messages: list[Any] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.2)
            if msg is not None and msg.get_type() != "BAD_DATA":
                self.messages.append(msg)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=10)
        self.conn.close()

    def of(self, kind: str, system: int) -> list[Any]:
        return [m for m in self.messages if m.get_type() == kind and m.get_srcSystem() == system]


@pytest.fixture
def listener() -> Iterator[Listener]:
    heard = Listener()
    try:
        yield heard
    finally:
        heard.close()


@pytest.mark.integration
def test_a_ground_station_sees_every_drone_where_its_log_says(
    mission: Path, listener: Listener
) -> None:
    argv = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--json"]
    argv += ["--gcs", f"udpout:127.0.0.1:{listener.port}"]
    done = subprocess.run(argv, capture_output=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr.decode(errors="replace")[-2000:]
    manifest = load_manifest(mission / "manifest.json")
    origin, waypoints = manifest.origin, manifest.waypoints
    systems = {m.get_srcSystem() for m in listener.messages if m.get_type() == "HEARTBEAT"}
    assert systems == set(range(1, DRONES + 1))
    for drone in range(DRONES):
        system = drone + 1
        entries = el.read_log(mission / "results" / "logs" / f"drone-{drone}.jsonl")
        track = [p.pos_enu_m for p in el.entries_of(entries, el.Position)]
        shown = [
            e.record.pos_enu_m
            for e in entries
            if isinstance(e.record, el.Position) and _disclosed(entries, e, waypoints)
        ]
        positions = listener.of("GLOBAL_POSITION_INT", system)
        assert len(positions) > 10 and len(track) > 2
        heard = [
            geodetic_to_enu(p.lat / 1e7, p.lon / 1e7, p.alt / 1000, origin)[:2] for p in positions
        ]
        # It ends where its log ends (a 2-D track; the log thins points 1 m apart) ...
        assert math.dist(heard[-1], track[-1]) < 1.5
        # ... and every point logged while its position was public was heard, to the
        # fix's 1e-7 degree (about 1 cm); while it flew to a point, it was held (a
        # drone moves little while public: it hovers at revealed points, then ends).
        for point in shown:
            assert min(math.dist(point, h) for h in heard) < 0.05
        texts = [t.text for t in listener.of("STATUSTEXT", system)]
        decided = [t for t in texts if t.startswith(("step 0 decided", "step 0 adopted"))]
        assert decided and texts[-1] == "mission finished", texts
