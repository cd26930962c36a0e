"""The ArduPilot (ArduCopter) vehicle: `swarmd --vehicle ardupilot --mavlink URL`.

Theory of operation
-------------------
Everything runs in short non-blocking steps (`step`): read what the link has,
handle each message, send our 1 Hz HEARTBEAT, resend unanswered commands and
parameters, watch the link. `prepare` loops over those steps until the copter is
airborne (`swarmd.vehicle.autopilot` says why this happens before the mission
clock starts); `poll` runs one step per turn of the daemon's loop.

Preparation, one stage after the other (`ardupilot_takeoff`):
  connect  open the link, wait for an ArduCopter HEARTBEAT, take its system id; ask
           for the streams (MAV_CMD_SET_MESSAGE_INTERVAL) and the parameter list
  mode     GUIDED (DO_SET_MODE 1, 4), asked again while refused (no position yet)
  arm      COMPONENT_ARM_DISARM, asked again while the pre-arm checks refuse
  takeoff  NAV_TAKEOFF at once after the arm is accepted (ArduCopter disarms a copter
           left on the ground; a disarm sends us back to `arm`)
  climb    until GLOBAL_POSITION_INT's relative altitude reaches the take-off altitude
Every COMMAND_ACK is checked, and every refusal is logged with the STATUSTEXT
reasons the autopilot gave; the error at the ready timeout names the last of them.

Flight. `goto` converts mission ENU to WGS-84 from the manifest's origin; a 2-D
mission flies at `altitude_m` above home, a 3-D one at the origin's altitude plus
`up` (never lower than MIN_ALTITUDE_M above home). SET_POSITION_TARGET_GLOBAL_INT
(frame 6, type mask 0x0DF8) is sent again every `setpoint_period_s` until arrival.
`Arrived` comes from GLOBAL_POSITION_INT (the EKF's estimate) within the arrival
tolerance and slower than ARRIVAL_SPEED_M_S; a `Fix` from every GPS_RAW_INT with a
3-D fix, in mission ENU.

Faults. No HEARTBEAT for `lost_after_s` (or a closed link) is a lost vehicle; a mode
we did not ask for means a pilot or a failsafe is in charge, and from then on we
command nothing. Either sets `fault` (and the daemon withdraws); no Arrived or Fix
goes out while it is set. A lost link that comes back in our mode clears the fault.

Time. Events are stamped with the mission time of the poll that saw them, like the
core's Ticks. The autopilot's clock (time_boot_ms) is compared with the mission
clock from the first poll on: `clock_drift_s` and `autopilot_time_s` say how far a
loaded SITL has fallen behind, and the drift is logged as it grows.
"""

from __future__ import annotations

import math
import random
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from swarmd.core import events as ev
from swarmd.errors import VehicleError
from swarmd.geodesy import enu_to_geodetic, geodetic_to_enu
from swarmd.vehicle import mavlink_messages as mm
from swarmd.vehicle.ardupilot_takeoff import Preparation
from swarmd.vehicle.autopilot import (
    MIN_ALTITUDE_M,
    AutopilotClock,
    AutopilotState,
    VehicleFault,
)
from swarmd.vehicle.base import VehicleEvent, VehicleSpec
from swarmd.vehicle.mavlink_link import Link, LinkOpener, PymavlinkLink
from swarmd.vehicle.mavlink_messages import MAVLinkMessage
from swarmd.vehicle.rf import Emitter

Vector = tuple[float, ...]
MAX_PENDING_FIXES = 64
FIX_MAX_AGE_S = 1.0  # autopilot seconds
ARRIVAL_SPEED_M_S = 0.5  # arrived: within the tolerance and no faster than this


@dataclass(frozen=True)
class ArduPilotTiming:
    """Periods and timeouts; wall seconds unless they say otherwise."""

    heartbeat_period_s: float = 1.0
    lost_after_s: float = 3.0
    lost_final_s: float = 30.0  # a lost link that has not come back by then never will
    setpoint_period_s: float = 1.0
    retry_s: float = 1.0  # between refused mode changes, arming and take-off attempts
    reopen_s: float = 0.25  # between attempts to open the link (SITL may not listen yet)
    climb_margin_m: float = 1.0  # airborne within this of the take-off altitude
    position_interval_s: float = 0.2  # autopilot s: GLOBAL_POSITION_INT, GPS_RAW_INT
    status_interval_s: float = 1.0  # autopilot s: SYS_STATUS, EKF_STATUS_REPORT
    step_s: float = 0.02  # the sleep of `prepare`'s and `finish`'s loops


