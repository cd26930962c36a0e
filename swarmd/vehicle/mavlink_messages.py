"""MAVLink packets as plain data: what a backend sends, built before it touches I/O.

Every builder returns a pymavlink message object (fields only; no sequence number, no
source id, no bytes): the link packs it when it is sent, so a test can inspect what a
backend meant to send without any socket. The readers turn received messages into
the few facts the backends use (armed, mode, a refusal's reason). Only the common
MAVLink set and ArduCopter's mode numbers are here; a PX4 backend would add its own
mode table next to ArduCopter's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

MAVLinkMessage = Any  # pymavlink's message classes carry no type information

# ---- ids and enums ----------------------------------------------------------------------
MSG_SYS_STATUS = 1
MSG_GPS_RAW_INT = 24
MSG_GLOBAL_POSITION_INT = 33
MSG_EKF_STATUS_REPORT = 193

CMD_DO_SET_MODE = 176
CMD_COMPONENT_ARM_DISARM = 400
CMD_NAV_TAKEOFF = 22
CMD_SET_MESSAGE_INTERVAL = 511

RESULT_ACCEPTED = 0
RESULT_TEMPORARILY_REJECTED = 1
RESULT_DENIED = 2
RESULT_UNSUPPORTED = 3
RESULT_FAILED = 4
RESULT_IN_PROGRESS = 5
RESULT_NAMES = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}

AUTOPILOT_ARDUPILOTMEGA = 3
AUTOPILOT_INVALID = 8
TYPE_GCS = 6
# MAV_TYPEs that ArduCopter reports: coaxial, helicopter, quad, hexa, octo, tri,
# dodeca, deca and heptarotor.
COPTER_TYPES = frozenset({2, 3, 4, 13, 14, 15, 29, 35, 47})
MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MODE_FLAG_SAFETY_ARMED = 128
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
# Position only: ignore velocity (bits 3-5), acceleration (6-8), yaw (10), yaw rate (11).
TYPE_MASK_POSITION_ONLY = 0x0DF8
PARAM_TYPE_REAL32 = 9
GPS_FIX_3D = 3

# ArduCopter's custom modes (ArduCopter/mode.h).
COPTER_MODES = {
    0: "STABILIZE",
    1: "ACRO",
    2: "ALT_HOLD",
    3: "AUTO",
    4: "GUIDED",
    5: "LOITER",
    6: "RTL",
    7: "CIRCLE",
    9: "LAND",
    11: "DRIFT",
    13: "SPORT",
    14: "FLIP",
    15: "AUTOTUNE",
    16: "POSHOLD",
    17: "BRAKE",
    18: "THROW",
    19: "AVOID_ADSB",
    20: "GUIDED_NOGPS",
    21: "SMART_RTL",
    22: "FLOWHOLD",
    23: "FOLLOW",
    24: "ZIGZAG",
    25: "SYSTEMID",
    26: "AUTOROTATE",
    27: "AUTO_RTL",
    28: "TURTLE",
}
GUIDED = 4
LAND = 9
RTL = 6
BRAKE = 17


def mode_name(custom_mode: int) -> str:
    """ArduCopter's name for `custom_mode` (MODE_<n> for one it does not have)."""
    return COPTER_MODES.get(custom_mode, f"MODE_{custom_mode}")


@dataclass(frozen=True)
class Target:
    """The system and component a command is for."""

    system: int
    component: int


# ---- builders -----------------------------------------------------------------------------


def heartbeat_gcs() -> MAVLinkMessage:
    """Our own 1 Hz HEARTBEAT, as a ground station: it tells the autopilot we are there."""
    return mavlink2.MAVLink_heartbeat_message(TYPE_GCS, AUTOPILOT_INVALID, 0, 0, 0, 3)


def command_long(target: Target, command: int, *params: float) -> MAVLinkMessage:
    """COMMAND_LONG `command` with up to seven parameters (the rest 0)."""
    if len(params) > 7:
        raise ValueError(f"COMMAND_LONG takes 7 parameters, got {len(params)}")
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    return mavlink2.MAVLink_command_long_message(target.system, target.component, command, 0, *p)


def set_message_interval(target: Target, message_id: int, interval_s: float) -> MAVLinkMessage:
    """Ask for `message_id` every `interval_s` seconds (MAV_CMD_SET_MESSAGE_INTERVAL)."""
    return command_long(target, CMD_SET_MESSAGE_INTERVAL, message_id, interval_s * 1e6)


def set_mode(target: Target, custom_mode: int) -> MAVLinkMessage:
    """MAV_CMD_DO_SET_MODE with the custom-mode flag (param1 = 1) and `custom_mode`."""
    return command_long(target, CMD_DO_SET_MODE, MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)


def arm(target: Target) -> MAVLinkMessage:
    """MAV_CMD_COMPONENT_ARM_DISARM, arm, with the pre-arm checks (never forced)."""
    return command_long(target, CMD_COMPONENT_ARM_DISARM, 1)


def takeoff(target: Target, altitude_m: float) -> MAVLinkMessage:
    """MAV_CMD_NAV_TAKEOFF to `altitude_m` above home (param7)."""
    return command_long(target, CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude_m)


def position_target(
    target: Target, lat_deg: float, lon_deg: float, relative_alt_m: float, time_boot_ms: int
) -> MAVLinkMessage:
    """SET_POSITION_TARGET_GLOBAL_INT, position only, altitude above home (frame 6)."""
    return mavlink2.MAVLink_set_position_target_global_int_message(
        time_boot_ms & 0xFFFFFFFF,
        target.system,
        target.component,
        FRAME_GLOBAL_RELATIVE_ALT_INT,
        TYPE_MASK_POSITION_ONLY,
        round(lat_deg * 1e7),
        round(lon_deg * 1e7),
        float(relative_alt_m),
        *([0.0] * 8),
    )


def param_request_list(target: Target) -> MAVLinkMessage:
    """PARAM_REQUEST_LIST: the autopilot sends every parameter it has."""
    return mavlink2.MAVLink_param_request_list_message(target.system, target.component)


def param_request_read(target: Target, index: int) -> MAVLinkMessage:
    """PARAM_REQUEST_READ by index (a gap in a parameter list)."""
    return mavlink2.MAVLink_param_request_read_message(target.system, target.component, b"", index)


def param_set(target: Target, name: str, value: float) -> MAVLinkMessage:
    """PARAM_SET `name` to `value` (as a 32-bit float, as ArduPilot stores them)."""
    return mavlink2.MAVLink_param_set_message(
        target.system, target.component, name.encode("ascii"), float(value), PARAM_TYPE_REAL32
    )


# ---- readers ------------------------------------------------------------------------------


def is_armed(heartbeat: MAVLinkMessage) -> bool:
    """Whether a HEARTBEAT says the vehicle is armed."""
    return bool(heartbeat.base_mode & MODE_FLAG_SAFETY_ARMED)


def is_autopilot_heartbeat(msg: MAVLinkMessage) -> bool:
    """A HEARTBEAT from a vehicle, not from another ground station or a gimbal."""
    return bool(
        msg.get_type() == "HEARTBEAT"
        and msg.autopilot != AUTOPILOT_INVALID
        and msg.type != TYPE_GCS
    )


def result_name(result: int) -> str:
    """MAV_RESULT's name for `result`."""
    return RESULT_NAMES.get(result, f"RESULT_{result}")


def is_refusal_reason(text: str) -> bool:
    """A STATUSTEXT that explains why the autopilot refuses to arm or change mode."""
    return text.startswith(("PreArm:", "Arm:", "Mode change to")) or "failed" in text.lower()
