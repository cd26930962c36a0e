"""The drone shell's intake policy: what each drained sample becomes before the core.

Pure code (no I/O, no clock): `swarmd.daemon.Daemon` runs it on every drain, in a
`swarmd` process and in the in-process simulator alike, so the simulated missions
exercise exactly the intake that flies.

For one drain, in order:

1. Sort by key. RF-environment samples go to the vehicle, keys that are not
   protocol frames only to an adversary's hook, and protocol frames on.
2. Set aside by key, before any decoding. A frame for a step the core has finished
   is dropped and counted `stale_step`: nothing the core holds would change. Evidence
   is always decoded (a proof excludes its accused whatever the step), and so are
   Abstains and Asks for the step just left, which make the core send the Decide
   it held back (or send its Reveal or Decide again). Decides for the step just
   left are held until the drone is at its next point (see "Why the Decides of the
   step left wait" below). The key is only the sender's claim; an honest sender's
   is always true, and a frame filed under a wrong key is one its receivers may
   ignore.
3. Defer. Peers' Decides for the current step go in a second batch, after the rest
   of the drain has reached the core: it solves before it adopts anyway, and once
   it has solved and moved on they are Decides of the step it left, which wait.
4. Decode and authenticate each frame by our MAC tag (a rejection becomes a
   `Rejected` event the core counts), and unwrap an Evidence: every envelope it
   quotes is decoded with its signature and fed as `Received(relayed=True)`.
5. Place (`swarmd.core.placement`): a message for a later step or attempt is held,
   and fed when the core gets there; one for the current step, or the step just
   left, goes to the core now; the rest is dropped with the placement's reason.

One buffer holds everything that came early: samples drained before the mission
starts, Decides of the step just left, and messages for a later step or attempt. It
is bounded per sender (by the key's claim before decoding, by the authenticated
sender after), so no sender, lying or not, can crowd out another. Samples whose key
names no roster member share one bucket per kind (RF, other keys, the rest), so no
choice of key opens a new one: the buffer holds at most (roster + 3) × HELD_PER_SENDER.

Outsiders are counted apart (`outsiders`, docs/security.md §4): a frame refused before
its sender was authenticated, and a replay (`swarmd.replays`: an envelope taken in
already, again beyond what an honest sender resends), which is dropped before decoding.

An adversary's hook sees every frame, so a hooked shell sets nothing aside and
defers nothing; it still holds early messages, since its honest core needs them.

Why the Decides of the step left wait: they can no longer change where the drone
flies, only expose an equivocation (a `seen` digest unlike ours makes the core
relay its copy), and that need not be done while peers are still solving the step:
on a shared machine it takes their CPU. Arriving comes before measuring, so it is
still done before the next commitments go out.
"""

from __future__ import annotations

import random
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from swarmd import codec
from swarmd.core import events as ev
from swarmd.core.messages import DroneId, Evidence, Message, MessageKind
from swarmd.core.node import Node, Phase
from swarmd.core.placement import Placement, placement
from swarmd.core.reasons import Reason
from swarmd.crypto import MAC_BYTES, PairwiseMacs
from swarmd.errors import ConfigError, PeerMisbehaved
from swarmd.replays import Copies
from swarmd.transport import keys

HELD_PER_SENDER = 16  # early messages held per sender (an honest one has a handful)
_EVIDENCE = keys.phase_segment(MessageKind.EVIDENCE)
_DECIDE = keys.phase_segment(MessageKind.DECIDE)
_ABSTAIN = keys.phase_segment(MessageKind.ABSTAIN)
_ASK = keys.phase_segment(MessageKind.ASK)
_ANSWERABLE = frozenset({_ASK, _ABSTAIN, _DECIDE})

Sample = tuple[str, bytes]
# A drained frame: key, payload, and the (step, phase segment) its key names (None:
# the key is not a protocol frame's).
Slot = tuple[int, str] | None
Frame = tuple[str, bytes, Slot]
Observer = Callable[[str, bytes, Message | None, float], None]


@dataclass
class DeliberateLoss:
    """A test aid, off unless asked for (`swarmd --test-drop-fraction`): the intake
    loses this seeded fraction of the protocol frames it drains, as a lossy link
    would, so that a real swarm over Zenoh can be flown under message loss."""

    fraction: float
    seed: int

    def __post_init__(self) -> None:
        if not 0 <= self.fraction < 1:  # also refuses NaN
            raise ConfigError(f"--test-drop-fraction must be in [0, 1), got {self.fraction}")
        self._draw = random.Random(self.seed).random

    def loses(self) -> bool:
        return self._draw() < self.fraction


