"""The drones' links to Zenoh: which transport, and the endpoints built from it.

`swarm run --transport tcp|udp` picks the link every drone, zombie, emitter and
outsider dials, locally and in containers. A router always listens on tcp/ as well:
the compose healthcheck probes it, and routers of different sites join each other
over it (their links keep TCP's retransmission). Under udp/ it also listens on the
same port number for UDP.

Zenoh retransmits nothing on a udp/ link: a lost datagram's messages are lost, even
those published reliably, so the protocol's own recovery is all there is
(docs/deploy.md, "Real packet loss over UDP"). The drones' batches are sized to one
datagram per Ethernet frame (`swarmd.transport.session_config.UDP_BATCH_BYTES`). Zenoh's
TLS runs over TCP: udp/ carries no TLS, and `check_transport` refuses the pair.
"""

from __future__ import annotations

import contextlib
import socket

from swarmd.errors import ConfigError

TRANSPORTS = ("tcp", "udp")
LOOPBACK = "127.0.0.1"


def endpoint(port: int, transport: str = "tcp", host: str = LOOPBACK) -> str:
    """`<transport>/<host>:<port>`, e.g. tcp/127.0.0.1:7447."""
    if transport not in TRANSPORTS:
        raise ValueError(f"transport {transport!r} is not one of {TRANSPORTS}")
    return f"{transport}/{host}:{port}"


def router_endpoints(port: int, transport: str, host: str = LOOPBACK) -> list[str]:
    """Where a router listens: tcp/ always, and the drones' transport if another."""
    listen = [endpoint(port, "tcp", host)]
    if transport != "tcp":
        listen.append(endpoint(port, transport, host))
    return listen


def check_transport(transport: str, *, tls: bool, by_default: bool = False) -> None:
    """ConfigError if `transport` cannot go with TLS; `by_default`: the TLS was not asked
    for but is the runner's default (containers), so the message names --no-tls."""
    if transport == "udp" and tls:
        if by_default:
            raise ConfigError(
                "--transport udp cannot carry TLS, which containers use by default: add --no-tls"
            )
        raise ConfigError("--transport udp cannot carry TLS (zenoh's TLS runs over TCP)")


def free_ports(count: int, transport: str = "tcp") -> list[int]:
    """`count` distinct loopback ports that were free a moment ago, for TCP (and, for
    `transport` udp, for UDP as well: a router listens on both)."""
    held: list[socket.socket] = []
    ports: list[int] = []
    try:
        while len(ports) < count:
            tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            held.append(tcp)
            tcp.bind((LOOPBACK, 0))
            port = tcp.getsockname()[1]
            if transport == "udp":
                udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                held.append(udp)
                try:
                    udp.bind((LOOPBACK, port))
                except OSError:
                    continue  # taken for UDP: the TCP socket stays held, so not drawn again
            ports.append(port)
        return ports
    finally:
        for s in held:
            with contextlib.suppress(OSError):
                s.close()
