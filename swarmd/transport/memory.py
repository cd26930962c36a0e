"""An in-process message bus for simulation, on a virtual clock.

Every publication is delivered separately to each recipient, after a seeded random
latency, and may be lost; different latencies reorder messages. A sender may address
one recipient (`to=`), which is how a simulated liar equivocates: different peers
get different signed messages. Nothing here sleeps: the harness pops deliveries in
time order.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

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


@dataclass(order=True)
class Delivery:
    at: float
    seq: int
    recipient: DroneId = field(compare=False)
    payload: bytes = field(compare=False)


class MemoryBus:
    """Seeded, lossy, reordering broadcast between a fixed set of drones."""

    def __init__(self, members: list[DroneId], link: LinkModel, rng: np.random.Generator) -> None:
        self.members = list(members)
        self.link = link
        self.rng = rng
        self._queue: list[Delivery] = []
        self._seq = 0
        self.sent = 0
        self.lost = 0

    def publish(
        self, sender: DroneId, payload: bytes, now: float, *, to: DroneId | None = None
    ) -> None:
        """Send to every other member (or just `to`), each copy on its own delay."""
        recipients = [to] if to is not None else [m for m in self.members if m != sender]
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
            heapq.heappush(self._queue, Delivery(now + float(delay), self._seq, recipient, payload))

    def next_time(self) -> float | None:
        return self._queue[0].at if self._queue else None

    def pop(self) -> Delivery:
        return heapq.heappop(self._queue)
