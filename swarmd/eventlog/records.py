"""The event log's record kinds: one frozen dataclass per `event` name (see
`swarmd.eventlog`). A record holds only its own fields; `Entry` adds the envelope
every line carries."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass
from typing import ClassVar, TypeVar

from swarmd.core.messages import DroneId

SCHEMA_VERSION = 4  # read only by a reader of the same version: bump on any change
Vector = tuple[float, ...]
Ids = tuple[DroneId, ...]
Reports = tuple[tuple[DroneId, Vector], ...]  # what a solve was given: (sender, position)
Counts = dict[str, int]
R = TypeVar("R", bound="Record")


@dataclass(frozen=True)
class Record:
    """Base of every record kind; `kind` is its `event` name in the log."""

    kind: ClassVar[str]


@dataclass(frozen=True)
class Header(Record):
    """The first line of every run's log: the schema version it is written in."""

    kind = "header"
    schema_version: int


@dataclass(frozen=True)
class Start(Record):
    """The mission clock started (t_mission 0): who was alive and how long we waited."""

    kind = "start"
    mission_id: str
    pid: int
    time_scale: float
    roster: Ids
    alive: Ids
    waited_s: float


@dataclass(frozen=True)
class Membership(Record):
    """The set of live peers (by liveliness token) changed."""

    kind = "membership"
    alive: Ids


@dataclass(frozen=True)
class PhaseChanged(Record):
    """The core is now at `step`, `attempt`, `phase` (a `Phase` value)."""

    kind = "phase"
    step: int
    attempt: int
    phase: str


@dataclass(frozen=True)
class Fly(Record):
    """We set off for `target_enu_m`, the point that serves `step`."""

    kind = "fly"
    step: int
    target_enu_m: Vector


@dataclass(frozen=True)
class Revealed(Record):
    """Our position went out: where a step's consensus latency starts."""

    kind = "revealed"
    step: int
    attempt: int


@dataclass(frozen=True)
class Decided(Record):
    """A decision; `reports` and `threshold` are what was solved (empty if adopted)."""

    kind = "decided"
    step: int
    attempt: int
    waypoint_enu_m: Vector
    inliers: Ids
    outliers: Ids
    adopted: bool
    reports: Reports
    threshold: int


@dataclass(frozen=True)
class Abstained(Record):
    """No decision from a solve; `reports` and `threshold` are what was solved."""

    kind = "abstained"
    step: int
    attempt: int
    reason: str
    reports: Reports
    threshold: int


@dataclass(frozen=True)
class Withdrew(Record):
    """We withdrew from `step`, `attempt` (no fix, say)."""

    kind = "withdrew"
    step: int
    attempt: int
    reason: str


@dataclass(frozen=True)
class Excluded(Record):
    """We excluded peer `excluded` (the envelope's `drone` is still the logger)."""

    kind = "excluded"
    step: int
    excluded: DroneId
    reason: str


@dataclass(frozen=True)
class EvidenceWithheld(Record):
    """Evidence against `accused` not sent: a quoted envelope did not verify."""

    kind = "evidence_withheld"
    accused: DroneId
    reason: str


@dataclass(frozen=True)
class Aborted(Record):
    """The mission ended at `step` without a decision."""

    kind = "aborted"
    step: int
    reason: str


@dataclass(frozen=True)
class Finished(Record):
    """The mission ended at its last waypoint."""

    kind = "finished"
    waypoint_enu_m: Vector


@dataclass(frozen=True)
class VehicleState(Record):
    """The autopilot's state changed (an `AutopilotState` value; `reason` says why
    when it is lost or a pilot took over, and is empty otherwise)."""

    kind = "vehicle"
    state: str
    reason: str


@dataclass(frozen=True)
class Position(Record):
    """Where the vehicle is (its navigation solution): one point of the flown track."""

    kind = "position"
    pos_enu_m: Vector


@dataclass(frozen=True)
class Exit(Record):
    """The process's exit code and why; refused input counted by reason: `rejections`
    what authenticated insiders sent (and the protocol's own drops), `outsiders` what
    was refused before its sender was authenticated, and replays (docs/security.md §4)."""

    kind = "exit"
    code: int
    reason: str
    rejections: Counts
    queue_overflow: int
    outsiders: Counts = dataclasses.field(default_factory=dict)
    # Recovery of lost messages (swarmd.core.recovery): asks sent, answers sent,
    # commitments accepted on vouching.
    recovery: Counts = dataclasses.field(default_factory=dict)


RECORD_TYPES: tuple[type[Record], ...] = (
    Header,
    Start,
    Membership,
    PhaseChanged,
    Fly,
    Revealed,
    Decided,
    Abstained,
    Withdrew,
    Excluded,
    EvidenceWithheld,
    Aborted,
    Finished,
    VehicleState,
    Position,
    Exit,
)
KINDS: dict[str, type[Record]] = {cls.kind: cls for cls in RECORD_TYPES}
ENVELOPE = ("t_wall", "t_mission", "drone", "event")  # on every line, in this order


@dataclass(frozen=True)
class Entry:
    """One line of a log: its number (1-based; 0 if not read from a file), the
    envelope every line carries, and its record."""

    line: int
    t_wall_s: float
    t_mission_s: float
    drone: DroneId
    record: Record


def entries_of(entries: Iterable[Entry], cls: type[R]) -> list[R]:
    """The records of type `cls` among `entries`, in order."""
    return [e.record for e in entries if isinstance(e.record, cls)]
