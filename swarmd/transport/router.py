"""A Zenoh router as a Python process (`mode: router`), for hosts without `zenohd`.

Clients connect to it and it routes between them. It holds no application state, so
a restarted router on the same endpoint is rejoined by every client: they keep
retrying their connect endpoints (`session_config.RECONNECT_RETRY`) and re-declare their
tokens and subscriptions on the new link.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from swarmd.transport import tls
from swarmd.transport.session_config import DEFAULT_LEASE_S, ZenohConfig, zenoh_config
from swarmd.transport.zenoh_bus import router_session

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
STOP_POLL_S = 0.2


def router_config(
    listen: Sequence[str],
    *,
    connect: Sequence[str] = (),
    config_file: Path | None = None,
    lease_s: float = DEFAULT_LEASE_S,
    multicast: bool | None = None,
    tls_files: tls.TLSFiles | None = None,
    access_control: Mapping[str, Any] | None = None,
) -> ZenohConfig:
    """The router's config: `zenoh_config` in router mode (same precedence rules);
    `connect` lists other routers to join, for a swarm spread over sites. Under TLS
    (`tls_files`, the router's own identity) it listens on tls/ only, and enforces
    `access_control` (`swarmd.transport.acl.router_acl`) on every link."""
    return zenoh_config(
        "router",
        listen=listen,
        connect=connect,
        config_file=config_file,
        lease_s=lease_s,
        multicast=multicast,
        tls_files=tls_files,
        access_control=access_control,
    )


def run_router(
    config: ZenohConfig, should_stop: Callable[[], bool], ready: Callable[[list[str]], None]
) -> None:
    """Route until `should_stop()`; `ready(listen endpoints)` once the listeners are bound.

    Raises TransportError if the router cannot start (e.g. the port is taken)."""
    with router_session(config) as endpoints:
        ready(endpoints)
        while not should_stop():
            time.sleep(STOP_POLL_S)  # a signal handler sets the flag; sleep resumes after it
