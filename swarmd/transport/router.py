"""A Zenoh router as a Python process (`mode: router`), for hosts without `zenohd`.

Clients connect to it and it routes between them; it also holds no application
state, so a restarted router on the same endpoint is rejoined by every client (they
retry their connect endpoints, see `zenoh_bus.RECONNECT_RETRY`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import zenoh

from swarmd.errors import TransportError
from swarmd.transport.zenoh_bus import DEFAULT_LEASE_S, zenoh_config

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
STOP_POLL_S = 0.2


def router_config(
    listen: Sequence[str],
    *,
    config_file: Path | None = None,
    lease_s: float = DEFAULT_LEASE_S,
    multicast: bool | None = None,
) -> zenoh.Config:
    """The router's config: `zenoh_config` in router mode (same precedence rules)."""
    return zenoh_config(
        "router", listen=listen, config_file=config_file, lease_s=lease_s, multicast=multicast
    )


def run_router(
    config: zenoh.Config, should_stop: Callable[[], bool], ready: Callable[[list[str]], None]
) -> None:
    """Route until `should_stop()`; `ready(listen endpoints)` once the listeners are bound.

    Raises TransportError if the session cannot be opened (e.g. the port is taken)."""
    try:
        session = zenoh.open(config)
    except zenoh.ZError as err:
        raise TransportError(f"cannot start the router: {err}") from None
    try:
        endpoints = _endpoints(config)
        ready(endpoints)
        while not should_stop():
            time.sleep(STOP_POLL_S)
    finally:
        session.close()  # type: ignore[no-untyped-call]


def _endpoints(config: zenoh.Config) -> list[str]:
    value = json.loads(config.get_json("listen/endpoints"))
    if isinstance(value, dict):  # zenoh's per-mode default
        value = value.get("router", [])
    return [str(e) for e in value]
