"""The daemon's receive queue: one bounded FIFO per source, drained in arrival order.

Pure code (a lock, no I/O). The Zenoh bus's reader threads `put` each sample that
passed the screen (`swarmd.screen`) under the source it names: a roster member, the
RF environment, or a hook's other keys. The daemon's loop `drain`s them all at once.

Each source's queue holds at most `frames` samples and `bytes_` payload bytes. When
one more does not fit, that source's oldest sample goes (drop-oldest) and is counted
against the source: a sender that floods its own queue loses its own old samples,
never another sender's. Sources are bounded by the screen (roster + 2), so the whole
inbox holds at most (roster + 2) × `bytes_` payload bytes (docs/security.md §4).
"""

from __future__ import annotations

import itertools
import threading
from collections import Counter, deque

Sample = tuple[str, bytes]
PER_SOURCE_FRAMES = 64  # an honest drone sends a handful per phase; the loop drains each turn
PER_SOURCE_BYTES = 64 * 1024  # six of the largest frames (an Evidence for 256 drones)


class Inbox:
    """Bounded per-source FIFOs (see the module docstring). Safe across threads."""

    def __init__(self, frames: int = PER_SOURCE_FRAMES, bytes_: int = PER_SOURCE_BYTES) -> None:
        if frames < 1 or bytes_ < 1:
            raise ValueError(f"an inbox needs room for a sample, not {frames}, {bytes_}")
        self.frames, self.bytes_ = frames, bytes_
        self.dropped: Counter[str] = Counter()  # samples dropped (oldest first), by source
        self._queues: dict[str, deque[tuple[int, str, bytes]]] = {}
        self._sizes: Counter[str] = Counter()
        self._seq = itertools.count()
        self._lock = threading.Lock()

    def put(self, source: str, key: str, payload: bytes) -> None:
        """Queue one sample under `source`, dropping that source's oldest to make room.
        A sample larger than `bytes_` on its own is dropped (and counted) at once."""
        with self._lock:
            if len(payload) > self.bytes_:
                self.dropped[source] += 1
                return
            queue = self._queues.setdefault(source, deque())
            queue.append((next(self._seq), key, payload))
            self._sizes[source] += len(payload)
            while len(queue) > self.frames or self._sizes[source] > self.bytes_:
                _, _, old = queue.popleft()
                self._sizes[source] -= len(old)
                self.dropped[source] += 1

    def drain(self) -> list[Sample]:
        """Every queued sample, oldest first across all sources; the inbox is then empty."""
        with self._lock:
            queued = [item for queue in self._queues.values() for item in queue]
            self._queues.clear()
            self._sizes.clear()
        queued.sort()  # by arrival number: each source's run is already in order
        return [(key, payload) for _, key, payload in queued]

    def peek(self) -> list[Sample]:
        """What `drain` would return now, leaving it queued (for tests)."""
        with self._lock:
            queued = sorted(item for queue in self._queues.values() for item in queue)
        return [(key, payload) for _, key, payload in queued]

    def __len__(self) -> int:
        with self._lock:
            return sum(len(q) for q in self._queues.values())

    def dropped_copy(self) -> Counter[str]:
        """A copy of `dropped`, taken under the lock (other threads may be adding)."""
        with self._lock:
            return self.dropped.copy()


__all__ = ["PER_SOURCE_BYTES", "PER_SOURCE_FRAMES", "Inbox", "Sample"]
