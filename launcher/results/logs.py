"""Reading drone logs: the JSON-lines files `swarmd --log FILE` writes.

Lines are read through the log's one schema (`swarmd.eventlog`). A `DroneLog` folds
them into what the launcher needs: the drone's decisions, exclusions, abort or finish
(as `launcher.results.report.DroneRecord` wants them), its pid and exit, its latest
phase and autopilot state for live progress, and the track it flew.

`LogTail` reads a file that is still being written: it keeps its offset and only
hands over complete lines, so a line caught half-written is read on the next poll.
At the end (`final=True`) a truncated last line, such as a process killed mid-write
leaves, is tried once and counted as bad if it does not parse. A bad line never
raises: logs come from other processes, and one broken line must not lose the rest.
It is counted in `bad_lines`, and the first few `LogFormatError`s are kept in
`problems`, naming the file, the line and what is wrong.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from launcher.results.report import DroneRecord
from swarmd import eventlog as el
from swarmd.core import events as ev
from swarmd.core.messages import DroneId

READ_CHUNK = 1 << 20
MAX_PROBLEMS = 10  # bad lines whose error is kept; the rest are only counted


@dataclass
class DroneLog:
    """Everything one drone's log says, folded entry by entry (see `apply`)."""

    drone: DroneId | None = None
    mission_id: str | None = None
    pid: int | None = None
    time_scale: float | None = None
    started_wall: float | None = None
    last_wall: float | None = None
    mission_time_s: float = 0.0  # the latest t_mission logged
    step: int = 0
    attempt: int = 0
    phase: str = "launch"
    alive: frozenset[DroneId] = frozenset()
    targets: list[tuple[int, tuple[float, ...]]] = field(default_factory=list)
    decisions: dict[int, ev.Decided] = field(default_factory=dict)
    abstentions: list[ev.Abstained] = field(default_factory=list)
    withdrawals: list[ev.Withdrew] = field(default_factory=list)
    exclusions: list[tuple[int, ev.Excluded]] = field(default_factory=list)
    aborted: ev.Aborted | None = None
    finished: bool = False
    exit_code: int | None = None
    exit_reason: str | None = None
    rejections: Counter[str] = field(default_factory=Counter)
    outsiders: Counter[str] = field(default_factory=Counter)  # unauthenticated, replays
    recovery: Counter[str] = field(default_factory=Counter)  # asks, answers, vouched
    queue_overflow: int = 0
    vehicle_state: str | None = None  # the autopilot's latest state (None: not an autopilot)
    vehicle_reason: str = ""
    track: list[tuple[float, tuple[float, ...]]] = field(default_factory=list)  # (t_mission, pos)
    lines: int = 0
    bad_lines: int = 0
    problems: list[str] = field(default_factory=list)
    path: Path | str = "<log>"  # what errors name
    _reader: el.LogReader | None = field(default=None, init=False, repr=False)
    _line: int = field(default=0, init=False, repr=False)

    def feed_line(self, line: str) -> None:
        """Read and apply the next line; one the schema does not describe is counted
        (and its error kept in `problems`), not raised."""
        self._line += 1
        if self._reader is None:
            self._reader = el.LogReader(self.path)
        try:
            entry = self._reader.parse(line, self._line)
        except el.LogFormatError as err:
            self.bad_lines += 1
            if len(self.problems) < MAX_PROBLEMS:
                self.problems.append(str(err))
            return
        if entry is not None:
            self.apply(entry)
            self.lines += 1

    def apply(self, entry: el.Entry) -> None:
        """Fold one checked entry in."""
        handler = _HANDLERS.get(type(entry.record))
        if handler is not None:
            handler(self, entry.record)
        if isinstance(entry.record, el.Start):
            self.started_wall = entry.t_wall_s
        if isinstance(entry.record, el.Position):
            self.track.append((entry.t_mission_s, entry.record.pos_enu_m))
        if self.drone is None:  # every line names its logger
            self.drone = entry.drone
        self.last_wall = entry.t_wall_s
        self.mission_time_s = max(self.mission_time_s, entry.t_mission_s)

    @property
    def started(self) -> bool:
        return self.started_wall is not None

    @property
    def exited(self) -> bool:
        return self.exit_code is not None

    def record(self, *, liar: bool, lost: bool = False) -> DroneRecord:
        """This drone as `launcher.results.report.summarize` takes it."""
        if self.drone is None:
            raise ValueError("log names no drone")
        return DroneRecord(
            self.drone,
            liar,
            dict(self.decisions),
            list(self.exclusions),
            self.aborted,
            self.finished,
            lost=lost,
            outsiders=dict(self.outsiders),
            recovery=dict(self.recovery),
        )


