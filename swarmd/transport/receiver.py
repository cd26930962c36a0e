"""Reader threads between a transport's bounded channels and the daemon's one loop.

Theory of operation
-------------------
Zenoh's runtime threads (one, in a drone: `session_config.ONE_THREAD_RUNTIME`) must never
wait for Python. A Python callback on them takes the GIL for every sample; under a
flood the daemon's loop holds it most of the time, and the one runtime thread, which
also sends the link's keep-alives, queues behind it until the router's lease (1 s)
expires and the drone is taken for dead. So subscribers use Zenoh's bounded ring
channel instead (it drops its oldest sample when full, in Rust, without the GIL), and
one Python thread per subscriber here blocks in `recv` (which releases the GIL),
screens each sample (`swarmd.screen`: key, size, our MAC tag) and queues what passes
in the bounded per-source inbox (`swarmd.transport.inbox`), then wakes the loop.

What the screen refuses is counted by reason in `outsiders`. A reader that fails is
our bug: the next `drain` raises it, rather than leaving a deaf drone behind.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable

from swarmd.core.reasons import Reason
from swarmd.screen import Screen
from swarmd.transport.inbox import PER_SOURCE_BYTES, PER_SOURCE_FRAMES, Inbox, Sample

ANY = "any"  # the one source of an unscreened receiver (tests and benchmarks)
MAX_SAMPLE_BYTES = 16 * 1024  # what a drone's link delivers at most (session_config.RX_LIMIT_BYTES)


class ReaderFailedError(RuntimeError):
    """A reader thread raised: our bug, re-raised in the loop's thread."""


class Receiver:
    """Screen, inbox and wake-up for one bus (see the module docstring).

    With no `screen` every sample goes to one source holding `queue_limit` samples
    (drop-oldest), as an unscreened bus of tests and benchmarks wants."""

    def __init__(self, screen: Screen | None, queue_limit: int) -> None:
        self.screen = screen
        if screen is None:
            self.inbox = Inbox(queue_limit, queue_limit * MAX_SAMPLE_BYTES)
        else:
            self.inbox = Inbox(PER_SOURCE_FRAMES, PER_SOURCE_BYTES)
        self.outsiders: Counter[Reason] = Counter()  # refused by the screen
        self.ready = threading.Event()
        self.quiet: tuple[str, ...] = ()  # key prefixes queued without waking the loop
        self._count_lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self._failure: BaseException | None = None

    def offer(self, key: str, payload: bytes) -> None:
        """Screen one sample; queue it and wake the loop if it passes."""
        self.offer_all([(key, payload)])

    def offer_all(self, samples: list[Sample]) -> None:
        """Screen samples; queue those that pass and wake the loop for them."""
        screen, wake = self.screen, False
        refused: dict[Reason, int] = {}
        for key, payload in samples:
            verdict = ANY if screen is None else screen.screen(key, payload)
            if type(verdict) is Reason:
                refused[verdict] = refused.get(verdict, 0) + 1
                continue
            self.inbox.put(verdict, key, payload)
            wake = wake or not key.startswith(self.quiet)
        if refused:
            with self._count_lock:  # several readers count
                self.outsiders.update(refused)
        if wake:
            self.ready.set()

    def start(self, recv: Callable[[], list[Sample]], closed: type[BaseException]) -> None:
        """A reader thread that offers every batch `recv()` returns until it raises
        `closed` (the channel is gone: the subscriber was undeclared)."""
        thread = threading.Thread(target=self._read, args=(recv, closed), daemon=True)
        self._threads.append(thread)
        thread.start()

    def drain(self) -> list[Sample]:
        """Everything queued, oldest first. ReaderFailedError if a reader died."""
        if self._failure is not None:
            failure = self._failure
            raise ReaderFailedError(f"a reader thread failed: {failure!r}") from failure
        return self.inbox.drain()

    def join(self, timeout_s: float) -> None:
        """Wait (at most `timeout_s` in all) for the readers to end once their
        channels are closed."""
        for thread in self._threads:
            thread.join(timeout_s)

    def refused(self) -> Counter[Reason]:
        """A copy of what the screen refused so far, by reason."""
        with self._count_lock:
            return self.outsiders.copy()

    def dropped(self) -> Counter[str]:
        """A copy of what the inbox dropped for want of room so far, by source."""
        return self.inbox.dropped_copy()

    def _read(self, recv: Callable[[], list[Sample]], closed: type[BaseException]) -> None:
        while True:
            try:
                samples = recv()
            except closed:
                return
            try:
                self.offer_all(samples)
            except BaseException as err:  # our bug: the loop raises it (with its traceback)
                self._failure = err
                self.ready.set()
                return


__all__ = ["ANY", "MAX_SAMPLE_BYTES", "ReaderFailedError", "Receiver"]
