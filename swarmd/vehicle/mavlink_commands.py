"""COMMAND_LONGs and their COMMAND_ACKs: every command is acknowledged or accounted for.

A COMMAND_ACK names only the command id, not which request it answers, so at most
one command per id is in flight: four SET_MESSAGE_INTERVAL requests go one after
the other. A command with no ack after `ack_timeout_s` is sent again with its
`confirmation` field counting the retransmissions, as MAVLink asks, up to `tries`
times; then it is reported as unanswered. IN_PROGRESS restarts the wait. Every
ack, expected or not, is returned as an `Outcome` so the backend checks each one.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from swarmd.vehicle import mavlink_messages as mm
from swarmd.vehicle.mavlink_messages import MAVLinkMessage


@dataclass(frozen=True)
class Outcome:
    """How a command ended: `result` is a MAV_RESULT, or None when nothing answered."""

    label: str
    command: int
    result: int | None

    @property
    def accepted(self) -> bool:
        return self.result == mm.RESULT_ACCEPTED

    def describe(self) -> str:
        """`label`: the result's name, or that no ack came."""
        what = "no COMMAND_ACK" if self.result is None else mm.result_name(self.result)
        return f"{self.label}: {what}"


@dataclass
class _InFlight:
    label: str
    msg: MAVLinkMessage
    sent_at_s: float
    tries: int = 1


class CommandQueue:
    """Commands waiting for their acks, one in flight per command id (module docstring)."""

    def __init__(
        self,
        send: Callable[[MAVLinkMessage], None],
        *,
        ack_timeout_s: float = 1.5,
        tries: int = 3,
    ) -> None:
        self._send = send
        self.ack_timeout_s = ack_timeout_s
        self.tries = tries
        self._flying: dict[int, _InFlight] = {}
        self._waiting: dict[int, deque[tuple[str, MAVLinkMessage]]] = {}

    def submit(self, label: str, msg: MAVLinkMessage, now_s: float) -> None:
        """Send `msg` (a COMMAND_LONG) now, or once the same command id is answered."""
        command = int(msg.command)
        if command in self._flying:
            self._waiting.setdefault(command, deque()).append((label, msg))
        else:
            self._launch(command, label, msg, now_s)

    def pending(self, label: str) -> bool:
        """Whether a command with `label` is in flight or queued."""
        if any(f.label == label for f in self._flying.values()):
            return True
        return any(label == queued for q in self._waiting.values() for queued, _ in q)

    def on_ack(self, ack: MAVLinkMessage, now_s: float) -> Outcome:
        """The outcome a COMMAND_ACK brings (label "unexpected" if nothing was asked)."""
        command, result = int(ack.command), int(ack.result)
        flying = self._flying.get(command)
        if flying is None:
            return Outcome("unexpected", command, result)
        if result == mm.RESULT_IN_PROGRESS:
            flying.sent_at_s = now_s
            return Outcome(flying.label, command, result)
        self._next(command, now_s)
        return Outcome(flying.label, command, result)

    def tick(self, now_s: float) -> list[Outcome]:
        """Resend what went unanswered; the commands that ran out of tries."""
        out: list[Outcome] = []
        for command, flying in list(self._flying.items()):
            if now_s - flying.sent_at_s < self.ack_timeout_s:
                continue
            if flying.tries >= self.tries:
                out.append(Outcome(flying.label, command, None))
                self._next(command, now_s)
                continue
            flying.msg.confirmation = flying.tries
            flying.tries += 1
            flying.sent_at_s = now_s
            self._send(flying.msg)
        return out

    def clear(self) -> None:
        """Forget every command (a pilot is in charge: nothing more goes out)."""
        self._flying.clear()
        self._waiting.clear()

    def _launch(self, command: int, label: str, msg: MAVLinkMessage, now_s: float) -> None:
        self._flying[command] = _InFlight(label, msg, now_s)
        self._send(msg)

    def _next(self, command: int, now_s: float) -> None:
        del self._flying[command]
        queue = self._waiting.get(command)
        if queue:
            label, msg = queue.popleft()
            self._launch(command, label, msg, now_s)
