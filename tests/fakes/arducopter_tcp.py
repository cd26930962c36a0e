"""The ArduCopter stand-in on TCP, as SITL serves its first port (5760 + 10·i).

`StandinServer` listens on 127.0.0.1, accepts one client at a time and runs a
`FakeArduCopter` for it in a thread. Like SITL, simulated time starts when the first
client connects and runs at `speedup` (times `rate`, below 1 for a SITL that falls
behind on a loaded machine). `with StandinServer(...) as server:` always stops the
thread and closes every socket; `server.act(fn)` runs `fn(copter)` between two steps
(the faults on demand). `python -m tests.fakes.arducopter_tcp --port P` runs one
until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import select
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.fakes.arducopter import FakeArduCopter, FakeConfig

STEP_S = 0.005  # wall seconds between the stand-in's steps


class SocketLink:
    """The stand-in's end of a TCP connection, as a non-blocking `Link`."""

    def __init__(self, sock: socket.socket, system: int, component: int) -> None:
        sock.setblocking(False)
        self.sock = sock
        self._mav = mavlink2.MAVLink(self, system, component)
        self._parser = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True
        self._closed = False

    @property
    def closed(self) -> bool:
        return self._closed

    def send(self, msg: Any) -> None:
        if not self._closed:
            self._mav.send(msg)

    def write(self, data: bytes) -> None:
        try:
            self.sock.sendall(data)
        except BlockingIOError:
            pass  # the client is not reading: drop, as SITL drops a full UART
        except OSError:
            self.close()

    def receive(self) -> list[Any]:
        chunks: list[bytes] = []
        while not self._closed:
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                break
            except OSError:
                self.close()
                break
            if not data:
                self.close()
                break
            chunks.append(data)
        if not chunks:
            return []
        msgs = self._parser.parse_buffer(b"".join(chunks)) or []
        return [m for m in msgs if m.get_type() != "BAD_DATA"]

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            with contextlib.suppress(OSError):
                self.sock.shutdown(socket.SHUT_RDWR)
            self.sock.close()


class StandinServer:
    """A FakeArduCopter behind a TCP port, in a thread (see the module docstring)."""

    def __init__(
        self,
        config: FakeConfig | None = None,
        *,
        port: int = 0,
        speedup: float = 1.0,
        rate: float = 1.0,
    ) -> None:
        self.config = config or FakeConfig()
        self.speedup, self.rate = speedup, rate
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind(("127.0.0.1", port))
        self._listener.listen(1)
        self.port = int(self._listener.getsockname()[1])
        self.copter: FakeArduCopter | None = None
        self.clients = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._started_wall: float | None = None
        self._thread = threading.Thread(target=self._serve, name="arducopter-standin", daemon=True)

    def __enter__(self) -> StandinServer:
        self._thread.start()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    @property
    def url(self) -> str:
        return f"tcp:127.0.0.1:{self.port}"

    def sim_time_s(self) -> float:
        """The stand-in's simulated seconds since its first client connected."""
        if self._started_wall is None:
            return 0.0
        return (time.monotonic() - self._started_wall) * self.speedup * self.rate

    def act(self, action: Callable[[FakeArduCopter], object]) -> object:
        """Run `action(copter)` between two steps; the copter must exist."""
        with self._lock:
            if self.copter is None:
                raise RuntimeError("no client has connected yet")
            return action(self.copter)

    def stop(self) -> None:
        """Stop the thread and close every socket; idempotent."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=10)
        with self._lock:
            if self.copter is not None:
                self.copter.link.close()
        self._listener.close()

    def _serve(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._listener], [], [], 0.05)
            if not ready:
                continue
            try:
                sock, _ = self._listener.accept()
            except OSError as err:
                if err.errno in (errno.EBADF, errno.EINVAL):
                    return  # closed under us by stop()
                raise
            self._run_client(sock)

    def _run_client(self, sock: socket.socket) -> None:
        link = SocketLink(sock, self.config.system, self.config.component)
        with self._lock:
            self.clients += 1
            copter = self.copter
            if copter is None:
                self._started_wall = time.monotonic()
                copter = self.copter = FakeArduCopter(link, self.config)
            else:
                copter.link = link  # a new client: the same vehicle, a new link
        while not self._stop.is_set() and not link.closed:
            with self._lock:
                copter.step(self.sim_time_s())
            time.sleep(STEP_S)


def main(argv: Sequence[str] | None = None) -> int:
    """Serve one stand-in until SIGINT or SIGTERM."""
    p = argparse.ArgumentParser(prog="arducopter-standin")
    p.add_argument("--port", type=int, default=5760)
    p.add_argument("--speedup", type=float, default=1.0)
    p.add_argument("--ekf-ready", type=float, default=40.0, help="simulated s")
    p.add_argument("--naming", choices=("new", "old", "none"), default="new")
    args = p.parse_args(argv)
    naming = None if args.naming == "none" else args.naming
    config = FakeConfig(ekf_ready_s=args.ekf_ready, naming=naming)
    stop = threading.Event()
    for signo in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signo, lambda *_: stop.set())
    with StandinServer(config, port=args.port, speedup=args.speedup) as server:
        print(f"stand-in listening on {server.url}", flush=True)
        while not stop.wait(0.1):
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
