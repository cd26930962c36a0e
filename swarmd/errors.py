"""One error hierarchy for the whole project.

`SwarmError` is the base. Subclasses name the area that failed, so a command-line
front end can turn any of them into a clear message and exit code 2 without
catching our own bugs (which stay plain exceptions and raise loudly).
"""

from __future__ import annotations

from swarmd.core.reasons import Reason


class SwarmError(Exception):
    """Base of every error geoswarm raises on purpose."""


class ConfigError(SwarmError):
    """A configuration file or flag is malformed or inconsistent."""


class MissionError(SwarmError):
    """A manifest, clue or truth file is missing, malformed or does not verify."""


class PlanningError(SwarmError):
    """The planner cannot produce a mission that meets the request."""


class SolverInputError(SwarmError, ValueError):
    """The waypoint solver was called with points or parameters it cannot use."""


class TransportError(SwarmError):
    """The message bus failed or was misconfigured."""


class VehicleError(SwarmError):
    """The vehicle backend failed or was misconfigured."""


class PeerMisbehaved(SwarmError):  # noqa: N818 - the name reads as the event it records
    """A peer sent input we reject. Recorded and counted, never fatal."""

    def __init__(self, sender: int | None, reason: Reason) -> None:
        super().__init__(f"peer {sender}: {reason}")
        self.sender = sender
        self.reason = reason
