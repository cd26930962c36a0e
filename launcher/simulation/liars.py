"""The simulator's liars: the daemon's outgoing hook around an omniscient coalition.

A simulated zombie is the real drone shell (`swarmd.daemon.Daemon`) with this hook,
as a zombie process is the daemon with `adversary.zombie.ZombieHook`. Both hand what
the honest core would publish to the same `adversary.behaviours.Behaviour`. They
differ in what the coalition knows: a zombie process learns its partners' points
over the bus, while here `view` reads every liar's core directly, with no latency.
That is the strongest coalition, which is what the safety properties are tested
against. A behaviour's per-recipient `Send.to` is kept (`Post.to`): the in-memory
network can address one peer, which pub/sub cannot.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from adversary.behaviours import Behaviour, LieView, Output, Send, Wake
from swarmd.core.messages import DroneId, Message
from swarmd.core.node import Node
from swarmd.hooks import HookOutput, Post, WakeAfter

ViewOf = Callable[[DroneId, float], LieView]


@dataclass
class SimulatedLiar:
    """`swarmd.hooks.OutgoingHook` for one liar of a simulated coalition."""

    me: DroneId
    behaviour: Behaviour
    view_of: ViewOf  # the coalition's knowledge when `me` acts, at a mission time

    def outgoing(self, message: Message, node: Node, now_s: float) -> list[HookOutput]:
        return _convert(self.behaviour.transform(message, self.view_of(self.me, now_s)))

    def wake(self, node: Node, now_s: float) -> list[HookOutput]:
        return _convert(self.behaviour.wake(self.view_of(self.me, now_s)))

    def observe(self, key: str, payload: bytes, message: Message | None, now_s: float) -> None:
        if message is not None:
            self.behaviour.observe(payload, message.header.step)


def _convert(outputs: list[Output]) -> list[HookOutput]:
    out: list[HookOutput] = []
    for item in outputs:
        if isinstance(item, Wake):
            out.append(WakeAfter(item.after_s))
        elif (post := _post_of(item)) is not None:
            out.append(post)
    return out


def _post_of(item: Send) -> Post | None:
    payload = item.envelope if item.envelope is not None else item.message
    if payload is None:
        return None
    return Post(payload, delay_s=item.delay_s, to=item.to)


__all__ = ["SimulatedLiar"]
