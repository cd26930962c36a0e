"""A stand-in for an ArduCopter SITL: everything the ardupilot backend relies on.

`FakeArduCopter` speaks MAVLink 2 over any `swarmd.vehicle.mavlink_link.Link` end
(in memory for unit tests, TCP in `tests.fakes.arducopter_tcp`) and is advanced with
its own simulated time by `step(now_s)`; it never reads a clock. Like ArduCopter:

- HEARTBEAT at 1 Hz (MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_TYPE_QUADROTOR, custom_mode);
  the other streams only once asked for with MAV_CMD_SET_MESSAGE_INTERVAL, at the
  asked interval; GLOBAL_POSITION_INT reads 0, 0 until the EKF has a position.
- The EKF has a position `position_s` after boot and passes the pre-arm checks
  `ekf_ready_s` after boot (and only while the GPS works): until then arming is
  refused (COMMAND_ACK `arm_refusal`, STATUSTEXT "PreArm: ..."). Disarmed, any mode
  change is accepted (ArduCopter/mode.cpp); armed, GUIDED needs the position.
- `mode_switch_s` after boot the RC mode switch is read once and sets its mode
  (STABILIZE), as a SITL's default RC inputs do about a second after boot.
- Armed on the ground with no NAV_TAKEOFF within `auto_disarm_s`: it disarms.
- Every COMMAND_LONG is acked: ACCEPTED, FAILED, or UNSUPPORTED.
- GUIDED follows SET_POSITION_TARGET_GLOBAL_INT (frame 6, mask 0x0DF8 only) at
  `speed_m_s` horizontally and `climb_m_s` vertically; LAND descends and disarms
  on the ground; RTL climbs, flies home and lands; BRAKE and LOITER hold.
- GPS_RAW_INT is the true position plus white noise (`gps_sigma_m`) plus the glitch.
- The SIM_GPS parameters of `naming` ("new": SIM_GPS1_ENABLE / SIM_GPS1_GLTCH_*,
  "old": SIM_GPS_DISABLE / SIM_GPS_GLITCH_*, None: a real vehicle) answer
  PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET. A disabled GPS gives fix_type
  1 (as SITL's does) and, `ekf_failsafe_s` later in GUIDED flight, the EKF failsafe's
  LAND; a glitch offsets the GPS, and the EKF, following it, steers the airframe away.
- STATUSTEXT reasons for a refusal follow its COMMAND_ACK, as ArduPilot's do.
- On demand: `drop_link` (silent both ways), `restore_link`, `hang_up` (close the
  link), and `pilot(mode)` (a pilot or a failsafe switching mode).
"""

from __future__ import annotations

import math
import random
from typing import Any

import pymap3d
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from swarmd.vehicle import mavlink_messages as mm
from swarmd.vehicle.mavlink_link import Link
from tests.fakes.arducopter_config import FakeConfig, Record, sim_params

STABILIZE, GUIDED, LOITER, RTL, LAND, BRAKE = 0, 4, 5, 6, 9, 17
KNOWN_MODES = frozenset(mm.COPTER_MODES)
STREAMABLE = frozenset({1, 24, 33, 193})
NO_INDEX = 65535
RTL_ALT_M = 15.0
Vec3 = list[float]
__all__ = ["BRAKE", "GUIDED", "LAND", "LOITER", "RTL", "STABILIZE", "FakeArduCopter", "FakeConfig"]


