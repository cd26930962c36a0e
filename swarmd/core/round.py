"""Bookkeeping for one attempt at one step: commitments, reveals, withdrawals.

A `Round` only records and checks; the node decides when phases change. Every
refusal is returned as a `Reason`, which the node counts.
"""

from __future__ import annotations

import itertools
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from swarmd.core.geometry import FloatArray
from swarmd.core.messages import (
    SEEN_ENTRY_BYTES,
    DroneId,
    Header,
    Reveal,
    commitment_digest,
    envelope_digest,
    seen_entry,
    seen_pairs,
)
from swarmd.core.reasons import Reason


@dataclass
class Round:
    step: int
    attempt: int
    started_at: float  # when this drone began collecting (COMMIT, or REVEAL in plain mode)
    reporting: bool = False  # False: this drone withdrew and only listens
    own_pos: tuple[float, ...] | None = None
    own_nonce: bytes = b""
    revealed: bool = False  # our own reveal is out
    commits: dict[DroneId, bytes] = field(default_factory=dict)
    frozen_at: float | None = None
    reveals: dict[DroneId, tuple[tuple[float, ...], bytes]] = field(default_factory=dict)
    withdrawn: set[DroneId] = field(default_factory=set)
    abstained: set[DroneId] = field(default_factory=set)  # peers that found no decision
    notices_sent: set[DroneId] = field(default_factory=set)
    # envelope_digest of each reveal envelope, computed once (Decide.seen is checked
    # against it for every decision, so at n = 100 it would be 10^4 hashes a step).
    reveal_digests: dict[DroneId, bytes] = field(default_factory=dict)
    # (how many reveals it covers, our packed `Decide.seen` of every reveal but our
    # own): reveals only grow within a round, so the count says whether it is current.
    _reference: tuple[int, bytes] = (0, b"")
    # Reveals that overtook their own commitment on the network, until it arrives.
    early: dict[DroneId, tuple[Reveal, bytes]] = field(default_factory=dict)
    own_reveal: Reveal | None = None  # ours as published, for a byte-identical resend
    # Recovery (swarmd.core.recovery). What each revealer says it froze: (bitmap,
    # digest); how many of them list each drone outside our own commit set; reveals
    # whose commitment we lost, until enough revealers vouch for it; and the
    # commitments so recovered (kept apart: our own `frozen_digest` covers only what
    # we froze ourselves).
    vouchers: dict[DroneId, tuple[bytes, bytes]] = field(default_factory=dict)
    listed: Counter[DroneId] = field(default_factory=Counter)
    # (reveal, envelope, the commitment it claims to open), the last hashed once.
    unvouched: dict[DroneId, tuple[Reveal, bytes, bytes]] = field(default_factory=dict)
    vouched: dict[DroneId, bytes] = field(default_factory=dict)
    # Each voucher's checked digest: the drones it vouches for (() if it matched nothing),
    # once every commitment it lists is known (checked once: none of them changes).
    verdicts: dict[DroneId, tuple[DroneId, ...]] = field(default_factory=dict)
    frozen_bitmap: bytes | None = None  # `id_bitmap(commits)`, once frozen
    asks_sent: Counter[str] = field(default_factory=Counter)  # asks due so far, by phase
    news_at: float | None = None  # when a peer's message of this attempt last came in
    asked_at: float | None = None  # when our last ask fell due

    @property
    def frozen(self) -> bool:
        return self.frozen_at is not None

    def add_commit(self, sender: DroneId, digest: bytes) -> Reason | None:
        if self.frozen:
            return Reason.LATE_COMMIT
        self.commits[sender] = digest
        return None

    def add_reveal(self, reveal: Reveal, envelope: bytes, commit_reveal: bool) -> Reason | None:
        sender = reveal.header.sender
        if commit_reveal:
            digest = self.commits.get(sender) or self.vouched.get(sender)
            if digest is None:
                return Reason.UNCOMMITTED_REVEAL
            if commitment_digest(reveal.header, reveal.pos_enu_m, reveal.nonce) != digest:
                return Reason.REVEAL_MISMATCH
        elif self.frozen:
            return Reason.LATE_REVEAL
        self.reveals[sender] = (reveal.pos_enu_m, envelope)
        return None

    def reveal_digest(self, sender: DroneId) -> bytes | None:
        """The digest of `sender`'s accepted reveal envelope (None: no reveal)."""
        digest = self.reveal_digests.get(sender)
        if digest is None and sender in self.reveals:
            digest = self.reveal_digests[sender] = envelope_digest(self.reveals[sender][1])
        return digest

    def seen_differently(self, seen: bytes, decider: DroneId, me: DroneId) -> list[DroneId]:
        """Drones other than `me` whose reveal the packed `seen` of `decider`'s decision
        lists with another digest than the one we hold.

        Usually the decider used exactly the reveals we hold: then its `seen`, less our
        own entry (whose digest only the shell knows), is our reference less the
        decider's entry, and one bytes comparison says so. Anything else is compared
        entry by entry."""
        if _without(seen, me) == _without(self._reference_seen(me), decider):
            return []
        ours = {d: self.reveal_digest(d) for d in self.reveals}
        return sorted(
            {d for d, digest in seen_pairs(seen) if d != me and d in ours and ours[d] != digest}
        )

    def _reference_seen(self, me: DroneId) -> bytes:
        if self._reference[0] != len(self.reveals):
            others = sorted(d for d in self.reveals if d != me)
            packed = b"".join(seen_entry(d, self.reveal_digest(d) or b"") for d in others)
            self._reference = (len(self.reveals), packed)
        return self._reference[1]

    def freeze(self, now: float) -> None:
        if self.frozen_at is None:
            self.frozen_at = now

    def awaiting_commits(self, members: frozenset[DroneId]) -> bool:
        """Whether a live member has neither committed nor withdrawn."""
        return len(members.difference(self.withdrawn, self.commits)) > 0

    def awaiting_reveals(self, members: frozenset[DroneId], commit_reveal: bool) -> bool:
        """Whether a committed (in plain mode: live) member that has not withdrawn has
        not revealed yet. Asked after every message of the phase, so it stops at the
        first one it finds."""
        if not commit_reveal:
            return len(members.difference(self.withdrawn, self.reveals)) > 0
        if len(self.reveals) >= len(self.commits) + len(self.vouched) and not self.listed:
            return False  # every accepted reveal matches a commitment: none is missing
        reveals, withdrawn = self.reveals, self.withdrawn
        return any(
            d not in reveals and d in members and d not in withdrawn
            for d in itertools.chain(self.commits, self.vouched, self.listed)
        )

    def points(self, excluded: frozenset[DroneId]) -> tuple[list[DroneId], FloatArray]:
        """Reporters (sorted) and their positions, leaving out excluded drones."""
        ids = sorted(d for d in self.reveals if d not in excluded)
        dim = len(next(iter(self.reveals.values()))[0]) if self.reveals else 0
        pts = np.array([self.reveals[d][0] for d in ids], dtype=np.float64).reshape(len(ids), dim)
        return ids, pts


def _without(seen: bytes, drone: DroneId) -> bytes:
    """Packed `seen` without `drone`'s first entry (ids sit every SEEN_ENTRY_BYTES)."""
    at = seen[::SEEN_ENTRY_BYTES].find(bytes((drone,)))
    if at < 0:
        return seen
    start = at * SEEN_ENTRY_BYTES
    return seen[:start] + seen[start + SEEN_ENTRY_BYTES :]


def header(mission_id: str, step: int, attempt: int, sender: DroneId) -> Header:
    return Header(mission_id=mission_id, step=step, attempt=attempt, sender=sender)