def _on_start(log: DroneLog, r: el.Start) -> None:
    log.mission_id, log.pid, log.time_scale = r.mission_id, r.pid, r.time_scale
    log.alive = frozenset(r.roster)


def _on_phase(log: DroneLog, r: el.PhaseChanged) -> None:
    log.step, log.attempt, log.phase = r.step, r.attempt, r.phase


def _on_fly(log: DroneLog, r: el.Fly) -> None:
    log.targets.append((r.step, r.target_enu_m))


def _on_decided(log: DroneLog, r: el.Decided) -> None:
    fields = (r.waypoint_enu_m, r.inliers, r.outliers, r.adopted, r.reports, r.threshold)
    decided = ev.Decided(r.step, r.attempt, *fields)
    log.decisions[decided.step] = decided  # a later attempt's decision is the one followed


def _on_abstained(log: DroneLog, r: el.Abstained) -> None:
    log.abstentions.append(ev.Abstained(r.step, r.attempt, r.reason, r.reports, r.threshold))


def _on_withdrew(log: DroneLog, r: el.Withdrew) -> None:
    log.withdrawals.append(ev.Withdrew(r.step, r.attempt, r.reason))


def _on_excluded(log: DroneLog, r: el.Excluded) -> None:
    log.exclusions.append((r.step, ev.Excluded(r.excluded, r.reason)))


def _on_aborted(log: DroneLog, r: el.Aborted) -> None:
    log.aborted = ev.Aborted(r.step, r.reason)
    log.phase = "aborted"


def _on_finished(log: DroneLog, r: el.Finished) -> None:
    log.finished = True
    log.phase = "done"


def _on_vehicle(log: DroneLog, r: el.VehicleState) -> None:
    log.vehicle_state, log.vehicle_reason = r.state, r.reason


def _on_membership(log: DroneLog, r: el.Membership) -> None:
    log.alive = frozenset(r.alive)


def _on_exit(log: DroneLog, r: el.Exit) -> None:
    log.exit_code, log.exit_reason = r.code, r.reason
    log.rejections = Counter(r.rejections)
    log.outsiders = Counter(r.outsiders)
    log.recovery = Counter(r.recovery)
    log.queue_overflow = r.queue_overflow


# The kinds the launcher folds; the others (header, revealed, ...) only stamp the time.
_HANDLERS: dict[type[el.Record], Callable[[DroneLog, Any], None]] = {
    el.Start: _on_start,
    el.PhaseChanged: _on_phase,
    el.Fly: _on_fly,
    el.Decided: _on_decided,
    el.Abstained: _on_abstained,
    el.Withdrew: _on_withdrew,
    el.Aborted: _on_aborted,
    el.Finished: _on_finished,
    el.Excluded: _on_excluded,
    el.Membership: _on_membership,
    el.VehicleState: _on_vehicle,
    el.Exit: _on_exit,
}


class LogTail:
    """Incrementally read one growing JSON-lines file into a `DroneLog`."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.log = DroneLog(path=path)
        self._offset = 0
        self._partial = b""

    def poll(self, *, final: bool = False) -> bool:
        """Read what was appended since the last poll; True if any line was applied."""
        before = self.log.lines + self.log.bad_lines
        try:
            with self.path.open("rb") as handle:
                handle.seek(self._offset)
                chunk = handle.read(READ_CHUNK)
                while chunk:
                    self._offset += len(chunk)
                    self._consume(chunk)
                    chunk = handle.read(READ_CHUNK)
        except FileNotFoundError:
            return False  # not created yet: the process is still starting
        if final and self._partial:
            self._feed(self._partial)  # a truncated last line: parse it if it is whole
            self._partial = b""
        return self.log.lines + self.log.bad_lines > before

    def _consume(self, chunk: bytes) -> None:
        data = self._partial + chunk
        *complete, self._partial = data.split(b"\n")
        for raw in complete:
            self._feed(raw)

    def _feed(self, raw: bytes) -> None:
        self.log.feed_line(raw.decode("utf-8", errors="replace"))


def read_log(path: Path) -> DroneLog:
    """Parse a whole (possibly truncated) log file."""
    tail = LogTail(path)
    tail.poll(final=True)
    return tail.log