class FakeArduCopter:
    """The stand-in (see the module docstring); `step(now_s)` advances it."""

    def __init__(self, link: Link, config: FakeConfig | None = None) -> None:
        self.link = link
        self.config = config or FakeConfig()
        self.rng = random.Random(self.config.seed)
        self.params = sim_params(self.config.naming, self.config.filler_params)
        self.names = list(self.params)
        self.record = Record()
        self.now_s = 0.0
        self.pos: Vec3 = [0.0, 0.0, 0.0]  # true ENU from home, metres
        self.velocity: Vec3 = [0.0, 0.0, 0.0]  # over the last step, m/s
        self.target: Vec3 | None = None
        self.mode = STABILIZE
        self.armed = False
        self.armed_at_s: float | None = None
        self.rtl_leg = ""
        self.jammed_since_s: float | None = None
        self.linked = True
        self._streams: dict[int, list[float]] = {}  # id -> [interval, next due]
        self._next_heartbeat_s = 0.0
        self._param_queue: list[int] = []
        self._list_sent = 0
        self._takeoffs_refused = 0
        self._switch_read = False
        self._after_ack: list[Any] = []  # STATUSTEXTs waiting for the ack they explain

    # ---- faults on demand -------------------------------------------------------------------

    def drop_link(self) -> None:
        """Go silent both ways (a radio out of range)."""
        self.linked = False

    def restore_link(self) -> None:
        self.linked = True

    def hang_up(self) -> None:
        """Close the link for good."""
        self.link.close()

    def pilot(self, mode: int) -> None:
        """A pilot or a failsafe switches the mode."""
        self._set_mode(mode)

    # ---- the loop -----------------------------------------------------------------------------

    def step(self, now_s: float) -> None:
        """Handle what arrived, fly until `now_s`, and send what is due."""
        dt_s = max(0.0, now_s - self.now_s)
        self.now_s = now_s
        incoming = self.link.receive()
        if not self.linked:
            incoming = []
        for msg in incoming:
            self._handle(msg)
        self._fly(dt_s)
        self._failsafes()
        switch_s = self.config.mode_switch_s
        if switch_s is not None and now_s >= switch_s and not self._switch_read:
            self._switch_read = True
            self._set_mode(STABILIZE)
        texts, self._after_ack = self._after_ack, []
        for text in texts:
            self._send(text)
        if self.linked and not self.link.closed:
            self._send_due()

    @property
    def ekf_ready(self) -> bool:
        return self.now_s >= self.config.ekf_ready_s and self.gps_enabled

    @property
    def has_position(self) -> bool:
        position_s = self.config.position_s
        if position_s is None:
            position_s = self.config.ekf_ready_s / 2
        return self.now_s >= min(position_s, self.config.ekf_ready_s)

    @property
    def gps_enabled(self) -> bool:
        if "SIM_GPS1_ENABLE" in self.params:
            return self.params["SIM_GPS1_ENABLE"] != 0
        return self.params.get("SIM_GPS_DISABLE", 0.0) == 0

    @property
    def airborne(self) -> bool:
        return self.pos[2] > 0.2

    def glitch_m(self) -> Vec3:
        """The GPS glitch parameters as an ENU offset in metres."""
        prefix = "SIM_GPS1_GLTCH_" if "SIM_GPS1_GLTCH_X" in self.params else "SIM_GPS_GLITCH_"
        dlat, dlon, dalt = (self.params.get(prefix + a, 0.0) for a in "XYZ")
        lat0, lon0, alt0 = self.config.home
        e, n, u = pymap3d.geodetic2enu(lat0 + dlat, lon0 + dlon, alt0 + dalt, lat0, lon0, alt0)
        return [float(e), float(n), float(u)]

    def estimate(self) -> Vec3:
        """The EKF's position: the airframe as the (glitched) GPS says it is."""
        return [p + g for p, g in zip(self.pos, self.glitch_m(), strict=True)]

    # ---- input --------------------------------------------------------------------------------

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            self._ack(msg, self._command(msg))
        elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
            self._setpoint(msg)
        elif kind == "PARAM_REQUEST_LIST":
            self._param_queue = list(range(len(self.names)))
            self._list_sent = 0
        elif kind == "PARAM_REQUEST_READ":
            index = int(msg.param_index)
            if 0 <= index < len(self.names):
                self._send_param(index, index)
        elif kind == "PARAM_SET":
            self._param_set(str(msg.param_id), float(msg.param_value))

    def _command(self, msg: Any) -> int:
        command = int(msg.command)
        if command == mm.CMD_SET_MESSAGE_INTERVAL:
            return self._interval(int(msg.param1), float(msg.param2))
        if command == mm.CMD_DO_SET_MODE:
            return self._mode_command(int(msg.param2))
        if command == mm.CMD_COMPONENT_ARM_DISARM:
            return self._arm(bool(msg.param1))
        if command == mm.CMD_NAV_TAKEOFF:
            return self._takeoff(float(msg.param7))
        return mm.RESULT_UNSUPPORTED

    def _ack(self, msg: Any, result: int) -> None:
        self.record.commands.append((self.now_s, int(msg.command), result))
        self._send(mavlink2.MAVLink_command_ack_message(int(msg.command), result))
        texts, self._after_ack = self._after_ack, []
        for text in texts:  # ArduPilot queues its reasons: they follow the ack
            self._send(text)

    def _interval(self, message_id: int, interval_us: float) -> int:
        if message_id not in STREAMABLE:
            return mm.RESULT_UNSUPPORTED
        if interval_us < 0:
            self._streams.pop(message_id, None)
        else:
            interval_s = interval_us / 1e6 if interval_us > 0 else 1.0
            self._streams[message_id] = [interval_s, self.now_s]
            self.record.intervals[message_id] = interval_s
        return mm.RESULT_ACCEPTED

    def _mode_command(self, mode: int) -> int:
        if mode not in KNOWN_MODES or mode in self.config.refused_modes:
            return mm.RESULT_FAILED
        # Like ArduCopter, any mode is allowed while disarmed: the arming checks guard.
        if mode in (GUIDED, LOITER, RTL, BRAKE) and self.armed and not self.has_position:
            self._text(4, f"Mode change to {mm.mode_name(mode)} failed: requires position")
            return mm.RESULT_FAILED
        self._set_mode(mode)
        return mm.RESULT_ACCEPTED

    def _arm(self, arm: bool) -> int:
        if not arm:
            self._disarm("disarmed by command")
            return mm.RESULT_ACCEPTED
        if self.armed:
            return mm.RESULT_ACCEPTED
        if not self.ekf_ready:
            self._text(3, self.config.prearm_reason)
            return self.config.arm_refusal
        self.armed, self.armed_at_s = True, self.now_s
        self._text(6, "Arming motors")
        return mm.RESULT_ACCEPTED

    def _takeoff(self, altitude_m: float) -> int:
        if not self.armed or self.mode != GUIDED or self.airborne:
            return mm.RESULT_FAILED
        if self._takeoffs_refused < self.config.refuse_takeoffs:
            self._takeoffs_refused += 1
            return mm.RESULT_FAILED
        self.target = [self.pos[0], self.pos[1], altitude_m]
        self.armed_at_s = None  # taking off: no auto-disarm
        return mm.RESULT_ACCEPTED

    def _setpoint(self, msg: Any) -> None:
        row = (self.now_s, int(msg.coordinate_frame), int(msg.type_mask), int(msg.lat_int))
        self.record.setpoints.append(row)
        ok = msg.coordinate_frame == mm.FRAME_GLOBAL_RELATIVE_ALT_INT
        ok = ok and msg.type_mask == mm.TYPE_MASK_POSITION_ONLY
        if not (ok and self.mode == GUIDED and self.armed and self.airborne):
            return
        lat0, lon0, alt0 = self.config.home
        e, n, _ = pymap3d.geodetic2enu(msg.lat_int / 1e7, msg.lon_int / 1e7, alt0, lat0, lon0, alt0)
        self.target = [float(e), float(n), float(msg.alt)]

    def _param_set(self, name: str, value: float) -> None:
        if name not in self.params:
            return  # ArduPilot answers nothing for a parameter it does not have
        self.params[name] = value
        self.record.param_sets.append((self.now_s, name, value))
        self._send_param(self.names.index(name), NO_INDEX)

    # ---- flight -------------------------------------------------------------------------------

    def _set_mode(self, mode: int) -> None:
        if mode != self.mode:
            self.record.modes.append((self.now_s, mm.mode_name(mode)))
        self.mode = mode
        self.rtl_leg = "climb" if mode == RTL else ""
        if mode in (LOITER, BRAKE, GUIDED):
            self.target = self.estimate() if self.airborne else None

    def _fly(self, dt_s: float) -> None:
        self.velocity = [0.0, 0.0, 0.0]
        if not self.armed or dt_s <= 0:
            self._auto_disarm()
            return
        if self.mode == LAND:
            self._move([*self.estimate()[:2], -1.0], dt_s, down_m_s=self.config.land_m_s)
        elif self.mode == RTL:
            self._fly_rtl(dt_s)
        elif self.target is not None and self.mode in (GUIDED, LOITER, BRAKE):
            self._move(self.target, dt_s)
        if self.pos[2] <= 0 and self.mode in (LAND, RTL) and self.armed:
            self.pos[2] = 0.0
            self._disarm("landed")
        self._auto_disarm()

    def _fly_rtl(self, dt_s: float) -> None:
        est = self.estimate()
        if self.rtl_leg == "climb":
            self._move([est[0], est[1], max(est[2], RTL_ALT_M)], dt_s)
            if est[2] >= RTL_ALT_M - 0.1:
                self.rtl_leg = "home"
        elif self.rtl_leg == "home":
            self._move([0.0, 0.0, est[2]], dt_s)
            if math.hypot(est[0], est[1]) < 0.5:
                self.rtl_leg = "land"
        else:
            self._move([est[0], est[1], -1.0], dt_s, down_m_s=self.config.land_m_s)

    def _move(self, goal: Vec3, dt_s: float, down_m_s: float | None = None) -> None:
        """Steer the estimate towards `goal`: the airframe moves by the same step."""
        est = self.estimate()
        de, dn = goal[0] - est[0], goal[1] - est[1]
        horizontal = math.hypot(de, dn)
        step = min(horizontal, self.config.speed_m_s * dt_s)
        if horizontal > 0:
            self.pos[0] += de / horizontal * step
            self.pos[1] += dn / horizontal * step
        rate = down_m_s if down_m_s is not None else self.config.climb_m_s
        du = goal[2] - est[2]
        before_u = self.pos[2]
        self.pos[2] += math.copysign(min(abs(du), rate * dt_s), du)
        self.pos[2] = max(self.pos[2], 0.0)
        east, north = (de / horizontal * step, dn / horizontal * step) if horizontal else (0, 0)
        self.velocity = [east / dt_s, north / dt_s, (self.pos[2] - before_u) / dt_s]

    def _auto_disarm(self) -> None:
        since = self.armed_at_s
        waited = since is not None and self.now_s - since >= self.config.auto_disarm_s
        if self.armed and waited and not self.airborne:
            self._disarm("auto disarm: no take-off")

    def _disarm(self, why: str) -> None:
        if self.armed:
            self._text(6, f"Disarming motors ({why})")
        self.armed, self.armed_at_s, self.target = False, None, None

    def _failsafes(self) -> None:
        jammed = not self.gps_enabled
        if not jammed:
            self.jammed_since_s = None
            return
        if self.jammed_since_s is None:
            self.jammed_since_s = self.now_s
        limit = self.config.ekf_failsafe_s
        late = limit is not None and self.now_s - self.jammed_since_s >= limit
        if late and self.armed and self.airborne and self.mode == GUIDED:
            self._text(2, "EKF Failsafe: changed to LAND Mode")
            self._set_mode(LAND)

    # ---- output -------------------------------------------------------------------------------

    def _send(self, msg: Any) -> None:
        if self.linked:
            self.link.send(msg)

    def _text(self, severity: int, text: str) -> None:
        self._after_ack.append(mavlink2.MAVLink_statustext_message(severity, text.encode()))

    def _send_due(self) -> None:
        if self.now_s >= self._next_heartbeat_s:
            self._next_heartbeat_s = self.now_s + 1.0
            self._send(self._heartbeat())
        for message_id, due in self._streams.items():
            if self.now_s >= due[1]:
                due[1] = max(due[1] + due[0], self.now_s)
                self._send(self._stream(message_id))
        self._send_param_list()

    def _heartbeat(self) -> Any:
        base_mode = mm.MODE_FLAG_CUSTOM_MODE_ENABLED | (mm.MODE_FLAG_SAFETY_ARMED * self.armed)
        status = 4 if self.armed else 3  # MAV_STATE_ACTIVE / STANDBY
        c = self.config
        return mavlink2.MAVLink_heartbeat_message(
            c.mav_type, c.autopilot, base_mode, self.mode, status, 3
        )

    def _stream(self, message_id: int) -> Any:
        boot_ms = int(self.now_s * 1000)
        if message_id == mm.MSG_GLOBAL_POSITION_INT:
            return self._global_position(boot_ms)
        if message_id == mm.MSG_GPS_RAW_INT:
            return self._gps_raw(boot_ms)
        if message_id == mm.MSG_SYS_STATUS:
            battery = (12600, 100, 90)  # mV, cA, %
            return mavlink2.MAVLink_sys_status_message(0, 0, 0, 0, *battery, *([0] * 6))
        flags = 0x3FF if self.ekf_ready else 0
        return mavlink2.MAVLink_ekf_status_report_message(flags, 0.1, 0.1, 0.1, 0.1, 0.1)

    def _geodetic(self, enu: Vec3) -> tuple[float, float, float]:
        lat0, lon0, alt0 = self.config.home
        lat, lon, alt = pymap3d.enu2geodetic(enu[0], enu[1], enu[2], lat0, lon0, alt0)
        return float(lat), float(lon), float(alt)

    def _global_position(self, boot_ms: int) -> Any:
        if not self.has_position:
            return mavlink2.MAVLink_global_position_int_message(boot_ms, 0, 0, 0, 0, 0, 0, 0, 0)
        est = self.estimate()
        lat, lon, alt = self._geodetic(est)
        ve, vn, vu = (round(v * 100) for v in self.velocity)  # cm/s, north-east-down
        return mavlink2.MAVLink_global_position_int_message(
            boot_ms, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
            round(est[2] * 1000), vn, ve, -vu, 0,
        )  # fmt: skip

    def _gps_raw(self, boot_ms: int) -> Any:
        if not self.gps_enabled:
            return mavlink2.MAVLink_gps_raw_int_message(boot_ms * 1000, 1, 0, 0, 0, *[0] * 4, 3)
        sigma = self.config.gps_sigma_m
        noisy = [x + self.rng.gauss(0.0, sigma) for x in self.estimate()]
        lat, lon, alt = self._geodetic(noisy)
        fix_type, alt_mm = self.config.fix_type, round(alt * 1000)
        return mavlink2.MAVLink_gps_raw_int_message(
            boot_ms * 1000, fix_type, round(lat * 1e7), round(lon * 1e7), alt_mm, 121, 200, 0, 0, 10
        )

    def _send_param(self, index: int, reported_index: int) -> None:
        name = self.names[index]
        msg = mavlink2.MAVLink_param_value_message(
            name.encode(), self.params[name], mm.PARAM_TYPE_REAL32, len(self.names), reported_index
        )
        self._send(msg)

    def _send_param_list(self) -> None:
        every = self.config.lose_param_every
        for _ in range(min(self.config.params_per_step, len(self._param_queue))):
            index = self._param_queue.pop(0)
            self._list_sent += 1
            if every and self._list_sent % every == 0:
                continue  # lost on the way
            self._send_param(index, index)