@dataclass(frozen=True)
class Estimate:
    """The autopilot's position estimate (GLOBAL_POSITION_INT)."""

    pos_enu_m: Vector
    relative_alt_m: float
    home_amsl_m: float
    boot_s: float
    speed_m_s: float  # over the ground and vertical, from its velocity


def stderr_note(text: str) -> None:
    """Where the vehicle's notes go unless a sink is given: one line on stderr."""
    print(f"swarmd: ardupilot: {text}", file=sys.stderr, flush=True)


class ArduPilotVehicle:
    """One ArduCopter over MAVLink (see the module docstring).

    Implements `Vehicle` and `AutopilotVehicle`. `link_opener`, `clock` (wall,
    monotonic), `sleep` and `note` are injected so tests run it in memory."""

    def __init__(
        self,
        spec: VehicleSpec,
        rng: random.Random | None = None,
        *,
        link_opener: LinkOpener = PymavlinkLink.open,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        note: Callable[[str], None] = stderr_note,
        timing: ArduPilotTiming | None = None,
    ) -> None:
        if spec.autopilot is None or spec.origin is None:
            raise VehicleError("the ardupilot vehicle needs --mavlink URL and the mission origin")
        self.spec, self.options, self.origin = spec, spec.autopilot, spec.origin
        self.timing = timing or ArduPilotTiming()
        self.clock, self.sleep, self.note = clock, sleep, note
        self.link: Link | None = None
        self.prep = Preparation(self, link_opener)
        self.state = AutopilotState.CONNECTING
        self._fault: VehicleFault | None = None
        self._before_loss = AutopilotState.CONNECTING
        self.armed = False
        self.mode: int | None = None
        self.mode_ours: int | None = None  # the mode we asked for and saw confirmed
        self.mode_asked: int | None = None  # a mode change in flight
        self.last_heartbeat_s = -math.inf
        self._next_heartbeat_s = -math.inf
        self.estimate: Estimate | None = None
        self._goal_enu_m: Vector | None = None
        self._goal_cmd: tuple[float, float, float] | None = None  # lat, lon, relative alt
        self._arrived = True
        self._next_setpoint_s = -math.inf
        self._fixes: list[tuple[float, Vector]] = []  # (GPS time s, position)
        self._has_3d_fix: bool | None = None
        self.autopilot_clock = AutopilotClock(note)
        self._early_emitters: dict[str, Emitter] = {}  # heard before we were connected

    # ---- the Vehicle protocol -------------------------------------------------------------

    @property
    def position_enu_m(self) -> tuple[float, ...]:
        if self.estimate is None:
            return tuple(float(x) for x in self.spec.launch_enu_m)
        return self.estimate.pos_enu_m

    @property
    def poll_interval_s(self) -> float:
        return self.timing.position_interval_s

    def goto(self, target_enu_m: tuple[float, ...]) -> None:
        self._goal_enu_m = tuple(float(x) for x in target_enu_m)
        self._goal_cmd = None  # converted once the home altitude is known
        self._arrived = False
        self._next_setpoint_s = -math.inf

    def poll(self, now_s: float) -> list[VehicleEvent]:
        if self.link is None:
            return []
        wall = self.clock()
        self._fixes.clear()  # those read outside a poll (preparing) are nobody's
        self.step(wall)
        if self.estimate is not None:
            self.autopilot_clock.reading(now_s, self.estimate.boot_s)
        if self.prep.simgps is not None:
            self.prep.simgps.update(self._estimate_enu(), now_s)
        if self._fault is not None or not self.prep.ready:
            self._fixes.clear()
            return []
        out: list[VehicleEvent] = []
        if self._goal_enu_m is not None and not self._arrived:
            self._send_setpoint(wall)
            if self._near_goal():
                self._arrived = True
                out.append(ev.Arrived(now_s))
        if self._fixes:
            # A backlog (the loop did not poll for a while) holds old fixes: only the
            # last FIX_MAX_AGE_S of the autopilot's time count as measurements now.
            newest_s = self._fixes[-1][0]
            fresh = [pos for t_s, pos in self._fixes if t_s >= newest_s - FIX_MAX_AGE_S]
            out.extend(ev.Fix(now_s, pos) for pos in fresh)
            self._fixes.clear()
        return out

    def sense_rf(self, emitter: Emitter, now_s: float) -> None:
        if self.prep.simgps is None:
            self._early_emitters[emitter.emitter_id] = emitter
        else:
            self.prep.simgps.sense(emitter)

    # ---- the AutopilotVehicle protocol ------------------------------------------------------

    @property
    def ready(self) -> bool:
        return self.prep.ready

    @property
    def autopilot_state(self) -> AutopilotState:
        return self.state

    @property
    def fault(self) -> VehicleFault | None:
        return self._fault

    @property
    def clock_drift_s(self) -> float | None:
        return self.autopilot_clock.drift_s

    @property
    def autopilot_time_s(self) -> float | None:
        """Mission seconds by the autopilot's clock (None: not anchored yet)."""
        return self.autopilot_clock.mission_time_s()

    def prepare(self, timeout_s: float, should_stop: Callable[[], bool] = lambda: False) -> bool:
        return self.prep.run(timeout_s, should_stop)

    def finish(self) -> None:
        self.prep.finish()

    def close(self) -> None:
        if self.link is not None:
            self.link.close()

    # ---- one step ---------------------------------------------------------------------------

    def send(self, msg: MAVLinkMessage) -> None:
        """Send `msg` on the link (nothing while there is none)."""
        if self.link is not None:
            self.link.send(msg)

    def step(self, wall: float) -> None:
        """One non-blocking step at wall-clock reading `wall` (module docstring)."""
        if self.link is None:
            return
        for msg in self.link.receive():
            self._handle(msg, wall)
        if wall >= self._next_heartbeat_s:
            # From the start: over `udpout:` the autopilot learns our address from it.
            self.send(mm.heartbeat_gcs())
            self._next_heartbeat_s = wall + self.timing.heartbeat_period_s
        if self.prep.target is None:
            return
        self._check_link(wall)
        if self._fault is not None and self._fault.kind == "pilot":
            return  # a pilot or a failsafe is in charge: we command nothing
        self.prep.tick(wall)

    def _handle(self, msg: MAVLinkMessage, wall: float) -> None:
        kind = msg.get_type()
        target = self.prep.target
        if target is None:
            if mm.is_autopilot_heartbeat(msg):
                self.prep.identify(msg, wall)
                if self.prep.simgps is not None:
                    for emitter in self._early_emitters.values():
                        self.prep.simgps.sense(emitter)
                    self._early_emitters.clear()
                self._on_heartbeat(msg, wall)
            return
        if msg.get_srcSystem() != target.system:
            return  # another vehicle on a shared link
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() == target.component:
                self._on_heartbeat(msg, wall)
        elif kind == "GLOBAL_POSITION_INT":
            self._on_position(msg)
        elif kind == "GPS_RAW_INT":
            self._on_gps(msg)
        else:
            self.prep.handle(kind, msg, wall)

    # ---- heartbeats, modes, faults ------------------------------------------------------------

    def _on_heartbeat(self, msg: MAVLinkMessage, wall: float) -> None:
        self.last_heartbeat_s = wall
        if self._fault is not None and self._fault.kind == "lost" and not self._fault.final:
            self.note("HEARTBEAT is back")
            self._fault, self.state = None, self._before_loss
        was_armed = self.armed
        self.armed, self.mode = mm.is_armed(msg), int(msg.custom_mode)
        self._check_mode()
        if was_armed and not self.armed:
            self.prep.on_disarmed()

    def _check_mode(self) -> None:
        mode = self.mode
        if self.mode_asked is not None and mode == self.mode_asked:
            self.mode_ours, self.mode_asked = mode, None
            return
        if self.mode_asked is not None:
            self.prep.unconfirmed += 1
        if self.mode_ours is None or mode == self.mode_ours or self._fault is not None:
            return
        assert mode is not None
        if self.prep.on_ground_mode_change(mode):
            return
        self.take_over(
            f"the autopilot switched to {mm.mode_name(mode)}, which we did not ask for: "
            "a pilot or a failsafe is in charge"
        )

    def take_over(self, reason: str) -> None:
        """A pilot or a failsafe has the vehicle: stop commanding it, for good."""
        self._fault = VehicleFault("pilot", reason, final=True)
        self.state = AutopilotState.PILOT
        self.clear_goal()
        self.prep.stop_commanding()
        self.note(reason)

    def disarmed_in_flight(self) -> None:
        """Disarmed while flying the mission, and not by us."""
        self._fault = VehicleFault("disarmed", "the vehicle disarmed in flight", final=True)
        self.state = AutopilotState.LANDED
        self.note(self._fault.reason)

    def _check_link(self, wall: float) -> None:
        assert self.link is not None
        silent_s = wall - self.last_heartbeat_s
        fault = self._fault
        if fault is not None and fault.kind != "lost":
            return
        if fault is None and (self.link.closed or silent_s > self.timing.lost_after_s):
            self._before_loss = self.state
            why = "the link closed" if self.link.closed else f"no HEARTBEAT for {silent_s:.1f} s"
            self._fault = VehicleFault("lost", why, final=self.link.closed)
            self.state = AutopilotState.LOST
            self.note(f"vehicle lost: {why}")
        elif fault is not None and not fault.final and silent_s > self.timing.lost_final_s:
            self._fault = VehicleFault("lost", f"no HEARTBEAT for {silent_s:.0f} s", final=True)
            self.note(f"vehicle lost for good: {self._fault.reason}")

    # ---- position, fixes, flight ----------------------------------------------------------------

    def _on_position(self, msg: MAVLinkMessage) -> None:
        if msg.lat == 0 and msg.lon == 0:
            return  # ArduPilot's GLOBAL_POSITION_INT before the EKF has a position
        alt_m, rel_m = msg.alt / 1000.0, msg.relative_alt / 1000.0
        e, n, u = geodetic_to_enu(msg.lat / 1e7, msg.lon / 1e7, alt_m, self.origin)
        pos = (e, n, u) if self.spec.dim == 3 else (e, n)
        boot_s = msg.time_boot_ms / 1000.0
        speed_m_s = math.hypot(msg.vx, msg.vy, msg.vz) / 100.0
        self.estimate = Estimate(pos, rel_m, alt_m - rel_m, boot_s, speed_m_s)

    def _on_gps(self, msg: MAVLinkMessage) -> None:
        has_fix = msg.fix_type >= mm.GPS_FIX_3D and not (msg.lat == 0 and msg.lon == 0)
        if has_fix != self._has_3d_fix and self._has_3d_fix is not None:
            self.note(f"GPS {'3D fix' if has_fix else 'fix lost'} (fix_type {msg.fix_type})")
        self._has_3d_fix = has_fix
        if not has_fix:
            return
        if len(self._fixes) >= MAX_PENDING_FIXES:
            del self._fixes[0]
        e, n, u = geodetic_to_enu(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0, self.origin)
        self._fixes.append((msg.time_usec / 1e6, (e, n, u) if self.spec.dim == 3 else (e, n)))

    def _estimate_enu(self) -> Vector | None:
        return None if self.estimate is None else self.estimate.pos_enu_m

    def _near_goal(self) -> bool:
        if self.estimate is None or self._goal_enu_m is None:
            return False
        distance_m = math.dist(self.estimate.pos_enu_m, self._goal_enu_m)
        # Still moving, a copter overshoots the tolerance and settles back (0.5 m in
        # SITL after a 50 m leg): the measurement starts once it holds its point.
        slow = self.estimate.speed_m_s <= ARRIVAL_SPEED_M_S
        return distance_m <= self.spec.arrival_tolerance_m and slow

    def clear_goal(self) -> None:
        """Stop sending position targets (the vehicle is being handed to its end mode)."""
        self._goal_enu_m = self._goal_cmd = None
        self._arrived = True

    def _send_setpoint(self, wall: float) -> None:
        if wall < self._next_setpoint_s or self._goal_enu_m is None or self.estimate is None:
            return
        if self._goal_cmd is None:
            self._goal_cmd = self._command_for(self._goal_enu_m, self.estimate.home_amsl_m)
        target = self.prep.target
        assert target is not None
        lat, lon, rel_alt = self._goal_cmd
        boot_ms = round(self.estimate.boot_s * 1000)
        self.send(mm.position_target(target, lat, lon, rel_alt, boot_ms))
        self._next_setpoint_s = wall + self.timing.setpoint_period_s

    def _command_for(self, goal_enu_m: Vector, home_amsl_m: float) -> tuple[float, float, float]:
        lat, lon, alt = enu_to_geodetic(goal_enu_m, self.origin)
        if self.spec.dim == 2:
            return lat, lon, self.options.altitude_m
        rel_alt = alt - home_amsl_m
        if rel_alt < MIN_ALTITUDE_M:
            self.note(
                f"target {goal_enu_m} is {rel_alt:.1f} m above home: flying at "
                f"{MIN_ALTITUDE_M} m instead (it will not be reached)"
            )
            rel_alt = MIN_ALTITUDE_M
        return lat, lon, rel_alt
