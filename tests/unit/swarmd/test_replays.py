"""Replays against honest resends and honest late traffic (`swarmd.replays`)."""

from __future__ import annotations

import pytest

from swarmd.replays import KEEP_STEPS, PER_SENDER_STEP, Copies

COMMIT, DECIDE = "commit", "decide"


def test_a_first_copy_is_never_a_replay_even_late() -> None:
    copies = Copies()
    assert not copies.is_replay(b"env", COMMIT, current_step=5)  # never taken in: stale


def test_a_second_copy_of_a_commit_is_a_replay() -> None:
    copies = Copies()
    copies.forget_before(3)  # the drone is at step 3
    copies.note(b"env", step=3, sender=1)
    assert copies.is_replay(b"env", COMMIT, current_step=3)
    assert not copies.is_replay(b"other", COMMIT, current_step=3)


@pytest.mark.parametrize("phase", [DECIDE, "reveal"])
def test_copies_of_what_honest_drones_resend_are_duplicates_while_recent(phase: str) -> None:
    copies = Copies()
    copies.forget_before(3)  # the drone is at step 3
    copies.note(b"env", step=3, sender=1)
    # Answers to abstainers and to asks: byte-identical, as often as peers ask.
    assert not any(copies.is_replay(b"env", phase, current_step=s) for s in (3, 3, 4, 4))
    assert copies.is_replay(b"env", phase, current_step=5)  # nobody resends that old


@pytest.mark.parametrize("phase", ["withdraw", "abstain"])
def test_what_an_honest_drone_sends_once_is_a_replay_the_second_time(phase: str) -> None:
    copies = Copies()
    copies.forget_before(3)  # the drone is at step 3
    copies.note(b"env", step=3, sender=1)
    assert copies.is_replay(b"env", phase, current_step=3)


def test_any_copy_older_than_the_step_just_left_is_a_replay() -> None:
    copies = Copies()
    copies.forget_before(3)
    copies.note(b"decide", step=3, sender=1)
    assert copies.is_replay(b"decide", DECIDE, current_step=5)


def test_notes_are_bounded_per_sender_and_step_and_forgotten_with_old_steps() -> None:
    copies = Copies()
    for far in range(2, 1000):  # an insider's far-future steps open no notes
        copies.note(b"far", step=far, sender=1)
    assert len(copies) == 0
    for i in range(PER_SENDER_STEP + 10):
        copies.note(i.to_bytes(4), step=0, sender=1)
    copies.note(b"another sender", step=0, sender=2)
    assert len(copies) == PER_SENDER_STEP + 1
    copies.forget_before(KEEP_STEPS)  # step 0 is still kept
    assert len(copies) == PER_SENDER_STEP + 1
    copies.forget_before(KEEP_STEPS + 1)
    copies.note(b"later", step=KEEP_STEPS + 1, sender=1)
    assert len(copies) == 1
    assert not copies.is_replay((0).to_bytes(4), COMMIT, current_step=KEEP_STEPS + 1)
