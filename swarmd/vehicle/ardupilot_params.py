"""The autopilot's parameters: the list it has, and the values we want some of them at.

`ParamTable` downloads the parameter list (PARAM_REQUEST_LIST) in the background and
asks again by index for what went missing, giving up after a few rounds (`settled`).
`ParamWriter` holds the values we want (PARAM_SET) and sends each one again until
the autopilot echoes it back in a PARAM_VALUE. Parameters are 32-bit floats, so an
echo matches within float32 precision.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from swarmd.vehicle import mavlink_messages as mm
from swarmd.vehicle.mavlink_messages import MAVLinkMessage, Target

NO_INDEX = 65535  # param_index of a PARAM_VALUE that echoes a PARAM_SET
FLOAT32_REL = 1e-6


@dataclass
class ParamTable:
    """The autopilot's parameters as far as they have arrived (module docstring)."""

    send: Callable[[MAVLinkMessage], None]
    target: Target
    quiet_s: float = 2.0  # no PARAM_VALUE for this long: ask for the gaps
    rounds: int = 3
    batch: int = 40  # gap requests per round, so a slow radio is not flooded
    values: dict[str, float] = field(default_factory=dict)
    count: int | None = None
    _indices: set[int] = field(default_factory=set)
    _last_s: float = -math.inf
    _round: int = 0
    settled: bool = False

    def start(self, now_s: float) -> None:
        """Ask for the whole list."""
        self.send(mm.param_request_list(self.target))
        self._last_s = now_s

    def on_value(self, msg: MAVLinkMessage, now_s: float) -> None:
        """Record one PARAM_VALUE."""
        self.values[str(msg.param_id)] = float(msg.param_value)
        if msg.param_index != NO_INDEX:
            self._indices.add(int(msg.param_index))
            self.count = int(msg.param_count)
            self._last_s = now_s
        if self.complete:
            self.settled = True

    @property
    def complete(self) -> bool:
        return self.count is not None and len(self._indices) >= self.count

    def tick(self, now_s: float) -> None:
        """Ask for the gaps once the list has gone quiet; settle after `rounds`."""
        if self.settled or now_s - self._last_s < self.quiet_s:
            return
        if self._round >= self.rounds:
            self.settled = True
            return
        self._round += 1
        self._last_s = now_s
        if self.count is None:
            self.send(mm.param_request_list(self.target))
            return
        missing = [i for i in range(self.count) if i not in self._indices]
        for index in missing[: self.batch]:
            self.send(mm.param_request_read(self.target, index))

    def first_of(self, *names: str) -> str | None:
        """The first of `names` the autopilot has."""
        return next((n for n in names if n in self.values), None)


@dataclass
class ParamWriter:
    """Values we want parameters at, sent until the autopilot echoes them."""

    send: Callable[[MAVLinkMessage], None]
    target: Target
    table: ParamTable
    retry_s: float = 1.0
    wanted: dict[str, float] = field(default_factory=dict)
    _sent_s: dict[str, float] = field(default_factory=dict)

    def want(self, name: str, value: float, now_s: float) -> None:
        """Set `name` to `value` (sent now if it differs from what the autopilot has)."""
        if self.wanted.get(name) == value and name in self._sent_s:
            return
        self.wanted[name] = value
        if not self._holds(name):
            self._sent_s[name] = now_s
            self.send(mm.param_set(self.target, name, value))

    def tick(self, now_s: float) -> None:
        """Send again whatever the autopilot has not echoed within `retry_s`."""
        for name in self.wanted:
            if not self._holds(name) and now_s - self._sent_s.get(name, -math.inf) >= self.retry_s:
                self._sent_s[name] = now_s
                self.send(mm.param_set(self.target, name, self.wanted[name]))

    def _holds(self, name: str) -> bool:
        have = self.table.values.get(name)
        want = self.wanted[name]
        return have is not None and abs(have - want) <= FLOAT32_REL * max(1.0, abs(want))
