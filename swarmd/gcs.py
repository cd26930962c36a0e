"""MAVLink telemetry out: every drone shows itself to a ground station (`swarmd --gcs URL`).

Each drone speaks as system id drone + 1, component 1, a quadrotor with a generic
autopilot (so a ground station draws it as a vehicle), and sends:

  HEARTBEAT            every HEARTBEAT_PERIOD_S wall seconds
  GLOBAL_POSITION_INT  on every telemetry tick of the daemon (0.25 s wall): where the
                       vehicle may be shown to be (`swarmd.disclosure`: from a flight to
                       its secret point until its Reveal, the last public position, at
                       rest), mission ENU turned into WGS-84 with the manifest's origin
  STATUSTEXT           one per decision, abstention, withdrawal, exclusion, abort, finish

That works with any vehicle, the kinematic one included: a ground station shows the
whole swarm moving and deciding with no autopilot anywhere. An ArduPilot autopilot
keeps its own link and system id; docs/autopilot.md says how to watch both.

`GCSEncoder` turns plain values into packet bytes and does no I/O. `GCSTelemetry`
decides what goes out when (the daemon's observer: `on_action` and `on_telemetry`) and
hands the bytes to an injected `send`. `UDPSender` is the one piece with a socket.
The URL is `udpout:HOST:PORT`, where the ground station listens (for MAVProxy,
`--master=udpin:0.0.0.0:PORT`).
"""

from __future__ import annotations

import contextlib
import math
import socket
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from swarmd.core import events as ev
from swarmd.core.messages import DroneId
from swarmd.disclosure import PositionDisclosure
from swarmd.errors import ConfigError
from swarmd.geodesy import enu_to_geodetic
from swarmd.mission import Origin
from swarmd.observers import check_gcs_url
from swarmd.vehicle.autopilot import AutopilotState, AutopilotVehicle
from swarmd.vehicle.base import Vehicle

HEARTBEAT_PERIOD_S = 1.0  # wall
COMPONENT = 1  # MAV_COMP_ID_AUTOPILOT1
MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_GENERIC = 0
MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MODE_FLAG_GUIDED_ENABLED = 8
MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 3, 4
SEVERITY_CRITICAL, SEVERITY_WARNING, SEVERITY_NOTICE, SEVERITY_INFO = 2, 4, 5, 6
TEXT_BYTES = 50  # STATUSTEXT's text field
HEADING_UNKNOWN = 65535
MOVING_M_S = 0.5  # slower than this, a heading means nothing
_AIRBORNE = frozenset(
    {
        AutopilotState.ARMED,
        AutopilotState.FLYING,
        AutopilotState.LANDING,
        AutopilotState.RETURNING,
        AutopilotState.HOLDING,
        AutopilotState.PILOT,
    }
)


def parse_gcs_url(url: str) -> tuple[str, int]:
    """(host, port) of `udpout:HOST:PORT`; ConfigError for anything else."""
    check_gcs_url(url)
    host, _, port = url.partition(":")[2].rpartition(":")
    return host, int(port)


def system_id(drone: DroneId) -> int:
    """The MAVLink system id a drone speaks as: drone + 1 (0 is the broadcast id)."""
    if not 0 <= drone < 255:
        raise ConfigError(f"drone {drone} has no MAVLink system id (ids go up to 254)")
    return int(drone) + 1


def status_of(action: ev.Action) -> tuple[int, str] | None:
    """The STATUSTEXT (severity, text) that reports `action`; None for the others."""
    a = action
    if isinstance(a, ev.Decided):
        where = ",".join(f"{x:.1f}" for x in a.waypoint_enu_m)
        how = "adopted" if a.adopted else "decided"
        return SEVERITY_INFO, f"step {a.step} {how} {where}"
    if isinstance(a, ev.Abstained):
        return SEVERITY_WARNING, f"step {a.step} abstained: {a.reason}"
    if isinstance(a, ev.Withdrew):
        return SEVERITY_WARNING, f"step {a.step} withdrew: {a.reason}"
    if isinstance(a, ev.Excluded):
        return SEVERITY_NOTICE, f"excluded drone {int(a.drone)}: {a.reason}"
    if isinstance(a, ev.Aborted):
        return SEVERITY_CRITICAL, f"aborted at step {a.step}: {a.reason}"
    if isinstance(a, ev.Finished):
        return SEVERITY_INFO, "mission finished"
    return None


