"""An in-process network for simulation, on a virtual clock.

Each drone gets a `MemoryEndpoint`, which is a `swarmd.transport.base.Bus`, so the
simulator runs the real drone shell (`swarmd.daemon.Daemon`) over it. Every
publication is delivered separately to each other live endpoint, after a seeded
random latency, and may be lost; different latencies reorder messages. A sender may
address one recipient (`to=`), which is how a simulated liar equivocates: different
peers get different signed messages.

Nothing here sleeps and nothing reads a clock of its own: `publish` stamps a
delivery with the harness's clock, and the harness pops deliveries in time order
(`next_time`, `pop`), then turns the recipient's daemon, which drains its inbox.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from swarmd.core.messages import DroneId


@dataclass(frozen=True)
class LinkModel:
    """Latency in seconds (uniform between the bounds) and an independent loss rate."""

    latency_min_s: float = 0.005
    latency_max_s: float = 0.050
    loss: float = 0.0

    def __post_init__(self) -> None:
        if not 0 <= self.latency_min_s <= self.latency_max_s:
            raise ValueError("latency bounds must satisfy 0 <= min <= max")
        if not 0 <= self.loss < 1:
            raise ValueError("loss must be in [0, 1)")


class Delivery(NamedTuple):
    """One copy in flight; ordered by (at, seq), so equal times keep sending order."""

    at: float
    seq: int
    recipient: DroneId
    key: str
    payload: bytes


class MemoryNetwork:
    """Seeded, lossy, reordering broadcast between a fixed set of drones."""

    def __init__(
        self,
        members: Iterable[DroneId],
        link: LinkModel,
        rng: np.random.Generator,
        clock: Callable[[], float],
    ) -> None:
        self.members = list(members)
        self.link, self.rng, self.clock = link, rng, clock
        self.endpoints = {m: MemoryEndpoint(self, m) for m in self.members}
        self.departed: set[DroneId] = set()
        self._alive = frozenset(self.members)
        self._queue: list[Delivery] = []
        self._seq = 0
        self.sent = 0  # copies handed to the links, lost ones included
        self.lost = 0

    def endpoint(self, drone: DroneId) -> MemoryEndpoint:
        return self.endpoints[drone]

    def alive(self) -> frozenset[DroneId]:
        return self._alive

    def depart(self, drones: Iterable[DroneId]) -> None:
        """These drones are gone for good: their liveliness tokens vanish, and they
        neither send nor receive any more."""
        self.departed.update(drones)
        self._alive = frozenset(self.members) - self.departed

    def send(self, sender: DroneId, key: str, payload: bytes, to: DroneId | None) -> None:
        """Queue one copy for every other live member (or just `to`), each on its own
        latency, and lose each with the link's probability."""
        if sender in self.departed:
            return
        recipients = [to] if to is not None else [m for m in self._alive if m != sender]
        now = self.clock()
        delays = self.rng.uniform(
            self.link.latency_min_s, self.link.latency_max_s, size=len(recipients)
        )
        kept = self.rng.random(len(recipients)) >= self.link.loss
        for recipient, delay, keep in zip(recipients, delays, kept, strict=True):
            self.sent += 1
            if not keep:
                self.lost += 1
                continue
            self._seq += 1
            heapq.heappush(
                self._queue, Delivery(now + float(delay), self._seq, recipient, key, payload)
            )

    def next_time(self) -> float | None:
        """When the next delivery lands (None: nothing in flight)."""
        return self._queue[0].at if self._queue else None

    def pop(self) -> Delivery:
        """Land the next delivery in its recipient's inbox (unless it has departed)."""
        delivery = heapq.heappop(self._queue)
        if delivery.recipient not in self.departed:
            self.endpoints[delivery.recipient].inbox.append((delivery.key, delivery.payload))
        return delivery


@dataclass
class MemoryEndpoint:
    """One drone's `Bus` on a `MemoryNetwork`."""

    network: MemoryNetwork
    me: DroneId
    inbox: list[tuple[str, bytes]] = field(default_factory=list)
    quieted: tuple[str, ...] = ()
    closed: bool = False
    overflow: int = 0  # the daemon logs it; an inbox here has no bound to overflow

    def publish(self, key: str, payload: bytes, to: DroneId | None = None) -> None:
        if not self.closed:
            self.network.send(self.me, key, payload, to)

    def drain(self) -> list[tuple[str, bytes]]:
        items, self.inbox = self.inbox, []
        return items

    def wait(self, timeout_s: float) -> None:
        """Returns at once: the harness, not the daemon, moves the virtual clock."""

    def quiet(self, prefixes: tuple[str, ...]) -> None:
        self.quieted = prefixes

    def wakes_for(self, key: str) -> bool:
        """Whether a sample on `key` ends a `wait` (the harness turns the daemon for
        it), or is only queued for the next drain, as on the Zenoh bus."""
        return not key.startswith(self.quieted) if self.quieted else True

    def alive(self) -> frozenset[DroneId]:
        return self.network.alive()

    def close(self) -> None:
        self.closed = True


__all__ = ["Delivery", "LinkModel", "MemoryEndpoint", "MemoryNetwork"]
