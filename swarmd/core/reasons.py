"""Why input was refused: one stable string per cause, for every layer that counts.

The codec (`swarmd.codec`), the drone shell (`swarmd.intake`, `swarmd.daemon`), the
round (`swarmd.core.round`) and the node (`swarmd.core.node`) all count refusals
in one `Counter[Reason]` per drone. A `StrEnum`, so a reason counts, logs and
compares as its string: the values appear in event logs, summaries and docs
(docs/protocol.md, docs/running.md) and must not change.

Outsiders are counted apart (`swarmd.screen`, docs/security.md §4): the same reasons,
in a second counter, for what was refused before its sender was authenticated.
"""

from __future__ import annotations

import enum


class Reason(enum.StrEnum):
    """Why a frame or a message was refused (`PeerMisbehaved.reason`, `Rejected.reason`)."""

    # ---- the codec: bytes that do not decode, verify or fit the schema ------------------
    OVERSIZED = "oversized"  # longer than the cap for its kind
    MALFORMED = "malformed"  # not msgpack within the limits, or not an 8-item envelope
    BAD_VERSION = "bad_version"  # first item is not the integer VERSION
    WRONG_MISSION = "wrong_mission"
    UNKNOWN_PHASE = "unknown_phase"
    UNKNOWN_SENDER = "unknown_sender"  # sender id outside the manifest roster
    NON_CANONICAL = "non_canonical"  # valid msgpack, but not the bytes `encode` writes
    BAD_SIGNATURE = "bad_signature"
    BAD_MAC = "bad_mac"  # a frame whose tag for us is not the claimed sender's
    WRONG_TYPE = "wrong_type"  # e.g. a bool or float where an int belongs
    BAD_KEYS = "bad_keys"  # body keys missing, unknown, extra or out of order
    WRONG_DIMENSION = "wrong_dimension"
    NON_FINITE = "non_finite"
    BAD_FIELD = "bad_field"  # right type, bad value: length, range, duplicate, roster
    EVIDENCE_INVALID = "evidence_invalid"  # an enclosed envelope does not decode and verify
    EVIDENCE_NOT_ACCUSED = "evidence_not_accused"  # an enclosed sender is not the accused
    EVIDENCE_NESTED = "evidence_nested"  # an enclosed envelope is itself Evidence
    EVIDENCE_NOT_CONFLICT = "evidence_not_conflict"  # not one slot, or the same envelope

    # ---- the shell: frames refused before or around the core ---------------------------
    BAD_RF = "bad_rf"  # an RF-environment sample that does not decode
    BUFFER_FULL = "buffer_full"  # an early arrival with no room left to hold it
    QUEUE_FULL = "queue_full"  # a sample its sender's receive queue had no room for (oldest goes)
    REPLAY = "replay"  # an authenticated frame again, beyond what an honest sender resends
    TEST_DROPPED = "test_dropped"  # lost on purpose by the intake (a test aid, off by default)

    # ---- placement (swarmd.core.placement): the message's step and attempt --------------
    STALE_STEP = "stale_step"  # for a step (or attempt) this drone has finished
    FUTURE_STEP = "future_step"  # more than one step ahead of this drone

    # ---- the node: who sent it, and whether it is new ------------------------------------
    EXCLUDED_SENDER = "excluded_sender"  # from a drone this drone has excluded
    DUPLICATE = "duplicate"  # the same message again

    # ---- the round: commit-reveal bookkeeping -------------------------------------------
    LATE_COMMIT = "late_commit"  # a commitment after the commit set froze
    UNCOMMITTED_REVEAL = "uncommitted_reveal"  # a reveal with no frozen commitment
    REVEAL_MISMATCH = "reveal_mismatch"  # a reveal that does not open its commitment
    LATE_REVEAL = "late_reveal"  # plain broadcast: a reveal after the round froze
