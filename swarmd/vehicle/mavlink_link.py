"""The MAVLink connection under an autopilot backend, behind one small interface.

A `Link` sends message objects (`swarmd.vehicle.mavlink_messages`) and hands back,
without ever blocking, the messages that have arrived since the last call. Two
links implement it:

- `PymavlinkLink`: any pymavlink connection string (`tcp:HOST:PORT`, `udpin:...`,
  `udpout:...`, a serial device with `DEVICE,BAUD`). pymavlink's TCP and UDP sockets
  and its serial ports (timeout 0) are already non-blocking; its own reconnection
  sleeps, so it is switched off, and a TCP peer that closes leaves the link `closed`
  for good (the backend reports a lost vehicle; it does not dial again).
- `MemoryLink`: two ends joined in memory (`memory_link_pair`). Messages are packed
  into real MAVLink 2 bytes and parsed again on the other side, so tests exercise
  the encoding with no socket and no thread. `cut` drops everything both ways, as a
  radio out of range would.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable
from typing import Protocol

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from swarmd.errors import VehicleError
from swarmd.vehicle.mavlink_messages import MAVLinkMessage

# We are the drone's mission computer acting as a ground station for its autopilot:
# ArduPilot's default SYSID_MYGCS is 255, and 190 is MAV_COMP_ID_MISSIONPLANNER.
SOURCE_SYSTEM = 255
SOURCE_COMPONENT = 190
MAX_MESSAGES_PER_RECEIVE = 2000  # a backlog is read over several polls, not in one


class Link(Protocol):
    """A MAVLink connection that never blocks."""

    @property
    def closed(self) -> bool:
        """The connection is gone for good (closed by us, or a TCP peer hung up)."""

    def send(self, msg: MAVLinkMessage) -> None:
        """Pack and send `msg` (silently dropped once the link is closed)."""

    def receive(self) -> list[MAVLinkMessage]:
        """The messages that have arrived since the last call, oldest first."""

    def close(self) -> None:
        """Close the connection; idempotent."""


LinkOpener = Callable[[str], Link]


class PymavlinkLink:
    """A pymavlink `mavfile` made strictly non-blocking (see the module docstring)."""

    def __init__(self, conn: mavutil.mavfile, url: str) -> None:
        self._conn = conn
        self.url = url
        self._closed = False
        # pymavlink prints "EOF on TCP socket" and tries to reconnect (with sleeps) on
        # every read after the peer hangs up; we only want to know that it happened.
        if hasattr(conn, "handle_eof"):
            conn.handle_eof = self._hung_up
            conn.handle_disconnect = self._hung_up

    @classmethod
    def open(cls, url: str) -> PymavlinkLink:
        """Open `url`; VehicleError (naming the URL) if it cannot be opened now."""
        device, baud = split_serial(url)
        # pymavlink picks MAVLink 2 from this variable (and sets it itself once it
        # hears MAVLink 2); our messages are MAVLink 2 objects, so it must be set first.
        os.environ["MAVLINK20"] = "1"
        try:
            conn = mavutil.mavlink_connection(
                device,
                baud=baud,
                source_system=SOURCE_SYSTEM,
                source_component=SOURCE_COMPONENT,
                dialect="ardupilotmega",
                autoreconnect=False,
                retries=0,  # one attempt: the caller retries without sleeping here
                robust_parsing=True,
            )
        except (OSError, ValueError, ImportError) as err:
            raise VehicleError(f"--mavlink {url}: cannot open ({err})") from None
        return cls(conn, url)

    @property
    def closed(self) -> bool:
        return self._closed

    def send(self, msg: MAVLinkMessage) -> None:
        if self._closed:
            return
        try:
            self._conn.mav.send(msg)
        except OSError:
            self._hung_up()

    def receive(self) -> list[MAVLinkMessage]:
        out: list[MAVLinkMessage] = []
        while not self._closed and len(out) < MAX_MESSAGES_PER_RECEIVE:
            try:
                msg = self._conn.recv_msg()
            except OSError:
                self._hung_up()
                break
            if msg is None:
                break
            if msg.get_type() != "BAD_DATA":
                out.append(msg)
        return out

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            with contextlib.suppress(OSError):  # already gone: nothing left to release
                self._conn.close()

    def _hung_up(self) -> None:
        self.close()


def split_serial(url: str) -> tuple[str, int]:
    """`DEVICE,BAUD` as MAVProxy writes a serial port, or any other URL with 115200."""
    device, sep, baud = url.rpartition(",")
    if sep and baud.isdigit() and not url.startswith(("tcp", "udp")):
        return device, int(baud)
    return url, 115200


class MemoryLink:
    """One end of an in-memory link (see `memory_link_pair`)."""

    def __init__(self, source_system: int, source_component: int) -> None:
        self._mav = mavlink2.MAVLink(self, source_system, source_component)
        self._parser = mavlink2.MAVLink(None)
        self._inbox = bytearray()
        self.peer: MemoryLink | None = None
        self.cut = False
        self._closed = False
        self.sent: list[MAVLinkMessage] = []  # everything this end sent, for tests

    @property
    def closed(self) -> bool:
        return self._closed

    def send(self, msg: MAVLinkMessage) -> None:
        if self._closed:
            return
        self.sent.append(msg)
        self._mav.send(msg)  # packs and calls self.write

    def write(self, data: bytes) -> None:
        """pymavlink's `file` interface: the packed bytes go to the peer's inbox."""
        peer = self.peer
        if peer is not None and not self.cut and not peer.cut and not peer.closed:
            peer._inbox += data

    def receive(self) -> list[MAVLinkMessage]:
        if not self._inbox:
            return []
        data, self._inbox = bytes(self._inbox), bytearray()
        return list(self._parser.parse_buffer(data) or [])

    def close(self) -> None:
        self._closed = True
        if self.peer is not None:
            self.peer._closed = True  # like a TCP peer hanging up


def memory_link_pair(
    autopilot_system: int = 1, autopilot_component: int = 1
) -> tuple[MemoryLink, MemoryLink]:
    """(our end, the autopilot's end), joined in memory."""
    ours = MemoryLink(SOURCE_SYSTEM, SOURCE_COMPONENT)
    theirs = MemoryLink(autopilot_system, autopilot_component)
    ours.peer, theirs.peer = theirs, ours
    return ours, theirs
