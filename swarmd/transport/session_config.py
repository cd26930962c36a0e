"""The Zenoh configuration of every geoswarm process: `zenoh_config` and its parts.

One function builds the `zenoh.Config` of a drone, a router, an emitter, an observer or
an outsider from flags, an optional user file (`--zenoh-config`, which always wins), the
mission's TLS files and a router's ACL. What it sets, and why, is next to each constant
below: the link lease, the reconnect period, the transmit queue, the thread pools, the
largest message a drone's link takes in and the batch size on a udp/ link.
`swarmd.transport.zenoh_bus` opens sessions with it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import zenoh

from swarmd.errors import ConfigError
from swarmd.transport import tls

DEFAULT_LEASE_S = 1.0
MODES = ("client", "peer", "router")
# Reconnect to a restarted router quickly (zenoh's default starts at 1 s, up to 4 s).
RECONNECT_RETRY = "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}"
# A protocol phase is a burst: every drone's message to every drone at once, ~100 kB per
# link at N = 100. zenoh's default data queue (2 batches) drops whatever does not fit
# after waiting 1 ms, and a receiver busy on a loaded core falls that far behind: at
# N = 100 a third of the authenticated fan-in rounds lost messages. Queue more, wait longer.
TX_DATA_QUEUE_BATCHES = 16
WAIT_BEFORE_DROP_US = 50_000
# zenoh runs five thread pools (rx with two workers, tx, net, acc, app); a drone has one
# link, and every hand-off between them is a context switch per burst. With a hundred
# processes on two cores those cost more than the parallelism gains: one thread for all
# of them cut the N = 100 reveal window by about a third (docs/figures.md, "One Zenoh
# thread per process"). A ZENOH_RUNTIME already in the environment wins. A router keeps
# zenoh's own pools (DEFAULT_RUNTIME): it has a link per process, and with one thread
# a link gone dark or a flood on one stalls routing for every drone.
RUNTIME_ENV = "ZENOH_RUNTIME"
ONE_THREAD_RUNTIME = (
    "(rx: (handover: app), tx: (handover: app), net: (handover: app), acc: (handover: app))"
)
DEFAULT_RUNTIME = "()"
# A drone's link: batches of at most 16 KiB (the peer's side is negotiated down to it),
# and a message reassembled from fragments is dropped past 16 KiB, so no sample a
# drone holds is larger. The largest frame is 10,752 bytes (codec: an Evidence, 256 tags).
RX_LIMIT_BYTES = 16 * 1024
# A udp/ link has no retransmission: zenoh's reliable channel is only as reliable as its
# link, and a datagram is lost whole. A batch larger than one Ethernet frame leaves as
# IP fragments, any one of which loses the datagram and every message batched in it (at
# 5 % loss per packet, 46 % of 16 KiB batches). So a drone on udp/ sends batches that fit
# one frame, and the router's side of the link is negotiated down to it; zenoh fragments
# a larger message itself. 1400: a 1500-byte MTU less IPv6 and UDP headers, and a tunnel's.
UDP_BATCH_BYTES = 1400


def zenoh_config(
    mode: str,
    *,
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: Path | None = None,
    lease_s: float = DEFAULT_LEASE_S,
    multicast: bool | None = None,
    tls_files: tls.TLSFiles | None = None,
    access_control: Mapping[str, Any] | None = None,
) -> zenoh.Config:
    """A zenoh.Config for one geoswarm node.

    With `tls_files` every endpoint is a `tls/` one (`tcp/` is rewritten, others are
    refused) and the links use mutual TLS from those files (`swarmd.transport.tls`);
    `access_control` is a router's ACL (`swarmd.transport.acl.router_acl`). A drone
    with a `udp/` endpoint sends batches of one datagram each (UDP_BATCH_BYTES).

    Precedence: `config_file` (JSON5, e.g. with TLS or user-password authentication)
    is loaded first and passed through untouched. Each of our settings (mode, connect
    and listen endpoints, multicast scouting, link lease, reconnect period) is then
    applied only where the file leaves that key at zenoh's built-in default, so a key
    the file sets always wins over a flag. (A file that sets a key to exactly zenoh's
    default value cannot be told apart from one that leaves it out.)
    Empty `connect`/`listen` and `multicast=None` mean "no opinion".
    """
    if mode not in MODES:
        raise ConfigError(f"zenoh mode must be one of {', '.join(MODES)}, not {mode!r}")
    _choose_runtime(mode)
    if not lease_s > 0:
        raise ConfigError(f"lease must be positive, got {lease_s}")
    for endpoint in (*connect, *listen):
        _check_endpoint(endpoint)
    udp = any(_is_udp(e) for e in (*connect, *listen))
    if tls_files is not None:
        connect, listen = _tls_endpoints(connect), _tls_endpoints(listen)
        # A scouted router is dialled on whatever locator it announces, tcp/ included:
        # under TLS only the endpoints we were given count.
        multicast = False if multicast is None else multicast
    config = _load(config_file)
    default = zenoh.Config()
    ours: dict[str, Any] = {
        "mode": mode,
        "transport/link/tx/lease": round(lease_s * 1000),
        "connect/retry": RECONNECT_RETRY,
        "transport/link/tx/queue/size/data": TX_DATA_QUEUE_BATCHES,
        "transport/link/tx/queue/congestion_control/drop/wait_before_drop": WAIT_BEFORE_DROP_US,
    }
    ours |= _link_limits(mode, udp=udp)
    if connect:
        ours["connect/endpoints"] = list(connect)
    if listen:
        ours["listen/endpoints"] = list(listen)
    if multicast is not None:
        ours["scouting/multicast/enabled"] = multicast
    if tls_files is not None:
        serves = bool(listen) or mode == "router"
        ours |= tls.settings(tls_files, listen=serves, connect=bool(connect))
        ours["transport/link/tls/close_link_on_expiration"] = True
        if not listen:  # zenoh's default listener for a peer or router would be plain tcp
            ours["listen/endpoints"] = []
    if access_control is not None:
        ours["access_control"] = dict(access_control)
    for key, value in ours.items():
        if config.get_json(key) == default.get_json(key):
            text = value if isinstance(value, str) and value.startswith("{") else json.dumps(value)
            _insert(config, key, text)
    return config


def tls_client_config(
    ca: Path,
    cert: Path | None,
    key: Path | None,
    connect: Sequence[str],
    *,
    check: bool = True,
) -> zenoh.Config:
    """A client config that dials `connect` over TLS, trusting CA certificate `ca` and
    presenting `cert`/`key` (None, None: no certificate, as an outsider would).

    With `check` the files are checked first (`swarmd.transport.tls.check`: ConfigError
    for an unreadable, exposed or expired file); `check=False` passes any files to zenoh
    untouched, for attacks that try a stolen or foreign certificate."""
    files = tls.TLSFiles(ca, cert, key)
    if check:
        tls.check(files)
    return zenoh_config("client", connect=connect, multicast=False, tls_files=files)


ZenohConfig = zenoh.Config  # for modules that pass configs along without importing zenoh


def _choose_runtime(mode: str) -> None:
    """Zenoh's thread pools for this process (read once, when its first session
    starts): one thread for a drone, zenoh's own for a router, unless the environment
    already names one. A router does not keep the one-thread value a launcher set for
    itself and passed on in the environment."""
    if mode != "router":
        os.environ.setdefault(RUNTIME_ENV, ONE_THREAD_RUNTIME)
    elif os.environ.get(RUNTIME_ENV, ONE_THREAD_RUNTIME) == ONE_THREAD_RUNTIME:
        os.environ[RUNTIME_ENV] = DEFAULT_RUNTIME


def _link_limits(mode: str, *, udp: bool) -> dict[str, Any]:
    """The largest message a non-router's link takes in (RX_LIMIT_BYTES), and its
    batches: one datagram per Ethernet frame on a udp/ link (UDP_BATCH_BYTES)."""
    if mode == "router":
        return {}
    return {
        "transport/link/tx/batch_size": UDP_BATCH_BYTES if udp else RX_LIMIT_BYTES,
        "transport/link/rx/max_message_size": RX_LIMIT_BYTES,
    }


def _load(config_file: Path | None) -> zenoh.Config:
    if config_file is None:
        return zenoh.Config()
    if not config_file.is_file():
        raise ConfigError(f"--zenoh-config {config_file}: no such file")
    try:
        return zenoh.Config.from_file(str(config_file))
    except zenoh.ZError as err:
        raise ConfigError(f"--zenoh-config {config_file}: {err}") from None


def _check_endpoint(endpoint: str) -> None:
    """Refuse an endpoint without a protocol in our words; zenoh's error quotes its sources."""
    protocol, _, address = endpoint.partition("/")
    if not protocol.replace("-", "").isalnum() or not address:  # unixsock-stream/... too
        raise ConfigError(
            f"endpoint {endpoint!r} must be <protocol>/<address>, e.g. tcp/127.0.0.1:7447"
        )


def _is_udp(endpoint: str) -> bool:
    return endpoint.partition("/")[0] == "udp"


def _tls_endpoints(endpoints: Sequence[str]) -> list[str]:
    """Each endpoint as a tls/ one (`tls.endpoint`); a udp/ one cannot carry TLS."""
    if any(_is_udp(e) for e in endpoints):
        raise ConfigError("a udp/ link cannot carry TLS (zenoh's TLS runs over TCP)")
    return [tls.endpoint(e) for e in endpoints]


def _insert(config: zenoh.Config, key: str, json5: str) -> None:
    try:
        config.insert_json5(key, json5)
    except zenoh.ZError as err:
        raise ConfigError(f"zenoh config {key} = {json5}: {err}") from None
