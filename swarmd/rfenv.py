"""A drone's view of the RF environment: which emitters may act on its vehicle.

The RF topic is open to anyone who reaches the bus (without TLS; with it, the router's
ACL lets only emitter certificates publish there, and this check still applies).
`RFEnvironment` stands between the topic and the vehicle. An RF message acts only if:

1. it decodes (`swarmd.vehicle.rf.decode`) and claims no more than MAX_RANGE_M and,
   for a spoofer, no faster drift than MAX_DRIFT_M_S;
2. it was sent within MAX_CLOCK_SKEW_S of our clock, and later than the last message
   we took from that emitter (a copy replayed later is refused);
3. its authorisation is signed by the mission authority our clue pins
   (`swarmd.rfauth`), is for this mission, this emitter id and kind, has not expired,
   and allows the range claimed;
4. the emitter's own signature, under the key the authorisation names, verifies.

Each refusal is counted by reason in `refused`. What acts is bounded and cheap:

- the table holds at most MAX_EMITTERS emitters (a new one beyond that is refused),
  so the vehicle, which checks every emitter it holds on each update, does a bounded
  amount of work whatever floods the topic;
- an emitter not heard for EMITTER_TTL_S (its authorisation's expiry, at the latest)
  is switched off: `expire` hands the vehicle an `on: false` copy. Its entry is kept
  a little longer, so that a replay of its last message is still known for one;
- signature checks are rationed (a token bucket per emitter, one for emitters not yet
  in the table): a flood of forgeries costs at most a few hundred checks a second and
  can starve only the id it copies, never make anything act.

Wall time (Unix seconds, `wall_clock`) throughout: the emitter stamps its messages
with its own, and the launcher dates the authorisation.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from swarmd.crypto import Verifier
from swarmd.rfauth import AuthorisationError, EmitterAuthorisation, open_authorisation
from swarmd.vehicle import rf

MAX_EMITTERS = 16
EMITTER_TTL_S = 3.0  # wall: emitters repeat every 0.25 s by default
MAX_CLOCK_SKEW_S = 10.0
CHECKS_PER_EMITTER_S = 8.0  # signature checks a second for one emitter id (32 x its rate)
CHECKS_FOR_NEW_S = 20.0  # for authorisations not in the table yet, all ids together
EXPIRY_PERIOD_S = 0.25  # how often `expire` looks at the table


@dataclass
class _Bucket:
    rate_s: float
    tokens: float
    at_s: float

    def take(self, now_s: float) -> bool:
        self.tokens = min(self.rate_s, self.tokens + (now_s - self.at_s) * self.rate_s)
        self.at_s = now_s
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True


@dataclass
class _Entry:
    auth_bytes: bytes
    auth: EmitterAuthorisation
    emitter: rf.Emitter
    last_sent_s: float
    heard_s: float
    checks: _Bucket


class RFRefused(Exception):  # noqa: N818 - a verdict, not our bug
    """Why one RF message may not act (its `reason` is what `refused` counts)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass
class RFEnvironment:
    """The emitters that act on one drone (module docstring)."""

    mission_id: str
    authority: Verifier
    wall_clock: Callable[[], float] = time.time
    max_emitters: int = MAX_EMITTERS
    refused: Counter[str] = field(default_factory=Counter)
    _table: dict[str, _Entry] = field(default_factory=dict)
    _new_checks: _Bucket | None = None
    _next_expiry_s: float = 0.0

    @classmethod
    def pinned(cls, mission_id: str, authority_key: str) -> RFEnvironment:
        """The environment of a drone whose clue pins `authority_key` (hex)."""
        return cls(mission_id, Verifier.from_hex(authority_key))

    @property
    def emitters(self) -> int:
        """How many emitters the table holds (on or off)."""
        return len(self._table)

    def admit(self, raw: bytes) -> rf.Emitter | None:
        """The emitter state `raw` sets, if it may act; None (and counted) if not."""
        try:
            return self._admit(raw, self.wall_clock())
        except RFRefused as refusal:
            self.refused[refusal.reason] += 1
            return None

    def expire(self) -> list[rf.Emitter]:
        """Switched-off copies of the emitters that fell silent or expired (for the
        vehicle), and the table cleared of entries too old to matter."""
        now_s = self.wall_clock()
        if now_s < self._next_expiry_s:
            return []
        self._next_expiry_s = now_s + EXPIRY_PERIOD_S
        off: list[rf.Emitter] = []
        for emitter_id, entry in list(self._table.items()):
            silent_s = now_s - entry.heard_s
            if entry.emitter.on and (silent_s > EMITTER_TTL_S or now_s >= entry.auth.expires_s):
                entry.emitter = replace(entry.emitter, on=False)
                off.append(entry.emitter)
            if silent_s > EMITTER_TTL_S + 2 * MAX_CLOCK_SKEW_S:
                # By now a copy of its last message is refused as stale anyway.
                del self._table[emitter_id]
        return off

    # ---- the checks ----------------------------------------------------------------------

    def _admit(self, raw: bytes, now_s: float) -> rf.Emitter:
        try:
            message = rf.decode(raw)
        except rf.RFFormatError as err:
            raise RFRefused(str(err)) from None
        e = message.emitter
        if e.range_m > rf.MAX_RANGE_M or math.hypot(*e.drift_enu_m_s) > rf.MAX_DRIFT_M_S:
            raise RFRefused("over_ceiling")
        if abs(message.sent_s - now_s) > MAX_CLOCK_SKEW_S:
            raise RFRefused("stale" if message.sent_s < now_s else "future")
        entry = self._table.get(e.emitter_id)
        if entry is not None and message.sent_s <= entry.last_sent_s:
            raise RFRefused("replay")
        auth = self._authorisation(message, entry, now_s)
        if e.range_m > auth.max_range_m:
            raise RFRefused("over_authorised_range")
        bucket = entry.checks if entry is not None else self._new_bucket(now_s)
        if not bucket.take(now_s):
            raise RFRefused("rate_limited")
        if not Verifier.from_hex(auth.public_key.hex()).verify(message.signature, message.signed):
            raise RFRefused("bad_signature")
        if entry is None or entry.auth_bytes != message.authorisation:
            checks = entry.checks if entry is not None else _full(CHECKS_PER_EMITTER_S, now_s)
            entry = _Entry(message.authorisation, auth, e, message.sent_s, now_s, checks)
            self._table[e.emitter_id] = entry
        entry.emitter, entry.last_sent_s, entry.heard_s = e, message.sent_s, now_s
        return e

    def _authorisation(
        self, message: rf.RFMessage, entry: _Entry | None, now_s: float
    ) -> EmitterAuthorisation:
        """The message's authorisation, checked (its signature only once per entry)."""
        if entry is not None and entry.auth_bytes == message.authorisation:
            auth = entry.auth
        else:
            if entry is None and len(self._table) >= self.max_emitters:
                raise RFRefused("table_full")
            if not self._new_bucket(now_s).take(now_s):
                raise RFRefused("rate_limited")
            try:
                auth = open_authorisation(message.authorisation, self.authority)
            except AuthorisationError:
                raise RFRefused("unauthorised") from None
        e = message.emitter
        if (auth.mission_id, auth.emitter_id, auth.kind) != (self.mission_id, e.emitter_id, e.kind):
            raise RFRefused("unauthorised")
        if now_s >= auth.expires_s:
            raise RFRefused("expired")
        return auth

    def _new_bucket(self, now_s: float) -> _Bucket:
        if self._new_checks is None:
            self._new_checks = _full(CHECKS_FOR_NEW_S, now_s)
        return self._new_checks


def _full(rate_s: float, now_s: float) -> _Bucket:
    return _Bucket(rate_s, rate_s, now_s)


__all__ = [
    "CHECKS_FOR_NEW_S",
    "CHECKS_PER_EMITTER_S",
    "EMITTER_TTL_S",
    "MAX_CLOCK_SKEW_S",
    "MAX_EMITTERS",
    "RFEnvironment",
    "RFRefused",
]
