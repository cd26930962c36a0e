"""The daemon's receive queue: bounded per source, drop-oldest, arrival order."""

from __future__ import annotations

import pytest

from swarmd.transport.inbox import Inbox


def test_drain_gives_every_source_in_arrival_order_and_empties() -> None:
    inbox = Inbox(frames=4, bytes_=100)
    inbox.put("1", "a", b"1")
    inbox.put("2", "b", b"2")
    inbox.put("1", "c", b"3")
    assert inbox.drain() == [("a", b"1"), ("b", b"2"), ("c", b"3")]
    assert inbox.drain() == [] and len(inbox) == 0


def test_a_full_source_drops_its_own_oldest_and_no_one_elses() -> None:
    inbox = Inbox(frames=3, bytes_=1000)
    inbox.put("2", "honest", b"h")
    for i in range(10):
        inbox.put("1", f"flood-{i}", b"f")
    assert inbox.dropped == {"1": 7}
    assert inbox.drain() == [("honest", b"h")] + [(f"flood-{i}", b"f") for i in (7, 8, 9)]


def test_the_byte_bound_holds_too() -> None:
    inbox = Inbox(frames=100, bytes_=10)
    for i in range(4):
        inbox.put("1", str(i), b"xxxx")
    assert [k for k, _ in inbox.peek()] == ["2", "3"]  # 8 bytes; a third would be 12
    inbox.put("1", "huge", bytes(11))  # larger than the bound on its own: dropped at once
    assert inbox.dropped_copy() == {"1": 3} and len(inbox) == 2


def test_an_inbox_needs_room() -> None:
    with pytest.raises(ValueError, match="room"):
        Inbox(frames=0)
