"""The interface every live message bus offers the daemon (Zenoh, or a test fake)."""

from __future__ import annotations

from typing import Protocol

from swarmd.core.messages import DroneId


class Bus(Protocol):
    """Publish/subscribe plus membership, for one drone process.

    Callbacks underneath only enqueue; the daemon's single loop drains. Nothing here
    may block for longer than `wait`'s timeout.
    """

    def publish(self, key: str, payload: bytes, to: DroneId | None = None) -> None:
        """Send `payload` on `key` (never blocks on the network). `to` is a wish for
        one recipient alone: pub/sub cannot address a peer, so the Zenoh bus delivers
        to every subscriber anyway, and only the simulator's network honours it."""

    def drain(self) -> list[tuple[str, bytes]]:
        """Everything received since the last drain, oldest first."""

    def wait(self, timeout_s: float) -> None:
        """Block until something arrives or `timeout_s` passes."""

    def quiet(self, prefixes: tuple[str, ...]) -> None:
        """From now on, samples whose key starts with one of `prefixes` are queued
        without ending a `wait`: the next drain picks them up, whenever that is."""

    def alive(self) -> frozenset[DroneId]:
        """Drones whose liveliness token is currently present (including our own)."""

    def close(self) -> None:
        """Undeclare everything and close the session. Safe to call twice."""
