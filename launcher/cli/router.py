"""`swarm router`: a Zenoh router in a Python process, until SIGINT or SIGTERM.

Prints "router listening on ENDPOINT" (endpoints comma-separated) once its listeners
are bound, and exits 0 on a signal after closing its session. A port already in use
or a bad config file is exit 2 with a one-line message.

With `--tls DIR --manifest FILE` it listens on tls/ endpoints only, with mutual TLS
(DIR/router.pem, trusting DIR/ca.pem), and enforces the mission's access control
(`swarmd.transport.acl`): default deny, each drone, emitter and observer allowed only
its own part by its certificate's common name. The emitters and observers are those
with a certificate in DIR.
"""

from __future__ import annotations

import argparse
import math
import signal
from pathlib import Path
from types import FrameType
from typing import Any

from swarmd.errors import ConfigError
from swarmd.mission import load_manifest
from swarmd.transport import acl, tls
from swarmd.transport.router import DEFAULT_LISTEN, router_config, run_router
from swarmd.transport.session_config import DEFAULT_LEASE_S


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
    parser.add_argument(
        "--tls", type=Path, metavar="DIR", help="mutual TLS and the mission's ACL (with --manifest)"
    )
    parser.add_argument("--manifest", type=Path, help="the mission whose ACL to enforce")


def run(args: argparse.Namespace) -> int:
    if not 0 < args.lease < math.inf:  # an infinite lease overflows in zenoh's config
        raise ConfigError(f"--lease must be a positive number of seconds, got {args.lease}")
    config = router_config(
        args.listen or [DEFAULT_LISTEN],
        connect=args.connect,
        config_file=args.zenoh_config,
        lease_s=args.lease,
        multicast=False if args.no_multicast else None,
        **_secured(args.tls, args.manifest),
    )
    stopped: list[int] = []

    def on_signal(signo: int, frame: FrameType | None) -> None:
        # Only a flag (no lock, no zenoh call): the main loop sees it and closes.
        stopped.append(signo)

    for signo in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signo, on_signal)
    run_router(config, lambda: bool(stopped), _announce)
    return 0


def _secured(tls_dir: Path | None, manifest_path: Path | None) -> dict[str, Any]:
    """The TLS identity and access control `--tls` and `--manifest` ask for."""
    if tls_dir is None:
        if manifest_path is not None:
            raise ConfigError("--manifest goes with --tls (it is the ACL's mission)")
        return {}
    if manifest_path is None:
        raise ConfigError("--tls needs --manifest: the router enforces that mission's ACL")
    if not manifest_path.is_file():
        raise ConfigError(f"--manifest {manifest_path}: no such file")
    manifest = load_manifest(manifest_path)
    files = tls.identity(tls_dir, tls.ROUTER, mission_id=manifest.mission_id)
    emitters, observers = acl.issued_names(tls_dir)
    rules = acl.router_acl(
        manifest.mission_id, manifest.drones, emitters=emitters, observers=observers
    )
    return {"tls_files": files, "access_control": rules}


def _announce(endpoints: list[str]) -> None:
    print(f"router listening on {', '.join(endpoints)}", flush=True)
