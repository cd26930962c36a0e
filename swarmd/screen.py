"""The first look at a network sample: by its key, its size and our MAC tag, nothing else.

Pure code, no I/O. The Zenoh bus runs it on its reader threads, as each sample comes
out of Zenoh's ring buffer and before it is queued for the daemon, so a flood of
forged frames is refused for the cost of a key split and one keyed BLAKE2b (about
2 µs), never reaching msgpack, the daemon's loop or the protocol core.

A protocol key is `geoswarm/<mission>/s/<step>/<phase>/<drone>` (`swarmd.transport.keys`).
Its `<drone>` is the sender's claim. An honest sender's claim is always true, and its
frame carries a tag for us under the key it shares with us alone
(`swarmd.crypto.PairwiseMacs`), so the screen checks that tag against the claimed
sender: a frame it passes was made by that sender (or by us), and one it refuses was
forged, mangled or filed under another drone's key. What passes goes into the queue
of the sender the key names, so no sender, and no forger claiming a sender's id, can
crowd another out (`swarmd.transport.inbox`).

`screen` returns the queue a sample goes to (a `Source`), or the `Reason` it was
refused for. Everything it refuses is an outsider's (see docs/security.md §4): it has
not been authenticated, whoever sent it.
"""

from __future__ import annotations

from swarmd.codec import MAX_ENVELOPE_BYTES
from swarmd.core.messages import MessageKind
from swarmd.core.reasons import Reason
from swarmd.crypto import MAC_BYTES, PairwiseMacs
from swarmd.transport import keys

Source = str  # the queue a sample goes to: a roster id (as text), RF or OTHER
RF = "rf"  # the simulated RF environment: one queue for every emitter
OTHER = "other"  # a hook's extra subscriptions (a zombie's coalition channel)
# Hooked shells file relayed or undecodable envelopes under this phase
# (`keys.raw_message`); they pass only if their tag is the key's drone's.
_PHASES = frozenset({keys.phase_segment(k) for k in MessageKind} | {"raw"})
_MAX_DIGITS = keys.MAX_ID_DIGITS
KEY_CACHE = 4096  # protocol keys whose parse is remembered


class Screen:
    """The screen of drone `macs.me` in `mission` (see the module docstring)."""

    def __init__(self, mission: str, macs: PairwiseMacs) -> None:
        self.mission, self.macs = mission, macs
        self.roster = macs.roster
        self.max_frame_bytes = MAX_ENVELOPE_BYTES + MAC_BYTES * self.roster
        self._tags_len = MAC_BYTES * self.roster
        self._mine = MAC_BYTES * macs.me  # where our tag starts, after the envelope
        self._prefix_msg = keys.all_messages(mission).removesuffix("**")
        self._prefix_rf = keys.all_gnss_emitters(mission).removesuffix("*")
        # Keys seen lately and what they claim: a flood cycles a few hundred keys, and
        # a step's honest keys come several times (resends, every peer's copy).
        self._claims: dict[str, int | Reason] = {}

    def screen(self, key: str, payload: bytes) -> Source | Reason:
        """The queue for one sample, or why it is refused (its sender unauthenticated)."""
        if not key.startswith(self._prefix_msg):
            if len(payload) > self.max_frame_bytes:
                return Reason.OVERSIZED
            return RF if key.startswith(self._prefix_rf) else OTHER
        sender = self._claims.get(key)
        if sender is None:
            if len(self._claims) >= KEY_CACHE:
                self._claims.clear()  # a bound, not an LRU: refilling costs one parse per key
            sender = self._claims[key] = self._sender_of(key)
        if isinstance(sender, Reason):
            return sender
        return self._authentic(payload, sender)

    def _sender_of(self, key: str) -> int | Reason:
        """The sender a protocol key claims, checked against the roster and the layout."""
        parts = key[len(self._prefix_msg) :].split("/")
        if len(parts) != 3:
            return Reason.MALFORMED
        step, phase, drone = parts
        if not (step.isdecimal() and step.isascii() and len(step) <= _MAX_DIGITS):
            return Reason.MALFORMED
        if phase not in _PHASES:
            return Reason.UNKNOWN_PHASE
        if not (drone.isdecimal() and drone.isascii() and len(drone) <= _MAX_DIGITS):
            return Reason.MALFORMED
        sender = int(drone)
        return sender if sender < self.roster else Reason.UNKNOWN_SENDER

    def _authentic(self, frame: bytes, sender: int) -> Source | Reason:
        if len(frame) > self.max_frame_bytes:
            return Reason.OVERSIZED
        if len(frame) <= self._tags_len:
            return Reason.MALFORMED
        end = len(frame) - self._tags_len  # the envelope's end: the tags follow it
        tag = frame[end + self._mine : end + self._mine + MAC_BYTES]
        if not self.macs.check(frame[:end], sender, tag):
            return Reason.BAD_MAC
        return str(sender)


__all__ = ["OTHER", "RF", "Screen", "Source"]
