"""The ArduCopter's preparation (connect, GUIDED, arm, take off, climb) and its end.

The stages are described in `swarmd.vehicle.ardupilot`. `Preparation` owns what the
stages need: the target system, the command queue, the parameter list and the SITL
GPS; it sees every message the vehicle does not handle itself (COMMAND_ACK,
STATUSTEXT, PARAM_VALUE, EKF_STATUS_REPORT), and `tick` moves the stages on.
`run` is `prepare`'s loop and `finish` the on-finish action; both only repeat
non-blocking steps and sleep between them.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from swarmd.errors import VehicleError
from swarmd.vehicle import mavlink_messages as mm
from swarmd.vehicle.ardupilot_params import ParamTable, ParamWriter
from swarmd.vehicle.ardupilot_simgps import SimGPS
from swarmd.vehicle.autopilot import AutopilotState
from swarmd.vehicle.mavlink_commands import CommandQueue, Outcome
from swarmd.vehicle.mavlink_link import LinkOpener
from swarmd.vehicle.mavlink_messages import MAVLinkMessage, Target

if TYPE_CHECKING:
    from swarmd.vehicle.ardupilot import ArduPilotVehicle

SEVERITY_WARNING = 4
TEXT_REPEAT_S = 30.0  # wall: the same STATUSTEXT is logged again only after this
MAX_REASONS = 8
# A mode we asked for that this many HEARTBEATs do not show was changed back (a SITL's
# RC mode switch, read about a second after boot) or never taken: ask again.
UNCONFIRMED_HEARTBEATS = 2
END_MODES = {"land": mm.LAND, "rtl": mm.RTL, "hold": mm.BRAKE}
END_STATES = {
    mm.LAND: AutopilotState.LANDING,
    mm.RTL: AutopilotState.RETURNING,
    mm.BRAKE: AutopilotState.HOLDING,
}


class Stage(enum.Enum):
    CONNECT = "waiting for a HEARTBEAT"
    MODE = "GUIDED not confirmed"
    ARM = "arming not accepted"
    TAKEOFF = "take-off not accepted"
    CLIMB = "climbing to the take-off altitude"
    READY = "ready"
    ENDING = "ending"


class Preparation:
    """The stages of one vehicle's preparation, and its on-finish action."""

    def __init__(self, vehicle: ArduPilotVehicle, opener: LinkOpener) -> None:
        self.v = vehicle
        self.opener = opener
        self.stage = Stage.CONNECT
        self.target: Target | None = None
        self.commands = CommandQueue(vehicle.send)
        self.params: ParamTable | None = None
        self.writer: ParamWriter | None = None
        self.simgps: SimGPS | None = None
        self.failure: str | None = None  # the vehicle is not one we can fly
        self.open_error = ""
        self._refusal: Outcome | None = None
        self.ekf_flags: int | None = None
        self._next_open_s = -math.inf
        self._next_try_s = -math.inf
        self.unconfirmed = 0  # HEARTBEATs since the mode request that do not show it
        self._armed_at_s = -math.inf
        self._texts: list[str] = []  # refusal reasons since the last command went out
        self._noted: dict[str, float] = {}

    @property
    def ready(self) -> bool:
        return self.stage is Stage.READY

    # ---- prepare's loop -------------------------------------------------------------------

    def run(self, timeout_s: float, should_stop: Callable[[], bool]) -> bool:
        """Step until ready (True) or `should_stop()` (False); VehicleError on failure."""
        v = self.v
        start = v.clock()
        connect_by, end = start + v.options.connect_timeout_s, start + timeout_s
        while True:
            wall = v.clock()
            if v.link is None:
                self._open(wall)
            v.step(wall)
            if self.ready:
                return True
            self._check_progress(wall, connect_by, end, timeout_s)
            if should_stop():
                return False
            v.sleep(v.timing.step_s)

    def _open(self, wall: float) -> None:
        if wall < self._next_open_s:
            return
        self._next_open_s = wall + self.v.timing.reopen_s
        try:
            self.v.link = self.opener(self.v.options.url)
        except VehicleError as err:
            self.open_error = str(err)

    def _check_progress(self, wall: float, connect_by: float, end: float, timeout_s: float) -> None:
        v = self.v
        if self.failure is not None:
            raise VehicleError(self.failure)
        fault = v.fault
        if fault is not None and (fault.final or fault.kind == "pilot"):
            raise VehicleError(f"vehicle {fault.kind} while preparing: {fault.reason}")
        if self.target is None and wall >= connect_by:
            why = f" ({self.open_error})" if self.open_error else ""
            raise VehicleError(
                f"--mavlink {v.options.url}: no HEARTBEAT from an autopilot within "
                f"{v.options.connect_timeout_s:g} s{why}"
            )
        if wall >= end:
            raise VehicleError(
                f"vehicle not ready after {timeout_s:g} s ({v.state.value}, "
                f"{self.stage.value}): {self.last_refusal or 'no refusal reported'}"
            )

    # ---- messages -----------------------------------------------------------------------------

    def identify(self, heartbeat: MAVLinkMessage, wall: float) -> None:
        """The first autopilot HEARTBEAT: check it is an ArduCopter and set everything up."""
        v, url = self.v, self.v.options.url
        if heartbeat.autopilot != mm.AUTOPILOT_ARDUPILOTMEGA:
            self.failure = f"--mavlink {url}: not ArduPilot (MAV_AUTOPILOT {heartbeat.autopilot})"
            return
        if heartbeat.type not in mm.COPTER_TYPES:
            self.failure = f"--mavlink {url}: not a copter (MAV_TYPE {heartbeat.type})"
            return
        target = self.target = Target(heartbeat.get_srcSystem(), heartbeat.get_srcComponent())
        timing = v.timing
        for message_id, interval_s in (
            (mm.MSG_GLOBAL_POSITION_INT, timing.position_interval_s),
            (mm.MSG_GPS_RAW_INT, timing.position_interval_s),
            (mm.MSG_SYS_STATUS, timing.status_interval_s),
            (mm.MSG_EKF_STATUS_REPORT, timing.status_interval_s),
        ):
            msg = mm.set_message_interval(target, message_id, interval_s)
            self.commands.submit(f"stream {message_id}", msg, wall)
        self.params = ParamTable(v.send, target)
        self.params.start(wall)
        self.writer = ParamWriter(v.send, target, self.params)
        self.simgps = SimGPS(self.params, self.writer, v.origin, v.spec.dim, v.note)
        self.stage, v.state = Stage.MODE, AutopilotState.WAITING_EKF
        v.note(
            f"connected to system {target.system}: ArduCopter (MAV_TYPE {heartbeat.type}) "
            f"in {mm.mode_name(heartbeat.custom_mode)}, "
            f"{'armed' if mm.is_armed(heartbeat) else 'disarmed'}"
        )

    def handle(self, kind: str, msg: MAVLinkMessage, wall: float) -> None:
        """A message from the target that the vehicle does not handle itself."""
        if kind == "COMMAND_ACK":
            self._on_outcome(self.commands.on_ack(msg, wall), wall)
        elif kind == "STATUSTEXT":
            self._on_text(str(msg.text).strip(), int(msg.severity), wall)
        elif kind == "PARAM_VALUE" and self.params is not None:
            self.params.on_value(msg, wall)
        elif kind == "EKF_STATUS_REPORT":
            self.ekf_flags = int(msg.flags)

    def _on_text(self, text: str, severity: int, wall: float) -> None:
        refusal = mm.is_refusal_reason(text)
        if refusal and len(self._texts) < MAX_REASONS:
            self._texts.append(text)
        if (refusal or severity <= SEVERITY_WARNING) and (
            wall - self._noted.get(text, -math.inf) >= TEXT_REPEAT_S
        ):
            self._noted[text] = wall
            self.v.note(f"autopilot: {text}")

    def _on_outcome(self, outcome: Outcome, wall: float) -> None:
        if outcome.result == mm.RESULT_IN_PROGRESS:
            return
        label = outcome.label
        if label.startswith("mode "):
            if not outcome.accepted:
                self.v.mode_asked = None
                self._refused(outcome, wall)
        elif label == "arm":
            self._on_arm(outcome, wall)
        elif label == "takeoff":
            self._on_takeoff(outcome, wall)
        elif not outcome.accepted:
            # A stream or an ack nobody asked for: the flight does not hinge on it,
            # but a refused stream means fixes or positions may never come.
            self.v.note(f"refused: {outcome.describe()}")

    @property
    def last_refusal(self) -> str:
        """The last refusal and the autopilot's reasons for it ("" if none yet).

        ArduPilot acks a command at once and sends its STATUSTEXT reasons after the
        ack, so the reasons are those heard since the refused command was sent."""
        if self._refusal is None:
            return ""
        reasons = "; ".join(dict.fromkeys(self._texts)) or "no reason given"
        return f"{self._refusal.describe()} ({reasons})"

    def _refused(self, outcome: Outcome, wall: float) -> None:
        if self._refusal is None or outcome.describe() != self._refusal.describe():
            self.v.note(f"refused, will retry: {outcome.describe()}")
        self._refusal = outcome
        self._next_try_s = wall + self.v.timing.retry_s

    def _on_arm(self, outcome: Outcome, wall: float) -> None:
        if not outcome.accepted:
            self._refused(outcome, wall)
            return
        self._armed_at_s = wall
        # At once: ArduCopter disarms a copter that sits on the ground armed.
        self._submit("takeoff", mm.takeoff(self._target(), self.v.options.altitude_m), wall)
        self.stage, self.v.state = Stage.TAKEOFF, AutopilotState.ARMED
        self.v.note(f"armed; taking off to {self.v.options.altitude_m:g} m")

    def _on_takeoff(self, outcome: Outcome, wall: float) -> None:
        if outcome.accepted:
            self.stage = Stage.CLIMB
            return
        self._refused(outcome, wall)
        # A HEARTBEAT lags the arm's ack: only one sent since then can say "disarmed".
        heard_since = wall - self._armed_at_s > 1.5 * self.v.timing.heartbeat_period_s
        if not self.v.armed and heard_since:
            self.stage, self.v.state = Stage.ARM, AutopilotState.WAITING_EKF

    def on_ground_mode_change(self, mode: int) -> bool:
        """Whether a mode we did not ask for is only a reason to ask again: on the
        ground, disarmed, before our arm (a SITL's RC mode switch sets its mode about a
        second after boot). From the arm on, the same change means a pilot is in charge."""
        v = self.v
        if self.stage not in (Stage.MODE, Stage.ARM) or v.armed:
            return False
        v.note(f"switched to {mm.mode_name(mode)} on the ground: asking for GUIDED again")
        v.mode_ours = None
        self.stage, self._next_try_s = Stage.MODE, -math.inf
        return True

    def on_disarmed(self) -> None:
        """A HEARTBEAT shows the vehicle disarmed (it was armed)."""
        v = self.v
        if self.stage in (Stage.TAKEOFF, Stage.CLIMB):
            v.note("disarmed before the take-off completed: arming again")
            self.stage, v.state = Stage.ARM, AutopilotState.WAITING_EKF
            self._next_try_s = -math.inf
        elif self.stage is Stage.READY and v.fault is None:
            v.disarmed_in_flight()
        elif v.fault is not None and v.fault.kind == "pilot":
            v.state = AutopilotState.LANDED  # the pilot's or the failsafe's landing is done
        elif self.stage is Stage.ENDING and v.fault is None:
            v.state = AutopilotState.LANDED
            v.note("landed and disarmed")

    # ---- the stages -------------------------------------------------------------------------

    def tick(self, wall: float) -> None:
        """Resend what is unanswered and move the stages on."""
        for outcome in self.commands.tick(wall):
            self._on_outcome(outcome, wall)
        if self.params is not None and self.writer is not None:
            self.params.tick(wall)
            self.writer.tick(wall)
        if self.stage is Stage.MODE:
            self._tick_mode(wall)
        elif self.stage is Stage.ARM and self._due("arm", wall):
            self._submit("arm", mm.arm(self._target()), wall)
        elif self.stage is Stage.TAKEOFF and self._due("takeoff", wall):
            self._submit("takeoff", mm.takeoff(self._target(), self.v.options.altitude_m), wall)
        elif self.stage is Stage.CLIMB:
            self._tick_climb()

    def _tick_mode(self, wall: float) -> None:
        v = self.v
        if v.mode_ours == mm.GUIDED:
            self.stage = Stage.ARM
            self._next_try_s = -math.inf
        elif v.mode_asked is not None and self.unconfirmed >= UNCONFIRMED_HEARTBEATS:
            v.mode_asked = None  # accepted, yet HEARTBEATs do not show it: ask again now
            self._next_try_s = -math.inf
        elif v.mode_asked is None and wall >= self._next_try_s:
            self.ask_mode(mm.GUIDED, wall)

    def _tick_climb(self) -> None:
        v = self.v
        altitude_m = v.options.altitude_m - v.timing.climb_margin_m
        if v.estimate is not None and v.estimate.relative_alt_m >= altitude_m:
            self.stage, v.state = Stage.READY, AutopilotState.FLYING
            v.note(f"airborne at {v.estimate.relative_alt_m:.1f} m in GUIDED")

    def ask_mode(self, mode: int, wall: float) -> None:
        """Ask for `mode`; the vehicle confirms it when a HEARTBEAT shows it."""
        self.v.mode_asked = mode
        self.unconfirmed = 0
        self._submit(f"mode {mm.mode_name(mode)}", mm.set_mode(self._target(), mode), wall)

    def _due(self, label: str, wall: float) -> bool:
        return not self.commands.pending(label) and wall >= self._next_try_s

    def _submit(self, label: str, msg: MAVLinkMessage, wall: float) -> None:
        self._texts.clear()
        self._next_try_s = wall + self.v.timing.retry_s
        self.commands.submit(label, msg, wall)

    def _target(self) -> Target:
        assert self.target is not None, "no command goes out before the HEARTBEAT"
        return self.target

    def stop_commanding(self) -> None:
        """A pilot is in charge: drop every command in flight."""
        self.commands.clear()

    # ---- the end ----------------------------------------------------------------------------

    def finish(self) -> None:
        """The on-finish action (`swarmd.vehicle.autopilot.AutopilotVehicle.finish`)."""
        v = self.v
        if self.target is None or v.link is None or v.link.closed:
            return
        if v.fault is not None and v.fault.kind == "pilot":
            v.note("on-finish skipped: a pilot or a failsafe is in charge")
            return
        if not v.armed:
            return
        mode = END_MODES[v.options.on_finish]
        v.clear_goal()
        self.stage = Stage.ENDING
        if not self._end_in(mode) and mode != mm.LAND and v.fault is None:
            v.note("on-finish falls back to LAND")  # not over a silent link: twice the wait
            self._end_in(mm.LAND)

    def _pilot(self) -> bool:
        return self.v.fault is not None and self.v.fault.kind == "pilot"

    def _end_in(self, mode: int) -> bool:
        """Ask for `mode` and wait for the autopilot to confirm it; False if it did not."""
        v = self.v
        v.state = END_STATES[mode]
        start = v.clock()
        self.ask_mode(mode, start)
        while v.clock() - start < v.options.finish_timeout_s:
            v.step(v.clock())
            if v.mode_ours == mode or not v.armed or self._pilot():
                break
            if v.mode_asked is None:
                break  # refused
            v.sleep(v.timing.step_s)
        if v.mode_ours == mode:
            v.note(f"on-finish: {mm.mode_name(mode)}")
            return True
        if self._pilot() or not v.armed:
            return True  # a pilot took over, or it is down already: nothing to add
        v.note(f"on-finish: {mm.mode_name(mode)} not confirmed ({self.last_refusal or 'no ack'})")
        return False