@dataclass
class Sorted:
    """One drain, sorted by key (step 1): what goes where."""

    rf: list[bytes] = field(default_factory=list)  # for the vehicle
    other: list[Sample] = field(default_factory=list)  # for a hook only
    frames: list[Frame] = field(default_factory=list)  # protocol frames
    decides: list[Frame] = field(default_factory=list)  # deferred (step 3)


@dataclass
class _Held:
    """An early arrival: a raw sample (not decoded yet) or a decoded message."""

    source: str  # the sender, as claimed by the key (raw) or authenticated (decoded)
    sample: Sample | None = None
    received: ev.Received | None = None


@dataclass
class Intake:
    """The intake of one drone (see the module docstring)."""

    mission: str
    decoder: codec.Decoder
    macs: PairwiseMacs
    hooked: bool = False
    test_drop: DeliberateLoss | None = None  # a test aid: lose frames on purpose
    copies: Copies | None = None  # replay detection (`swarmd.replays`); None: none
    stale_dropped: int = 0  # frames dropped by key (step 2), before the core
    test_dropped: int = 0  # frames lost on purpose (`DeliberateLoss`)
    overflow: Counter[str] = field(default_factory=Counter)  # early arrivals refused, by source
    outsiders: Counter[Reason] = field(default_factory=Counter)  # unauthenticated, replays
    _held: list[_Held] = field(default_factory=list)
    _per_source: Counter[str] = field(default_factory=Counter)
    _checked: tuple[int, int, bool] | None = None  # the core's state at the last release

    def __post_init__(self) -> None:
        self._prefix_msg = keys.all_messages(self.mission).removesuffix("**")
        self._prefix_rf = keys.all_gnss_emitters(self.mission).removesuffix("*")
        self._copies_step = -1  # the step `copies` was last pruned at

    # ---- before the start ------------------------------------------------------------------

    def hold_until_start(self, samples: list[Sample]) -> None:
        """Keep what arrives before the mission starts (bounded like any early arrival)."""
        for key, payload in samples:
            self._hold(_Held(self._source_of(key), sample=(key, payload)))

    def take_started(self) -> list[Sample]:
        """The samples held until the start, oldest first (the buffer keeps the rest)."""
        raw = [h for h in self._held if h.sample is not None and h.received is None]
        self._forget(raw)
        return [h.sample for h in raw if h.sample is not None]

    # ---- steps 1-5 -----------------------------------------------------------------------------

    def sort(self, samples: list[Sample], step: int) -> Sorted:
        """Step 1 and the split of step 3, for a core at `step`."""
        out = Sorted()
        current = (step, _DECIDE)
        for key, payload in samples:
            if key.startswith(self._prefix_rf):
                out.rf.append(payload)
            elif not key.startswith(self._prefix_msg):
                out.other.append((key, payload))
            elif self.test_drop is not None and self.test_drop.loses():
                self.test_dropped += 1
            else:
                slot = keys.step_and_phase(self.mission, key)  # parsed once per frame
                later = not self.hooked and slot == current
                (out.decides if later else out.frames).append((key, payload, slot))
        return out

    def admit(
        self,
        frames: list[Frame],
        node: Node,
        now: float,
        observe: Observer | None = None,
        *,
        hold_left: bool = True,
    ) -> list[ev.Event]:
        """Steps 2, 4 and 5 for one batch: the events for the core now. `observe` (a
        hook's) sees every frame and its decoded message (None: rejected)."""
        events: list[ev.Event] = []
        for frame in frames:
            if self._replayed(frame, node) or self._set_aside(
                frame, node, now, events, hold_left=hold_left
            ):
                continue
            key, payload, _ = frame
            try:
                message, envelope = self.decoder.decode_frame(payload, self.macs)
            except PeerMisbehaved as err:
                message, envelope = None, b""
                if err.sender is None:  # anyone's: nothing authenticated it
                    self.outsiders[err.reason] += 1
                else:
                    events.append(ev.Rejected(now, err.reason))
            if observe is not None:
                observe(key, payload, message, now)
            if message is not None:
                self._place(ev.Received(now, message, envelope), node, events)
        return events

    def release(self, node: Node, now: float) -> list[ev.Event]:
        """Events held for the core's state that it has now reached: run after every
        core call (cheap when nothing changed). Raw Decides of the step left are
        admitted again once the drone is at its next point."""
        state = (node.step, node.attempt, node.phase is Phase.FLY)
        if not self._held or state == self._checked:
            return []
        self._checked = state
        waiting = [h for h in self._held if h.received is not None or state[2] is False]
        self._forget(waiting)
        events: list[ev.Event] = []
        for held in waiting:
            if held.received is not None:
                again = ev.Received(now, held.received.message, held.received.envelope)
                self._place(again, node, events)
            elif held.sample is not None:
                key, payload = held.sample
                slot = keys.step_and_phase(self.mission, key)
                events += self.admit([(key, payload, slot)], node, now, hold_left=False)
        return events

    def answerable(self, key: str) -> bool:
        """Whether a finished drone still takes in a sample on `key`: asks, abstentions
        and decisions (the rest of the final step is moot once we are DONE)."""
        slot = keys.step_and_phase(self.mission, key)
        return slot is not None and slot[1] in _ANSWERABLE

    @property
    def held(self) -> int:
        """Early arrivals currently held."""
        return len(self._held)

    def held_keys(self) -> list[str]:
        """The keys of the raw samples held (not decoded yet), oldest first."""
        return [h.sample[0] for h in self._held if h.sample is not None]

    # ---- the policy's parts -------------------------------------------------------------------

    def _set_aside(
        self,
        frame: Frame,
        node: Node,
        now: float,
        events: list[ev.Event],
        *,
        hold_left: bool,
    ) -> bool:
        """Step 2: whether a frame is not decoded now, judged by its key alone."""
        key, payload, slot = frame
        if self.hooked or slot is None or slot[1] == _EVIDENCE:
            return False
        step, phase = slot
        if step >= node.step:
            return False
        if step == node.step - 1 and phase in (_ABSTAIN, _ASK):
            return False  # a peer asks for our decision or reveal (the core decides)
        if step == node.step - 1 and phase == _DECIDE:
            if not hold_left or node.phase is not Phase.FLY:
                return False
            if not self._hold(_Held(self._source_of(key), sample=(key, payload))):
                events.append(ev.Rejected(now, Reason.BUFFER_FULL))
            return True
        self.stale_dropped += 1
        # Late, but there: a member still at an earlier step is waited for at commit
        # time (`Node.quiet`). The key's claim is unauthenticated, and it can only make
        # us wait as we always did.
        sender = key.rsplit("/", 1)[-1]
        if sender.isdecimal():
            node.heard.add(DroneId(int(sender)))
        return True

    def _replayed(self, frame: Frame, node: Node) -> bool:
        """Whether a frame is a replay (`swarmd.replays`), dropped and counted here."""
        _, payload, slot = frame
        if self.copies is None or self.hooked or slot is None:
            return False
        if node.step != self._copies_step:
            self._copies_step = node.step
            self.copies.forget_before(node.step)
        tags = MAC_BYTES * self.decoder.roster
        if len(payload) <= tags or not self.copies.is_replay(payload[:-tags], slot[1], node.step):
            return False
        self.outsiders[Reason.REPLAY] += 1
        return True

    def _source_of(self, key: str) -> str:
        """The held buffer's source for a raw sample: the sender its key claims if that
        is a roster member, else one shared bucket per kind of key."""
        if key.startswith(self._prefix_rf):
            return "rf"
        if not key.startswith(self._prefix_msg):
            return "other"
        tail = key.rsplit("/", 1)[-1]
        known = tail.isdecimal() and tail.isascii() and len(tail) < 6
        known = known and int(tail) < self.decoder.roster
        return str(int(tail)) if known else "?"

    def _place(self, received: ev.Received, node: Node, events: list[ev.Event]) -> None:
        """Step 4's unwrapping and step 5."""
        message = received.message
        if self.copies is not None:
            h = message.header
            self.copies.note(received.envelope, h.step, int(h.sender))
        where = placement(message, node.step, node.attempt, node.left_decision is not None)
        if where is Placement.LATER and message.header.sender != node.me:
            source = str(int(message.header.sender))
            if not self._hold(_Held(source, received=received)):
                events.append(ev.Rejected(received.now, Reason.BUFFER_FULL))
            return
        events.append(received)
        if isinstance(message, Evidence):
            events += self._unwrap(message, received.now)

    def _unwrap(self, evidence: Evidence, now: float) -> list[ev.Event]:
        out: list[ev.Event] = []
        for inner in evidence.envelopes:
            try:
                # The signature too: a relayed envelope proves nothing without it.
                quoted = self.decoder.decode(inner)
            except PeerMisbehaved as err:
                out.append(ev.Rejected(now, err.reason))
                continue
            out.append(ev.Received(now, quoted, inner, relayed=True))
        return out

    def _hold(self, held: _Held) -> bool:
        if self._per_source[held.source] >= HELD_PER_SENDER:
            self.overflow[held.source] += 1
            return False
        self._per_source[held.source] += 1
        # A new arrival is never due at the state it arrived in, so the last release's
        # check (`_checked`) stays valid.
        self._held.append(held)
        return True

    def _forget(self, items: list[_Held]) -> None:
        gone = {id(h) for h in items}
        self._held = [h for h in self._held if id(h) not in gone]
        for h in items:
            self._per_source[h.source] -= 1
