"""Reading a log back through the schema: `LogReader` (a line at a time) and `read_log`."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from swarmd.core.messages import DroneId
from swarmd.errors import MissionError, SwarmError
from swarmd.eventlog.fields import SCHEMAS, FieldError, float_field, id_field, json_type, str_field
from swarmd.eventlog.records import ENVELOPE, KINDS, SCHEMA_VERSION, Entry, Header


class LogFormatError(SwarmError):
    """A log line that this schema does not describe: `path`, `line` (1-based), `problem`."""

    def __init__(self, path: Path | str, line: int, problem: str) -> None:
        super().__init__(f"{path}:{line}: {problem}")
        self.path, self.line, self.problem = path, line, problem


class LogReader:
    """Checks a log one line at a time, header first: for a file still being written.

    `parse` raises `LogFormatError` for a line the schema does not describe; the
    caller decides whether that ends the read (`read_log`) or only loses the line."""

    def __init__(self, path: Path | str) -> None:
        self.path = path
        self.drone: DroneId | None = None  # the logger, as the first header names it
        self._headed = False  # under a header of our version
        self._refused: int | None = None  # the version of the last header refused, if any

    def parse(self, text: str, line: int) -> Entry | None:
        """The entry on line number `line` (1-based), or None if the line is blank."""
        if not text.strip():
            return None
        try:
            obj = json.loads(text, parse_constant=_no_constant)
        except ValueError as err:
            raise self._error(line, f"not JSON ({getattr(err, 'msg', err)})") from None
        if type(obj) is not dict:
            raise self._error(line, f"not a JSON object but {json_type(obj)}")
        try:
            entry = self._entry(obj, line)
        except FieldError as err:
            raise self._error(line, str(err)) from None
        self._check_order(entry)
        return entry

    def _entry(self, obj: dict[str, Any], line: int) -> Entry:
        if "event" not in obj:
            raise FieldError('no "event" field: not a geoswarm log record')
        kind = _field(obj, "event", str_field)
        cls = KINDS.get(kind)
        if cls is None:
            raise FieldError(f"unknown record kind {kind!r}")
        schema = SCHEMAS[cls]
        expected = ENVELOPE + tuple(name for name, _ in schema)
        missing = [name for name in expected if name not in obj]
        extra = [name for name in obj if name not in expected]
        if missing or extra:
            wrong = (("missing", missing), ("extra", extra))
            said = [
                f"{what} field(s) {', '.join(map(repr, names))}" for what, names in wrong if names
            ]
            raise FieldError(f"{kind!r} record: {'; '.join(said)}")
        values = {name: _field(obj, name, codec.decode) for name, codec in schema}
        return Entry(
            line,
            _field(obj, "t_wall", float_field),
            _field(obj, "t_mission", float_field),
            _field(obj, "drone", id_field),
            cls(**values),
        )

    def _check_order(self, entry: Entry) -> None:
        record = entry.record
        if isinstance(record, Header):
            self._headed = record.schema_version == SCHEMA_VERSION
            if not self._headed:
                self._refused = record.schema_version
                raise self._error(
                    entry.line,
                    f"schema version {record.schema_version}; this reader reads only version "
                    f"{SCHEMA_VERSION} (swarmd.eventlog)",
                )
        elif not self._headed:
            raise self._error(entry.line, f"a {record.kind!r} record {self._before()}")
        if self.drone is None:
            self.drone = entry.drone
        elif entry.drone != self.drone:
            raise self._error(entry.line, f"drone {entry.drone} in the log of drone {self.drone}")

    def _before(self) -> str:
        if self._refused is not None:
            return f"after a header of schema version {self._refused}, which this reader refused"
        return (
            f"before the header line: not a log of schema version {SCHEMA_VERSION} "
            "(logs from before schema versions have no header)"
        )

    def _error(self, line: int, problem: str) -> LogFormatError:
        return LogFormatError(self.path, line, problem)


def _no_constant(name: str) -> None:
    raise ValueError(f"{name} is not a number this log writes")


def _field(obj: dict[str, Any], name: str, decode: Callable[[object], Any]) -> Any:
    try:
        return decode(obj[name])
    except FieldError as err:
        raise FieldError(f"field {name!r}: {err}") from None


def read_log(path: Path) -> list[Entry]:
    """Every entry of the log at `path`, checked (see the module doc).

    A last line with no newline that is not JSON (a drone killed mid-write) is
    skipped; any other bad line, or a file with no header, is a `LogFormatError`."""
    try:
        data = path.read_bytes()
    except OSError as err:
        raise MissionError(f"{path}: cannot read ({err.strerror})") from None
    *complete, tail = data.split(b"\n")
    if tail.strip() and _is_json(tail):
        complete.append(tail)  # whole after all: only the newline was lost
    reader = LogReader(path)
    entries = []
    for number, raw in enumerate(complete, 1):
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise LogFormatError(path, number, "not UTF-8 text") from None
        entry = reader.parse(text, number)
        if entry is not None:
            entries.append(entry)
    if not entries:
        raise LogFormatError(path, 1, "empty log: no header line")
    return entries


def _is_json(raw: bytes) -> bool:
    try:
        json.loads(raw.decode("utf-8"))
    except ValueError:  # UnicodeDecodeError is one
        return False
    return True
