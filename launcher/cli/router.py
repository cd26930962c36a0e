"""`swarm router`: a Zenoh router in a Python process, until SIGINT or SIGTERM.

Prints "router listening on ENDPOINT" (endpoints comma-separated) once its listeners
are bound, and exits 0 on a signal after closing its session. A port already in use
or a bad config file is exit 2 with a one-line message.
"""

from __future__ import annotations

import argparse
import signal
from pathlib import Path
from types import FrameType

from swarmd.transport.router import DEFAULT_LISTEN, router_config, run_router
from swarmd.transport.zenoh_bus import DEFAULT_LEASE_S


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on, repeatable (default {DEFAULT_LISTEN})",
    )
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="another router to join (a router per site), repeatable",
    )
    parser.add_argument(
        "--zenoh-config", type=Path, help="zenoh JSON5 config, passed through (its keys win)"
    )
    parser.add_argument(
        "--lease", type=float, default=DEFAULT_LEASE_S, help="link lease in seconds"
    )
    parser.add_argument("--no-multicast", action="store_true", help="disable multicast scouting")


def run(args: argparse.Namespace) -> int:
    config = router_config(
        args.listen or [DEFAULT_LISTEN],
        connect=args.connect,
        config_file=args.zenoh_config,
        lease_s=args.lease,
        multicast=False if args.no_multicast else None,
    )
    stopped: list[int] = []

    def on_signal(signo: int, frame: FrameType | None) -> None:
        # Only a flag (no lock, no zenoh call): the main loop sees it and closes.
        stopped.append(signo)

    for signo in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signo, on_signal)
    run_router(config, lambda: bool(stopped), _announce)
    return 0


def _announce(endpoints: list[str]) -> None:
    print(f"router listening on {', '.join(endpoints)}", flush=True)
