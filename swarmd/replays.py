"""Replays told apart from honest resends and honest late traffic.

Pure code. The intake (`swarmd.intake`) notes the envelope of every authenticated
message it hands to the core (or holds for it), and checks each frame it drains
against those notes before decoding it.

Definition. A frame is a **replay** when its envelope is byte-identical to one this
drone already took in, and either
  - the copy is for a step older than the one just left: no honest drone sends
    anything that old again, or
  - it is a COMMIT, WITHDRAW or ABSTAIN: an honest drone sends each of those once
    (commitments are vouched for, never resent: `swarmd.core.recovery`).
An honest drone does send its REVEAL and DECIDE again, byte-identical: to a peer that
abstained (`swarmd.core.decision.OwnDecision.answer`) or asked for it
(`swarmd.core.recovery`). A copy of one of those for the current step or the one just
left is therefore not told apart from a resend: it goes on to the core, which counts it
`duplicate`. A frame for a step already left that this drone never took in is honest
late traffic (a peer's DECIDE after we moved on): `stale_step`, never `replay`.

Replays are cheap to drop: a BLAKE2b digest and a dict look-up, before msgpack. Anyone
can replay a frame (no key is needed), so replays are counted with the outsiders
(docs/security.md §4). The notes cover the current step and the KEEP_STEPS before it,
at most PER_SENDER_STEP envelopes per sender and step (an insider can sign any number
of Evidence): a copy older than that, or past the cap, goes on undetected and is
counted by the core (`stale_step` or `duplicate`), as before.
"""

from __future__ import annotations

import hashlib
from collections import Counter

from swarmd.core.messages import MessageKind
from swarmd.transport import keys

KEEP_STEPS = 4  # steps before the current one whose envelopes are remembered
PER_SENDER_STEP = 64  # envelopes remembered per sender and step
DIGEST_BYTES = 16
SENT_ONCE = frozenset(
    keys.phase_segment(k) for k in (MessageKind.COMMIT, MessageKind.WITHDRAW, MessageKind.ABSTAIN)
)


class Copies:
    """The envelopes taken in lately, and how often each came again."""

    def __init__(self) -> None:
        self._current = 0  # the drone's step, as `forget_before` was last told
        self._seen: dict[bytes, list[int]] = {}  # digest -> [step, times received]
        self._by_step: dict[int, list[bytes]] = {}
        self._per_sender: Counter[tuple[int, int]] = Counter()  # (step, sender) -> notes

    def note(self, envelope: bytes, step: int, sender: int) -> None:
        """Remember an authenticated envelope of `sender` for `step` (taken in once).
        Only a step near ours (the one left to the next): an insider's messages for far
        steps, which the core drops anyway, must not open a note per step."""
        if not self._current - 1 <= step <= self._current + 1:
            return
        digest = _digest(envelope)
        if digest in self._seen or self._per_sender[step, sender] >= PER_SENDER_STEP:
            return
        self._per_sender[step, sender] += 1
        self._seen[digest] = [step, 1]
        self._by_step.setdefault(step, []).append(digest)

    def is_replay(self, envelope: bytes, phase: str, current_step: int) -> bool:
        """Whether a frame with this envelope, on a key of `phase`, is a replay for a
        drone at `current_step` (see the module docstring); counts the copy."""
        entry = self._seen.get(_digest(envelope))
        if entry is None:
            return False
        entry[1] += 1
        return entry[0] < current_step - 1 or phase in SENT_ONCE

    def forget_before(self, step: int) -> None:
        """The drone is at `step`: drop the notes of steps before `step` - KEEP_STEPS."""
        self._current = step
        for old in [s for s in self._by_step if s < step - KEEP_STEPS]:
            for digest in self._by_step.pop(old):
                del self._seen[digest]
            for slot in [k for k in self._per_sender if k[0] == old]:
                del self._per_sender[slot]

    def __len__(self) -> int:
        return len(self._seen)


def _digest(envelope: bytes) -> bytes:
    return hashlib.blake2b(envelope, digest_size=DIGEST_BYTES).digest()


__all__ = ["KEEP_STEPS", "PER_SENDER_STEP", "Copies"]
