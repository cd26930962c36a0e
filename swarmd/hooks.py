"""The daemon's outgoing hook: how a compromised drone (adversary/zombie.py) lies.

The daemon runs the honest protocol core. Without a hook, every message the core
wants to publish is signed and published at once. With a hook, each such message is
handed to `OutgoingHook.outgoing` first, and the daemon sends whatever it returns
instead: the same message, another one (signed with this drone's key), a recorded
envelope verbatim, several of them, later, or nothing. This is
`adversary.behaviours.Behaviour.transform` over a real bus; `Post` plays `Send` and
`WakeAfter` plays `Wake`.

Pub/sub has no per-recipient send: everything a hook posts reaches every drone. A
behaviour that addresses peers one by one (`Send.to`, e.g. equivocation) must post
every version to everyone, which the honest drones then catch as equivocation. That
is the real-world outcome; the simulator's `to=` is the idealised one.

The daemon does not import `adversary`: the zombie builds a `Daemon(..., outgoing=hook)`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from swarmd.core.messages import DroneId, Message
from swarmd.core.node import Node


@dataclass(frozen=True)
class Post:
    """Publish `payload` after `delay_s` mission seconds (0: now).

    A `Message` is signed with this drone's key (its header's sender must be this
    drone) and published on `keys.message(mission, step, phase, sender)`. `bytes` are
    published verbatim (a recorded or forged envelope) on `key`, or when `key` is None
    on the key its header names if it decodes, else `keys.raw_message` for the
    current step. `key` may also name any other key expression, e.g. the coalition's
    private channel `keys.adversary(mission, channel)`. `to` asks for one recipient
    alone, which only the simulator's in-memory network can do (`Bus.publish`).
    """

    payload: Message | bytes
    delay_s: float = 0.0
    key: str | None = None
    to: DroneId | None = None


@dataclass(frozen=True)
class WakeAfter:
    """Call `OutgoingHook.wake` again after `after_s` mission seconds."""

    after_s: float


HookOutput = Post | WakeAfter


class OutgoingHook(Protocol):
    """What a lying drone plugs into the daemon. All times are mission seconds.

    `node` is the drone's live protocol core, for reading only (step, attempt,
    phase, round.own_pos, round.reveals, members, ...): a hook must never call its
    `handle`/`start` or change its fields. Every method runs on the daemon's single
    loop thread, so a hook must not block; anything slow belongs in a `WakeAfter`.
    """

    def outgoing(self, message: Message, node: Node, now_s: float) -> list[HookOutput]:
        """The core wants to publish `message`; return what to send instead."""
        ...

    def wake(self, node: Node, now_s: float) -> list[HookOutput]:
        """A `WakeAfter` fell due (e.g. a rushing liar looks for honest reveals)."""
        ...

    def observe(self, key: str, payload: bytes, message: Message | None, now_s: float) -> None:
        """Every sample the daemon receives, except the RF environment's: protocol
        envelopes with their decoded `message` (None if the codec rejected them, which
        the core has counted), and samples on any other subscribed key (e.g. the
        coalition channel) with `message=None`. Called before the core sees them."""
        ...
