"""Reading drone logs: the JSON-lines files `swarmd --log FILE` writes.

Every line is one object with "t_wall", "t_mission", "drone" and "event". A
`DroneLog` folds those lines into what the launcher needs: the drone's decisions,
exclusions, abort or finish (as `launcher.results.report.DroneRecord` wants them), its pid
and exit, and its latest phase for live progress.

`LogTail` reads a file that is still being written: it keeps its offset and only
hands over complete lines, so a line caught half-written is read on the next poll.
At the end (`final=True`) a truncated last line, such as a process killed mid-write
leaves, is tried once and counted as bad if it does not parse. A bad line never
raises: logs come from other processes, and one broken line must not lose the rest.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from launcher.results.report import DroneRecord
from swarmd.core import events as ev
from swarmd.core.messages import DroneId

READ_CHUNK = 1 << 20


@dataclass
class DroneLog:
    """Everything one drone's log says, folded line by line (see `apply`)."""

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
    queue_overflow: int = 0
    lines: int = 0
    bad_lines: int = 0

    def feed_line(self, line: str) -> None:
        """Parse and apply one line; a line that is not a valid event is counted, not raised."""
        if not line.strip():
            return
        try:
            obj = json.loads(line)
            if not isinstance(obj, dict):
                raise TypeError("not an object")
            self.apply(obj)
        except (ValueError, TypeError, KeyError, IndexError):
            self.bad_lines += 1
            return
        self.lines += 1

    def apply(self, obj: dict[str, Any]) -> None:
        """Fold one event object in. Raises KeyError/TypeError/ValueError on a malformed one."""
        handler = _HANDLERS.get(str(obj["event"]))
        if handler is not None:
            handler(self, obj)
        if self.drone is None and obj.get("drone") is not None:  # every line names its logger
            self.drone = DroneId(int(obj["drone"]))
        if obj.get("t_wall") is not None:
            self.last_wall = float(obj["t_wall"])
        if obj.get("t_mission") is not None:
            self.mission_time_s = max(self.mission_time_s, float(obj["t_mission"]))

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
        )


def _vector(value: Any) -> tuple[float, ...]:
    if not isinstance(value, list | tuple):
        raise TypeError("expected a vector")
    return tuple(float(x) for x in value)


def _ids(value: Any) -> tuple[DroneId, ...]:
    return tuple(DroneId(int(x)) for x in value)


def _reports(value: Any) -> ev.Reports:
    return tuple((DroneId(int(drone)), _vector(pos)) for drone, pos in value or ())


def _on_start(log: DroneLog, obj: dict[str, Any]) -> None:
    log.mission_id = str(obj.get("mission_id", ""))
    log.pid = int(obj["pid"]) if obj.get("pid") is not None else None
    log.time_scale = float(obj["time_scale"]) if obj.get("time_scale") is not None else None
    log.started_wall = float(obj["t_wall"])
    if obj.get("roster") is not None:
        log.alive = frozenset(_ids(obj["roster"]))


def _on_phase(log: DroneLog, obj: dict[str, Any]) -> None:
    log.step, log.attempt, log.phase = int(obj["step"]), int(obj["attempt"]), str(obj["phase"])


def _on_fly(log: DroneLog, obj: dict[str, Any]) -> None:
    log.targets.append((int(obj["step"]), _vector(obj["target_enu_m"])))


def _on_decided(log: DroneLog, obj: dict[str, Any]) -> None:
    decided = ev.Decided(
        step=int(obj["step"]),
        attempt=int(obj["attempt"]),
        waypoint_enu_m=_vector(obj["waypoint_enu_m"]),
        inliers=_ids(obj.get("inliers", ())),
        outliers=_ids(obj.get("outliers", ())),
        adopted=bool(obj.get("adopted", False)),
        reports=_reports(obj.get("reports")),
        threshold=int(obj.get("threshold", 0)),
    )
    log.decisions[decided.step] = decided  # a later attempt's decision is the one followed


def _on_abstained(log: DroneLog, obj: dict[str, Any]) -> None:
    log.abstentions.append(
        ev.Abstained(
            int(obj["step"]),
            int(obj["attempt"]),
            str(obj["reason"]),
            _reports(obj.get("reports")),
            int(obj.get("threshold", 0)),
        )
    )


def _on_withdrew(log: DroneLog, obj: dict[str, Any]) -> None:
    log.withdrawals.append(ev.Withdrew(int(obj["step"]), int(obj["attempt"]), str(obj["reason"])))


def _on_excluded(log: DroneLog, obj: dict[str, Any]) -> None:
    # "drone" is the logger, as on every line; the peer it excluded is "excluded".
    excluded = ev.Excluded(DroneId(int(obj["excluded"])), str(obj["reason"]))
    log.exclusions.append((int(obj["step"]), excluded))


def _on_aborted(log: DroneLog, obj: dict[str, Any]) -> None:
    log.aborted = ev.Aborted(int(obj["step"]), str(obj["reason"]))
    log.phase = "aborted"


def _on_finished(log: DroneLog, obj: dict[str, Any]) -> None:
    log.finished = True
    log.phase = "done"


def _on_membership(log: DroneLog, obj: dict[str, Any]) -> None:
    log.alive = frozenset(_ids(obj["alive"]))


def _on_exit(log: DroneLog, obj: dict[str, Any]) -> None:
    log.exit_code = int(obj["code"])
    log.exit_reason = str(obj.get("reason", ""))
    log.rejections = Counter({str(k): int(v) for k, v in (obj.get("rejections") or {}).items()})
    log.queue_overflow = int(obj.get("queue_overflow", 0))


_HANDLERS = {
    "start": _on_start,
    "phase": _on_phase,
    "fly": _on_fly,
    "decided": _on_decided,
    "abstained": _on_abstained,
    "withdrew": _on_withdrew,
    "aborted": _on_aborted,
    "finished": _on_finished,
    "excluded": _on_excluded,
    "membership": _on_membership,
    "exit": _on_exit,
}


class LogTail:
    """Incrementally read one growing JSON-lines file into a `DroneLog`."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.log = DroneLog()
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
