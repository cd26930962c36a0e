"""An in-process network for simulation, on a virtual clock.

Each drone gets a `MemoryEndpoint`, which is a `swarmd.transport.base.Bus`, so the
simulator runs the real drone shell (`swarmd.daemon.Daemon`) over it. Every
publication is delivered separately to each other live endpoint, after a seeded
random latency, and may be lost; different latencies reorder messages. A sender may
address one recipient (`to=`), which is how a simulated liar equivocates: different
peers get different signed messages.

Loss comes the ways radio links lose (`LinkModel`): independently per copy; in bursts,
each directed link a two-state Gilbert–Elliott channel (`BurstLoss`); at a rate of its
own per directed link (asymmetric links); and as a `Partition` that cuts one drone off
from everyone for a while.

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
class BurstLoss:
    """A Gilbert–Elliott channel per directed link: GOOD or BAD, moving GOOD -> BAD
    with probability `p_enter` and BAD -> GOOD with `p_leave` at each copy sent on it,
    and losing a copy with `loss_good` or `loss_bad` as the state it is in."""

    p_enter: float
    p_leave: float
    loss_good: float = 0.0
    loss_bad: float = 1.0

    def __post_init__(self) -> None:
        for name in ("p_enter", "loss_good", "loss_bad"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} must be in [0, 1]")
        if not 0 < self.p_leave <= 1:
            raise ValueError("p_leave must be in (0, 1]: a burst must end")

    @classmethod
    def with_mean(cls, mean_loss: float, burst_copies: float) -> BurstLoss:
        """Bursts that lose everything, `burst_copies` long on average, at `mean_loss`."""
        if not 0 <= mean_loss < 1 or not burst_copies >= 1:
            raise ValueError("mean loss must be in [0, 1) and bursts at least one copy long")
        p_leave = 1.0 / burst_copies
        return cls(p_enter=p_leave * mean_loss / (1.0 - mean_loss), p_leave=p_leave)

    @property
    def mean_loss(self) -> float:
        """The long-run share of copies lost."""
        bad = self.p_enter / (self.p_enter + self.p_leave)
        return bad * self.loss_bad + (1.0 - bad) * self.loss_good


@dataclass(frozen=True)
class Partition:
    """`drone` can reach nobody, and nobody it, from `start_s` until `end_s`."""

    drone: DroneId
    start_s: float
    end_s: float

    def cuts(self, a: DroneId, b: DroneId, now: float) -> bool:
        return self.start_s <= now < self.end_s and self.drone in (a, b)


@dataclass(frozen=True)
class LinkModel:
    """Latency in seconds (uniform between the bounds) and how copies are lost: at an
    independent rate (`loss`, or per directed link in `per_link`), in bursts (`burst`,
    replacing the independent rate), and by partitions."""

    latency_min_s: float = 0.005
    latency_max_s: float = 0.050
    loss: float = 0.0
    burst: BurstLoss | None = None
    per_link: tuple[tuple[DroneId, DroneId, float], ...] = ()  # (sender, recipient, loss)
    partitions: tuple[Partition, ...] = ()

    def __post_init__(self) -> None:
        if not 0 <= self.latency_min_s <= self.latency_max_s:
            raise ValueError("latency bounds must satisfy 0 <= min <= max")
        if not 0 <= self.loss < 1:
            raise ValueError("loss must be in [0, 1)")
        if any(not 0 <= rate < 1 for _, _, rate in self.per_link):
            raise ValueError("a link's loss must be in [0, 1)")
        if self.burst is not None and (self.loss or self.per_link):
            raise ValueError("burst loss replaces the independent rates: give one or the other")
        if any(not p.start_s <= p.end_s for p in self.partitions):
            raise ValueError("a partition must end after it starts")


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
        self._link_loss = {(a, b): rate for a, b, rate in link.per_link}
        self._bad: set[tuple[DroneId, DroneId]] = set()  # directed links in a burst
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
        draws = self.rng.random(len(recipients))
        # Burst loss also draws, per copy, whether its link changes state.
        moves = self.rng.random(len(recipients)) if self.link.burst else draws
        for recipient, delay, draw, move in zip(recipients, delays, draws, moves, strict=True):
            self.sent += 1
            if self._loses(sender, recipient, float(draw), float(move), now):
                self.lost += 1
                continue
            self._seq += 1
            heapq.heappush(
                self._queue, Delivery(now + float(delay), self._seq, recipient, key, payload)
            )

    def _loses(
        self, sender: DroneId, recipient: DroneId, draw: float, move: float, now: float
    ) -> bool:
        """Whether the copy on this directed link is lost; `draw` and `move` are
        uniform in [0, 1): the loss, and a burst channel's change of state."""
        link = self.link
        if any(p.cuts(sender, recipient, now) for p in link.partitions):
            return True
        if link.burst is None:
            return draw < self._link_loss.get((sender, recipient), link.loss)
        pair, burst = (sender, recipient), link.burst
        bad = pair in self._bad
        # The state moves first, then the copy is lost at the new state's rate.
        if bad and move < burst.p_leave:
            self._bad.discard(pair)
            bad = False
        elif not bad and move < burst.p_enter:
            self._bad.add(pair)
            bad = True
        return draw < (burst.loss_bad if bad else burst.loss_good)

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


__all__ = ["BurstLoss", "Delivery", "LinkModel", "MemoryEndpoint", "MemoryNetwork", "Partition"]
