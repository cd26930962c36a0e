"""A stand-in for the `arducopter` SITL binary, for the launcher's `--sitl` tests.

`python -m tests.fakes.sitl_binary` takes SITL's command line (`-w -I i --sysid S
--model + --speedup X --home LAT,LON,ALT,HDG --defaults A,B`), refuses a defaults file
that does not exist (as SITL does) and flies at their WPNAV_SPEED, writes what it
was given to `argv.json` in its
working directory, holds the ports a real instance binds (TCP 5762 and 5763 + 10·i,
UDP 5501 + 10·i; on 127.0.0.1) and serves the ArduCopter stand-in
(`tests.fakes.arducopter_tcp`) on TCP 5760 + 10·i, with that home and system id,
until SIGTERM or SIGINT. `write_wrapper` makes an executable that runs it, as the
launcher runs a real binary.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from tests.fakes.arducopter import FakeConfig
from tests.fakes.arducopter_tcp import StandinServer

ROOT = Path(__file__).resolve().parents[2]
EKF_READY_S = 20.0  # simulated s: quicker than a real SITL's ~40 s, slow enough to be seen


def write_wrapper(path: Path) -> Path:
    """An executable shell script at `path` that runs this module with SITL's argv."""
    path.write_text(
        f'#!/bin/sh\nPYTHONPATH="{ROOT}" exec "{sys.executable}" -m tests.fakes.sitl_binary "$@"\n'
    )
    path.chmod(0o755)
    return path


def parse(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="arducopter")
    p.add_argument("-w", action="store_true")
    p.add_argument("-I", dest="instance", type=int, required=True)
    p.add_argument("--sysid", type=int, required=True)
    p.add_argument("--model", required=True)
    p.add_argument("--speedup", type=float, required=True)
    p.add_argument("--home", required=True)
    p.add_argument("--defaults", required=True)
    return p.parse_args(argv)


def hold(port: int, kind: socket.SocketKind) -> socket.socket:
    sock = socket.socket(socket.AF_INET, kind)
    sock.bind(("127.0.0.1", port))
    if kind == socket.SOCK_STREAM:
        sock.listen(1)
    return sock


def read_defaults(names: str) -> dict[str, float] | None:
    """The parameters of the comma-separated defaults files, later ones winning (None:
    one is missing)."""
    params: dict[str, float] = {}
    for name in names.split(","):
        path = Path(name)
        if not path.is_file():
            print(f"Failed to load defaults from {name}", file=sys.stderr)
            return None
        for line in path.read_text().splitlines():
            fields = line.split("#", 1)[0].replace(",", " ").split()
            if len(fields) == 2:
                params[fields[0]] = float(fields[1])
    return params


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(argv)
    params = read_defaults(args.defaults)
    if params is None:
        return 1
    lat, lon, alt, _heading = (float(x) for x in args.home.split(","))
    record = {"argv": sys.argv[1:], "cwd": os.getcwd(), "pid": os.getpid()}
    Path("argv.json").write_text(json.dumps(record))
    stop = threading.Event()
    for signo in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signo, lambda *_: stop.set())
    step = 10 * args.instance
    held = [hold(5762 + step, socket.SOCK_STREAM), hold(5763 + step, socket.SOCK_STREAM)]
    held.append(hold(5501 + step, socket.SOCK_DGRAM))
    speed_m_s = params.get("WPNAV_SPEED", 1000.0) / 100.0
    config = FakeConfig(
        system=args.sysid, home=(lat, lon, alt), ekf_ready_s=EKF_READY_S, speed_m_s=speed_m_s
    )
    try:
        with StandinServer(config, port=5760 + step, speedup=args.speedup):
            print(f"SERIAL0 on TCP port {5760 + step}", flush=True)
            while not stop.wait(0.1):
                pass
    finally:
        for sock in held:
            sock.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
