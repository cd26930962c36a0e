"""Where a peer's message belongs, judged by its step and attempt against ours.

`placement` is a pure function of the message and three facts about the drone, so the
node and the drone shell (which holds LATER messages until the node gets there) apply
exactly the same rule:

  NOW     for the step and attempt we are in: hand it to the node now. So is every
          Decide and Evidence of our step, whatever its attempt: a decision counts
          for the step, and evidence is timeless.
  LATER   for the next step, or a later attempt of this one: hold it, and place it
          again once the node has moved on.
  LEFT    for the step just left: a Decide (too late to follow, not to check what
          it saw for equivocation), an Abstain (a peer asks for the decision we
          hold for that step; only while we hold one) or an Ask (a peer lost our
          Reveal or Decide of that step, and asks for it again).
  Reason  drop it, counted by this reason: STALE_STEP (a step or attempt we have
          finished) or FUTURE_STEP (two or more steps ahead: no honest peer is).

Sender checks (ourselves, excluded drones) and duplicates are the node's business,
not this function's.
"""

from __future__ import annotations

import enum

from swarmd.core.messages import Abstain, Ask, Decide, Evidence, Message
from swarmd.core.reasons import Reason


class Placement(enum.Enum):
    """Where a message goes that is not dropped (see the module docstring)."""

    NOW = "now"
    LATER = "later"
    LEFT = "left"


def placement(
    message: Message, step: int, attempt: int, holds_left_decision: bool
) -> Placement | Reason:
    """Where `message` belongs for a drone at `step` and `attempt`.

    `holds_left_decision`: whether the drone holds its own decision for step - 1 (it
    did not adopt that step), so that a peer's Abstain for it can be answered.
    Returns a `Placement`, or the `Reason` to drop the message for."""
    h = message.header
    if isinstance(message, Decide | Evidence) and h.step == step:
        return Placement.NOW
    if isinstance(message, Decide | Ask) and h.step == step - 1:
        return Placement.LEFT
    if isinstance(message, Abstain) and h.step == step - 1:
        return Placement.LEFT if holds_left_decision else Reason.STALE_STEP
    if h.step < step or (h.step == step and h.attempt < attempt):
        return Reason.STALE_STEP
    if h.step > step + 1:
        return Reason.FUTURE_STEP
    if h.step == step + 1 or h.attempt > attempt:
        return Placement.LATER
    return Placement.NOW
