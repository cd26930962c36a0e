"""What goes into a drone's protocol core (events) and what comes out (actions)."""

from __future__ import annotations

from dataclasses import dataclass

from swarmd.core.messages import DroneId, Message
from swarmd.core.reasons import Reason

# ---- events: the outside world, fed to Node.handle --------------------------------


@dataclass(frozen=True)
class Tick:
    """Time passed; deadlines are checked."""

    now: float


@dataclass(frozen=True)
class Received:
    """A decoded, signature-checked message and the envelope it came in.

    `relayed` marks an envelope that arrived inside someone's Evidence: it is used to
    detect equivocation, and as protocol input only where it answers an ask (a Reveal
    or Decide of our attempt: `swarmd.core.recovery.usable_copy`).
    """

    now: float
    message: Message
    envelope: bytes
    relayed: bool = False


@dataclass(frozen=True)
class Rejected:
    """The shell refused input (the codec, or its own intake); the core counts the reason."""

    now: float
    reason: Reason


@dataclass(frozen=True)
class Arrived:
    """The vehicle reached the last FlyTo target."""

    now: float


@dataclass(frozen=True)
class Fix:
    """One GNSS position fix, in the mission's ENU frame."""

    now: float
    pos_enu_m: tuple[float, ...]


@dataclass(frozen=True)
class Membership:
    """The set of drones whose liveliness token is present."""

    now: float
    alive: frozenset[DroneId]


Event = Tick | Received | Rejected | Arrived | Fix | Membership

# ---- actions: what the shell must do -----------------------------------------------


@dataclass(frozen=True)
class Publish:
    message: Message


@dataclass(frozen=True)
class FlyTo:
    target_enu_m: tuple[float, ...]
    step: int  # the step this flight serves; K for the final leg


Reports = tuple[tuple[DroneId, tuple[float, ...]], ...]


@dataclass(frozen=True)
class Decided:
    """The waypoint this drone follows for `step`. `reports` and `threshold` are what
    it solved with (empty when adopted), so a log can replay the decision."""

    step: int
    attempt: int
    waypoint_enu_m: tuple[float, ...]
    inliers: tuple[DroneId, ...]
    outliers: tuple[DroneId, ...]
    adopted: bool  # taken from matching peer decisions (swarmd.core.adoption), not solved here
    reports: Reports = ()
    threshold: int = 0


@dataclass(frozen=True)
class Abstained:
    step: int
    attempt: int
    reason: str
    reports: Reports = ()
    threshold: int = 0


@dataclass(frozen=True)
class Withdrew:
    step: int
    attempt: int
    reason: str


@dataclass(frozen=True)
class Excluded:
    drone: DroneId
    reason: str


@dataclass(frozen=True)
class Aborted:
    step: int
    reason: str


@dataclass(frozen=True)
class Finished:
    waypoint_enu_m: tuple[float, ...]


Action = Publish | FlyTo | Decided | Abstained | Withdrew | Excluded | Aborted | Finished
