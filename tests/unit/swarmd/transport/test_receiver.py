"""The receiver between a transport's channels and the loop, with a fake channel."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from swarmd.core.reasons import Reason
from swarmd.transport.inbox import PER_SOURCE_FRAMES
from swarmd.transport.receiver import ANY, ReaderFailedError, Receiver
from tests.unit.swarmd.test_intake import commit, sample
from tests.unit.swarmd.test_screen import make_screen


class ClosedError(Exception):
    """The fake channel's end."""


def channel(samples: list[tuple[str, bytes]]) -> Callable[[], list[tuple[str, bytes]]]:
    batches = iter([samples[:1], samples[1:]])  # as a reader takes them: one, then the rest

    def recv() -> list[tuple[str, bytes]]:
        try:
            return next(batches)
        except StopIteration:
            raise ClosedError from None

    return recv


def test_a_reader_queues_what_the_screen_passes_and_counts_the_rest() -> None:
    receiver = Receiver(make_screen(), queue_limit=10)
    good = sample(commit(1))
    forged = (good[0], good[1][:-41] + bytes(41))
    receiver.start(channel([forged, good, forged]), ClosedError)
    receiver.join(30.0)
    assert receiver.drain() == [good]
    assert receiver.refused() == {Reason.BAD_MAC: 2} and receiver.ready.is_set()


def test_a_flood_of_one_senders_frames_is_bounded_by_its_queue() -> None:
    receiver = Receiver(make_screen(), queue_limit=10)
    good = sample(commit(1))
    for _ in range(PER_SOURCE_FRAMES + 5):
        receiver.offer(*good)
    assert len(receiver.drain()) == PER_SOURCE_FRAMES
    assert receiver.dropped() == {"1": 5}


def test_without_a_screen_everything_shares_one_bounded_queue() -> None:
    receiver = Receiver(None, queue_limit=3)
    for i in range(5):
        receiver.offer(f"k/{i}", b"x")
    assert [k for k, _ in receiver.drain()] == ["k/2", "k/3", "k/4"]
    assert receiver.dropped() == {ANY: 2}


def test_quiet_keys_are_queued_without_waking_the_loop() -> None:
    receiver = Receiver(None, queue_limit=3)
    receiver.quiet = ("k/",)
    receiver.offer("k/1", b"x")
    assert not receiver.ready.is_set() and receiver.drain() == [("k/1", b"x")]


def test_a_reader_that_fails_makes_the_next_drain_raise() -> None:
    receiver = Receiver(None, queue_limit=3)

    def broken() -> list[tuple[str, bytes]]:
        return [(1, b"x")]  # type: ignore[list-item]  # a key that is no str: our bug

    receiver.start(broken, ClosedError)
    receiver.join(30.0)
    with pytest.raises(ReaderFailedError):
        receiver.drain()
