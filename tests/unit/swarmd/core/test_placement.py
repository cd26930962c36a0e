"""`swarmd.core.placement`: where a message belongs for a drone's step and attempt."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmd.core.messages import (
    Abstain,
    Commit,
    Decide,
    DroneId,
    Evidence,
    Header,
    Message,
    Reveal,
    Withdraw,
)
from swarmd.core.placement import Placement, placement
from swarmd.core.reasons import Reason

NOW, LATER, LEFT = Placement.NOW, Placement.LATER, Placement.LEFT
STALE, FUTURE = Reason.STALE_STEP, Reason.FUTURE_STEP
KINDS = ("commit", "reveal", "withdraw", "decide", "abstain", "evidence")


def message(kind: str, step: int, attempt: int) -> Message:
    h = Header("m", step, attempt, DroneId(1))
    messages: dict[str, Message] = {
        "commit": Commit(h, b"\x00" * 32),
        "reveal": Reveal(h, (0.0, 0.0), b""),
        "withdraw": Withdraw(h, "no_fix"),
        "decide": Decide(h, (0.0, 0.0), (), (), b""),
        "abstain": Abstain(h, "no_quorum"),
        "evidence": Evidence(h, DroneId(2), (b"e",)),
    }
    return messages[kind]


# The drone is at step 5, attempt 1 throughout.
CASES = [
    # kind, message step, message attempt, holds our decision for step 4, expected
    ("commit", 5, 1, True, NOW),
    ("reveal", 5, 1, True, NOW),
    ("withdraw", 5, 1, False, NOW),
    ("abstain", 5, 1, False, NOW),
    ("commit", 5, 0, True, STALE),  # an attempt we have finished
    ("reveal", 5, 0, True, STALE),
    ("abstain", 5, 0, True, STALE),
    ("decide", 5, 0, True, NOW),  # a decision counts for the step, whatever its attempt
    ("evidence", 5, 0, True, NOW),  # evidence is timeless within the step
    ("decide", 5, 7, True, NOW),
    ("commit", 5, 2, True, LATER),  # a later attempt of this step
    ("withdraw", 5, 3, True, LATER),
    ("commit", 6, 0, True, LATER),  # the next step, any attempt
    ("decide", 6, 4, True, LATER),
    ("evidence", 6, 0, True, LATER),
    ("commit", 7, 0, True, FUTURE),  # two steps ahead: no honest peer is
    ("decide", 9, 0, True, FUTURE),
    ("decide", 4, 0, False, LEFT),  # the step just left: checked for what it saw
    ("decide", 4, 3, True, LEFT),
    ("abstain", 4, 2, True, LEFT),  # a peer asks for the decision we hold
    ("abstain", 4, 2, False, STALE),  # ... which we do not hold: we adopted step 4
    ("commit", 4, 1, True, STALE),
    ("reveal", 4, 5, True, STALE),
    ("evidence", 4, 0, True, STALE),
    ("decide", 3, 0, True, STALE),
    ("abstain", 3, 0, True, STALE),
]


@pytest.mark.parametrize(("kind", "step", "attempt", "holds", "expected"), CASES)
def test_each_case_places_as_documented(
    kind: str, step: int, attempt: int, holds: bool, expected: Placement | Reason
) -> None:
    assert placement(message(kind, step, attempt), 5, 1, holds) is expected


@given(
    kind=st.sampled_from(KINDS),
    step=st.integers(0, 8),
    attempt=st.integers(0, 4),
    holds=st.booleans(),
)
def test_a_message_is_for_now_once_the_drone_is_at_its_step_and_attempt(
    kind: str, step: int, attempt: int, holds: bool
) -> None:
    assert placement(message(kind, step, attempt), step, attempt, holds) is NOW


@given(
    kind=st.sampled_from(KINDS),
    step=st.integers(0, 8),
    attempt=st.integers(0, 4),
    ours=st.tuples(st.integers(0, 8), st.integers(0, 4)),
    holds=st.booleans(),
)
def test_what_is_held_for_later_is_ahead_and_what_is_stale_is_behind(
    kind: str, step: int, attempt: int, ours: tuple[int, int], holds: bool
) -> None:
    where = placement(message(kind, step, attempt), *ours, holds)
    if where is LATER:
        assert (step, attempt) > ours and step <= ours[0] + 1
    elif where is STALE:
        assert (step, attempt) < ours
    elif where is FUTURE:
        assert step >= ours[0] + 2
    elif where is LEFT:
        assert step == ours[0] - 1 and kind in ("decide", "abstain")
    else:
        assert where is NOW and step == ours[0]
