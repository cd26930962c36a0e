"""Writing a log: `EventLog`, a header line and then one line per record."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO

from swarmd.core.messages import DroneId
from swarmd.errors import MissionError
from swarmd.eventlog.fields import to_json
from swarmd.eventlog.records import SCHEMA_VERSION, Entry, Header, Record


class EventLog:
    """Appends records to a JSON-lines file (or nowhere, with `path=None`).

    Opening writes the `Header`. Each line is flushed at once, so a killed drone's log
    is complete up to its last line."""

    def __init__(
        self, path: Path | None, drone: int, wall_clock: Callable[[], float] = time.time
    ) -> None:
        self.drone = DroneId(drone)
        self.wall_clock = wall_clock
        self.t_mission_s = 0.0
        self._out: IO[str] | None = None
        if path is not None:
            try:
                self._out = path.open("a", encoding="utf-8")
            except OSError as err:
                raise MissionError(f"--log {path}: cannot open ({err.strerror})") from None
        self.write(Header(SCHEMA_VERSION))

    def write(self, record: Record, t_mission_s: float | None = None) -> None:
        """One line: `record`, at mission time `t_mission_s` (default: the last one given)."""
        if t_mission_s is not None:
            self.t_mission_s = t_mission_s
        if self._out is None:
            return  # nowhere to write (the in-process simulator): spare the encoding
        entry = Entry(0, self.wall_clock(), self.t_mission_s, self.drone, record)
        self._out.write(json.dumps(to_json(entry), allow_nan=False) + "\n")
        self._out.flush()

    def close(self) -> None:
        if self._out is not None:
            self._out.close()
            self._out = None
