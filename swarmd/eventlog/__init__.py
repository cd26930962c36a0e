"""The drone's event log: one schema, one writer, one reader.

A log is a JSON-lines file. Every line is one object with the envelope `t_wall` (Unix
seconds), `t_mission` (mission seconds; 0 before the mission clock starts), `drone`
(the logger's id, on every line) and `event` (the record's kind), then the record's
fields under the names its dataclass (`swarmd.eventlog.records`) gives them:

  header             schema_version   (always the first line; see "Versions")
  start              mission_id, pid, time_scale, roster, alive, waited_s
  membership         alive
  phase              step, attempt, phase
  fly                step, target_enu_m
  revealed           step, attempt   (our position went out: a step's consensus starts)
  decided            step, attempt, waypoint_enu_m, inliers, outliers, adopted,
                     reports [[id, [x, y(, z)]], ...], threshold
  abstained          step, attempt, reason, reports, threshold
  withdrew           step, attempt, reason
  excluded           step, excluded, reason   (`excluded` is the peer; `drone` is us)
  evidence_withheld  accused, reason
  aborted            step, reason
  finished           waypoint_enu_m
  vehicle            state, reason   (an autopilot's state: waiting_ekf, flying, pilot...)
  position           pos_enu_m   (a point of the flown track; `swarmd.track` says when)
  exit               code, reason, rejections {reason: count}, queue_overflow,
                     outsiders {reason: count}   (unauthenticated input and replays)

Versions. `EventLog` writes a `header` line carrying `SCHEMA_VERSION` each time it
opens a file. The reader reads only that version: a record before any header, or a
header of another version, older or newer, is a `LogFormatError`. Any change to a
kind, a field's name or a field's type comes with a new version number.

Reading is strict: a line that is not a JSON object, an unknown kind, a missing or
extra field or a wrong type is a `LogFormatError` naming the file and the line. The
one exception is the end of the file: a last line with no newline that does not parse
is what a drone killed mid-write leaves, and `read_log` skips it. `LogReader` checks
one line at a time, for readers of a file that is still being written.
"""

from swarmd.eventlog.fields import to_json
from swarmd.eventlog.reader import LogFormatError, LogReader, read_log
from swarmd.eventlog.records import (
    KINDS,
    RECORD_TYPES,
    SCHEMA_VERSION,
    Aborted,
    Abstained,
    Decided,
    Entry,
    EvidenceWithheld,
    Excluded,
    Exit,
    Finished,
    Fly,
    Header,
    Membership,
    PhaseChanged,
    Position,
    Record,
    Reports,
    Revealed,
    Start,
    VehicleState,
    Withdrew,
    entries_of,
)
from swarmd.eventlog.writer import EventLog

__all__ = [
    "KINDS",
    "RECORD_TYPES",
    "SCHEMA_VERSION",
    "Aborted",
    "Abstained",
    "Decided",
    "Entry",
    "EventLog",
    "EvidenceWithheld",
    "Excluded",
    "Exit",
    "Finished",
    "Fly",
    "Header",
    "LogFormatError",
    "LogReader",
    "Membership",
    "PhaseChanged",
    "Position",
    "Record",
    "Reports",
    "Revealed",
    "Start",
    "VehicleState",
    "Withdrew",
    "entries_of",
    "read_log",
    "to_json",
]
