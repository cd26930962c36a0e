"""What an autopilot backend (ardupilot; px4 later) offers beyond the `Vehicle` protocol.

A real autopilot needs tens of seconds before it can fly (its EKF must converge
before it arms), can be taken over by a pilot or a failsafe, and can drop its link.
So an autopilot backend has a preparation phase, a state for the progress view, a
fault that makes the drone withdraw, and an end-of-mission action.

Preparation runs BEFORE the mission clock starts: `swarmd` calls `prepare` before it
joins the bus, so a drone's liveliness token appears only once its vehicle is
airborne, and the roster wait that starts the mission waits for airborne drones. A
non-blocking state machine inside the daemon's loop would have started the mission
clock while the EKF was still converging, and spent the protocol's deadlines on it.
`prepare` is a loop over the same non-blocking steps that `poll` runs, so tests
drive it with a fake clock.

This module imports no MAVLink code: kinematic drones must not pay for pymavlink.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

from swarmd.errors import ConfigError

OnFinish = Literal["land", "rtl", "hold"]
ON_FINISH: tuple[OnFinish, ...] = ("land", "rtl", "hold")
MIN_ALTITUDE_M = 5.0  # the lowest mission altitude above home we accept
_NOT_A_VEHICLE = (".bin", ".log", ".tlog", ".px4log")
_PREFIXES = ("tcp:", "tcpin:", "udp:", "udpin:", "udpout:", "udpbcast:", "/dev/", "COM")


@dataclass(frozen=True)
class AutopilotOptions:
    """The run's options for an autopilot backend (`swarmd --mavlink ...`)."""

    url: str
    on_finish: OnFinish = "land"
    altitude_m: float = 20.0  # above home: a 2-D mission's altitude and the take-off's
    connect_timeout_s: float = 30.0  # wall: link up and first HEARTBEAT
    ready_timeout_s: float = 180.0  # wall: from connecting to airborne (EKF ~40 s at x1)
    finish_timeout_s: float = 10.0  # wall: for the autopilot to confirm the end mode

    def __post_init__(self) -> None:
        check_mavlink_url(self.url)
        if self.on_finish not in ON_FINISH:
            raise ConfigError(f"--on-finish must be one of {', '.join(ON_FINISH)}")
        if not self.altitude_m >= MIN_ALTITUDE_M:  # also refuses NaN
            raise ConfigError(
                f"--altitude-m must be at least {MIN_ALTITUDE_M} m above home, "
                f"got {self.altitude_m}"
            )
        for name in ("connect_timeout_s", "ready_timeout_s", "finish_timeout_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)}")


def check_mavlink_url(url: str) -> None:
    """ConfigError unless `url` is a pymavlink connection string to a live vehicle."""
    if url.lower().endswith(_NOT_A_VEHICLE) or url.startswith("csv:"):
        raise ConfigError(f"--mavlink {url}: a log file, not a vehicle")
    if not url.startswith(_PREFIXES):
        raise ConfigError(
            f"--mavlink {url}: expected tcp:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT "
            "or a serial DEVICE,BAUD"
        )


class AutopilotState(enum.StrEnum):
    """What the autopilot is doing, for the progress view."""

    CONNECTING = "connecting"
    WAITING_EKF = "waiting_ekf"  # connected; mode change or arming still refused
    ARMED = "armed"  # armed, taking off
    FLYING = "flying"  # airborne in GUIDED, taking our targets
    LANDING = "landing"  # our on-finish: LAND
    RETURNING = "returning"  # our on-finish: RTL
    HOLDING = "holding"  # our on-finish: hold position (BRAKE)
    LANDED = "landed"  # disarmed after flying
    LOST = "lost"  # no HEARTBEAT
    PILOT = "pilot"  # a pilot or a failsafe changed the mode: we command nothing


@dataclass(frozen=True)
class VehicleFault:
    """Why the drone must withdraw: the vehicle is not flying the mission any more.

    `kind` is "lost" (no HEARTBEAT for the loss timeout, or the link closed), "pilot"
    (a mode we did not ask for: a pilot, an RTL/LAND failsafe, a geofence) or
    "disarmed" (disarmed in flight, not by us). `final` is False only for a lost
    link that may still come back; the daemon should exit non-zero once it is final."""

    kind: Literal["lost", "pilot", "disarmed"]
    reason: str
    final: bool


@runtime_checkable
class AutopilotVehicle(Protocol):
    """The extension of `Vehicle` that autopilot backends implement (module docstring).

    While `fault` is set the vehicle emits no Arrived and no Fix."""

    @property
    def ready(self) -> bool:
        """Airborne and taking targets (what `prepare` waits for)."""

    @property
    def autopilot_state(self) -> AutopilotState:
        """The state to show in the progress view."""

    @property
    def fault(self) -> VehicleFault | None:
        """Why the drone must withdraw, or None while all is well."""

    @property
    def clock_drift_s(self) -> float | None:
        """Mission seconds minus autopilot seconds since the mission started (None:
        no timestamp yet); positive when the autopilot runs slower than the mission."""

    @property
    def autopilot_time_s(self) -> float | None:
        """Mission seconds by the autopilot's clock at its last reading (None: none yet).
        The daemon's mission clock follows it (`swarmd.daemon.Daemon.mission_time`)."""

    def prepare(self, timeout_s: float, should_stop: Callable[[], bool]) -> bool:
        """Connect, take off, and return True once `ready`; False if `should_stop()`
        became true first. Raises VehicleError (with the autopilot's reason) when the
        vehicle cannot be made ready within `timeout_s` wall seconds."""

    def finish(self) -> None:
        """Do the on-finish action (land, rtl or hold), unless a pilot is in charge."""

    def close(self) -> None:
        """Close the link."""


@dataclass
class AutopilotClock:
    """The autopilot's clock (its time since boot) against the mission clock.

    Anchored at the first reading seen while the mission runs; `drift_s` is mission
    seconds minus autopilot seconds since then (positive: the autopilot is behind,
    as a SITL on a loaded machine falls behind its --speedup). `note` hears of the
    drift each time it doubles (from 1 s). A clock that goes back (a reboot) anchors
    again."""

    note: Callable[[str], None]
    anchor: tuple[float, float] | None = None  # (mission s, autopilot s)
    drift_s: float | None = None
    _last_boot_s: float | None = None
    _noted_s: float = 1.0

    def reading(self, now_s: float, boot_s: float) -> None:
        """The autopilot's time `boot_s`, as seen at mission time `now_s`."""
        if boot_s == self._last_boot_s:
            return  # nothing new from the autopilot (or the link is silent)
        if self._last_boot_s is not None and boot_s + 1.0 < self._last_boot_s:
            self.note("the autopilot's clock went back: it rebooted")
            self.anchor = None
        self._last_boot_s = boot_s
        if self.anchor is None:
            self.anchor = (now_s, boot_s)
        drift_s = self.drift_s = (now_s - self.anchor[0]) - (boot_s - self.anchor[1])
        if abs(drift_s) >= self._noted_s:
            self.note(f"the autopilot's clock is {drift_s:+.1f} s off the mission clock")
            self._noted_s = 2 * max(self._noted_s, abs(drift_s))

    def mission_time_s(self) -> float | None:
        """Mission seconds by the autopilot's clock at its last reading."""
        if self.anchor is None or self._last_boot_s is None:
            return None
        return self.anchor[0] + self._last_boot_s - self.anchor[1]