class GCSEncoder:
    """Packets of one system as bytes (MAVLink 2, with our own sequence numbers)."""

    def __init__(self, system: int) -> None:
        self._mav = mavlink2.MAVLink(None, system, COMPONENT)

    def heartbeat(self, *, active: bool, armed: bool) -> bytes:
        base_mode = MODE_FLAG_CUSTOM_MODE_ENABLED | MODE_FLAG_GUIDED_ENABLED
        if armed:
            base_mode |= MODE_FLAG_SAFETY_ARMED
        status = MAV_STATE_ACTIVE if active else MAV_STATE_STANDBY
        msg = mavlink2.MAVLink_heartbeat_message(
            MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_GENERIC, base_mode, 0, status, 3
        )
        return self._pack(msg)

    def position(
        self,
        pos_enu_m: tuple[float, ...],
        vel_enu_m_s: tuple[float, ...],
        origin: Origin,
        boot_ms: int,
    ) -> bytes:
        """GLOBAL_POSITION_INT of an ENU point (a 2-D one sits at the origin's altitude)."""
        lat, lon, alt_m = enu_to_geodetic(pos_enu_m, origin)
        up_m = pos_enu_m[2] if len(pos_enu_m) > 2 else 0.0
        ve, vn = vel_enu_m_s[0], vel_enu_m_s[1]
        vu = vel_enu_m_s[2] if len(vel_enu_m_s) > 2 else 0.0
        msg = mavlink2.MAVLink_global_position_int_message(
            boot_ms & 0xFFFFFFFF,
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt_m * 1000),
            round(up_m * 1000),
            _cm_s(vn),
            _cm_s(ve),
            _cm_s(-vu),  # MAVLink's z points down
            _heading_cdeg(ve, vn),
        )
        return self._pack(msg)

    def text(self, severity: int, text: str) -> bytes:
        raw = text.encode("utf-8")[:TEXT_BYTES]
        return self._pack(mavlink2.MAVLink_statustext_message(severity, raw, 0, 0))

    def _pack(self, msg: mavlink2.MAVLink_message) -> bytes:
        data = bytes(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256
        return data


def _cm_s(speed_m_s: float) -> int:
    return max(-32768, min(32767, round(speed_m_s * 100)))


def _heading_cdeg(east_m_s: float, north_m_s: float) -> int:
    if math.hypot(east_m_s, north_m_s) < MOVING_M_S:
        return HEADING_UNKNOWN
    return round(math.degrees(math.atan2(east_m_s, north_m_s)) % 360 * 100) % 36000


class GCSTelemetry:
    """One drone's telemetry to a ground station (module docstring)."""

    def __init__(
        self,
        drone: DroneId,
        vehicle: Vehicle,
        origin: Origin,
        send: Callable[[bytes], None],
        *,
        clock: Callable[[], float] = time.monotonic,
        disclosure: PositionDisclosure | None = None,
    ) -> None:
        self.vehicle, self.origin, self.send, self.clock = vehicle, origin, send, clock
        self.disclosure = disclosure
        self._shown_changes = 0
        self.encoder = GCSEncoder(system_id(drone))
        self.autopilot = vehicle if isinstance(vehicle, AutopilotVehicle) else None
        self.active = False  # the mission clock is running and the mission not over
        self._booted_s = clock()
        self._next_heartbeat_s = -math.inf
        self._last: tuple[float, tuple[float, ...]] | None = None  # (mission s, position)

    def on_action(self, action: ev.Action, now_s: float) -> None:
        """A core action: a STATUSTEXT for those that `status_of` reports."""
        self.active = not isinstance(action, ev.Finished | ev.Aborted)
        said = status_of(action)
        if said is not None:
            self.send(self.encoder.text(*said))

    def on_telemetry(self, now_s: float | None) -> None:
        """A tick: the HEARTBEAT when due, then the position (`now_s` None: no mission
        clock yet, or any more)."""
        wall = self.clock()
        if now_s is not None and self._last is None:
            self.active = True
        if wall >= self._next_heartbeat_s:
            self._next_heartbeat_s = wall + HEARTBEAT_PERIOD_S
            self.send(self.encoder.heartbeat(active=self.active, armed=self._armed()))
        if self.autopilot is not None and self.autopilot.autopilot_state not in _AIRBORNE:
            return  # before its EKF has a position, an autopilot's estimate is nowhere
        pos = self._position()
        boot_ms = round((wall - self._booted_s) * 1000)
        self.send(self.encoder.position(pos, self._velocity(pos, now_s), self.origin, boot_ms))

    def _position(self) -> tuple[float, ...]:
        if self.disclosure is None:
            return tuple(float(x) for x in self.vehicle.position_enu_m)
        if self.disclosure.changes != self._shown_changes:
            # Withheld or disclosed since the last tick: the shown position jumped, and
            # a velocity across the jump would be made up (or point at the secret).
            self._shown_changes, self._last = self.disclosure.changes, None
        return self.disclosure.position_enu_m()

    def _velocity(self, pos: tuple[float, ...], now_s: float | None) -> tuple[float, ...]:
        last, self._last = self._last, None if now_s is None else (now_s, pos)
        if now_s is None or last is None or now_s <= last[0]:
            return (0.0,) * len(pos)
        dt_s = now_s - last[0]
        return tuple((b - a) / dt_s for a, b in zip(last[1], pos, strict=True))

    def _armed(self) -> bool:
        if self.autopilot is None:
            return self.active
        return self.autopilot.autopilot_state in _AIRBORNE


class UDPSender:
    """Datagrams to `udpout:HOST:PORT`; a ground station that is not listening (or a
    full buffer) loses telemetry, never the drone."""

    def __init__(self, url: str) -> None:
        host, port = parse_gcs_url(url)
        try:
            infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
        except socket.gaierror as err:
            raise ConfigError(f"--gcs {url}: cannot resolve {host} ({err.strerror})") from None
        self.address = infos[0][4]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)

    def send(self, data: bytes) -> None:
        with contextlib.suppress(OSError):
            self.sock.sendto(data, self.address)

    def close(self) -> None:
        self.sock.close()


__all__ = [
    "GCSEncoder",
    "GCSTelemetry",
    "UDPSender",
    "parse_gcs_url",
    "status_of",
    "system_id",
]
