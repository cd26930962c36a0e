"""The zombie: a compromised insider running the real daemon with a lying hook.

A zombie holds a real clue and key. Its daemon runs the honest protocol core, and
everything the core would publish goes through `ZombieHook.outgoing` first, which
hands it to the same `adversary.behaviours.Behaviour` the simulator uses and turns
the behaviour's `Send`/`Wake` into the daemon's `Post`/`WakeAfter`.

Coordination (the coalition's private channel, `keys.adversary(mission, ...)`)
------------------------------------------------------------------------------
A position lie must be one fake sphere for the whole coalition, so the zombies
agree on it over Zenoh, as a real adversary would:

  point/<step>/<attempt>/<drone>   each member's measured (true) point, posted as
                                   soon as its core wants to commit (or reveal);
  plan/<step>/<attempt>            the leader's lie: one point per member.

The leader is the lowest-numbered coalition member still alive. It holds its own
message back until every live member's point is in (under plain broadcast with a
rushing strategy, also until the honest reveals are in), then computes the lie
with the shared `Coalition` and posts the plan. Followers hold their message back
until the plan arrives. Nobody waits for ever: after `plan_wait_s` (mission
seconds) a member plans with what it has, so a dead leader costs consistency, not
liveness. Strategies that need no shared lie (equivocate, withhold, replay, late)
pass straight through.

Pub/sub cannot address one peer, so a behaviour's per-recipient `Send.to` becomes
one post of each distinct message to everyone (see `swarmd.hooks`).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass, field

from adversary.behaviours import (
    POSITION_STRATEGIES,
    Behaviour,
    Coalition,
    LieView,
    Output,
    Send,
    Wake,
)
from swarmd.core.messages import Commit, DroneId, Message, Reveal
from swarmd.core.node import Node
from swarmd.hooks import HookOutput, Post, WakeAfter
from swarmd.transport import keys

GATE_POLL_S = 0.2  # mission s between looks for the coalition's points or plan
PLAN_WAIT_FRACTION = 0.5  # of the commit deadline: how long a member waits for the others

Key = tuple[int, int]  # (step, attempt)


@dataclass
class _Held:
    """A message the core wanted out, held until the coalition's lie is known."""

    message: Message
    since_s: float


@dataclass
class ZombieHook:
    """`swarmd.hooks.OutgoingHook` around one `Behaviour` of a shared `Coalition`."""

    me: DroneId
    mission: str
    behaviour: Behaviour
    plan_wait_s: float
    points: dict[Key, dict[DroneId, tuple[float, ...]]] = field(default_factory=dict)
    held: list[_Held] = field(default_factory=list)
    published_plans: set[Key] = field(default_factory=set)
    behaviour_wakes: list[float] = field(default_factory=list)  # due times, mission s
    fallbacks: int = 0  # lies planned alone because the coalition was silent
    note: Callable[[str], None] = field(default=lambda text: print(text, file=sys.stderr))

    @classmethod
    def build(cls, me: DroneId, behaviour: Behaviour) -> ZombieHook:
        params = behaviour.params
        wait = PLAN_WAIT_FRACTION * params.commit_timeout_s
        return cls(me, params.mission_id, behaviour, wait)

    @property
    def coalition(self) -> Coalition:
        return self.behaviour.coalition

    @property
    def subscription(self) -> str:
        """The key expression the zombie's bus must subscribe to for the coalition."""
        return keys.adversary(self.mission, "**")

    # ---- the OutgoingHook protocol ----------------------------------------------------------

    def outgoing(self, message: Message, node: Node, now_s: float) -> list[HookOutput]:
        out: list[HookOutput] = []
        if self._reports_position(message):
            out.append(self._share_point(message, node))
        if self._needs_plan(message) and not self._planned(message):
            self.held.append(_Held(message, now_s))
            out.append(WakeAfter(GATE_POLL_S))
            return out
        return out + self._transform(message, node, now_s)

    def wake(self, node: Node, now_s: float) -> list[HookOutput]:
        out: list[HookOutput] = []
        due = [t for t in self.behaviour_wakes if t <= now_s + 1e-9]
        self.behaviour_wakes = [t for t in self.behaviour_wakes if t > now_s + 1e-9]
        for _ in due:
            out += self._convert(self.behaviour.wake(self._view(node, now_s)), now_s)
        if self.held:
            out += self._release(node, now_s)
        return out

    def observe(self, key: str, payload: bytes, message: Message | None, now_s: float) -> None:
        if message is not None:
            self.behaviour.observe(payload, message.header.step)
            return
        prefix = keys.adversary(self.mission, "")
        if key.startswith(prefix):
            self._on_channel(key.removeprefix(prefix).split("/"), payload)

    # ---- coordination -----------------------------------------------------------------------

    def _reports_position(self, message: Message) -> bool:
        plain = not self.behaviour.params.commit_reveal
        return isinstance(message, Commit) or (plain and isinstance(message, Reveal))

    def _needs_plan(self, message: Message) -> bool:
        return (
            self.behaviour.name in POSITION_STRATEGIES
            and self.coalition.active(message.header.step, self.me)
            and isinstance(message, Commit | Reveal)
        )

    def _planned(self, message: Message) -> bool:
        return _key(message) in self.coalition.lies

    def _share_point(self, message: Message, node: Node) -> Post:
        step, attempt = _key(message)
        pos = node.round.own_pos
        if pos is None and isinstance(message, Reveal):
            pos = message.pos_enu_m
        points = self.points.setdefault((step, attempt), {})
        if pos is not None:
            points[self.me] = pos
        channel = f"point/{step}/{attempt}/{int(self.me)}"
        body = json.dumps({"pos": list(pos) if pos is not None else None}).encode()
        return Post(body, key=keys.adversary(self.mission, channel))

    def _on_channel(self, parts: list[str], payload: bytes) -> None:
        # The channel is the coalition's own, but a garbled sample must not crash a zombie.
        try:
            body = json.loads(payload)
            if parts[0] == "point" and len(parts) == 4:
                key = (int(parts[1]), int(parts[2]))
                if body["pos"] is not None:
                    pos = tuple(float(x) for x in body["pos"])
                    self.points.setdefault(key, {})[DroneId(int(parts[3]))] = pos
            elif parts[0] == "plan" and len(parts) == 3:
                key = (int(parts[1]), int(parts[2]))
                lies = {DroneId(int(d)): tuple(float(x) for x in p) for d, p in body.items()}
                if key not in self.coalition.lies:  # the first plan seen wins
                    self.coalition.lies[key] = lies
                    self.note(
                        f"zombie {int(self.me)}: step {key[0]} attempt {key[1]}: got the plan"
                    )
        except (ValueError, TypeError, KeyError, AttributeError):
            return

    def _leader(self, node: Node) -> DroneId:
        live = sorted(self.coalition.members & (node.alive | {self.me}))
        return live[0] if live else self.me

    def _release(self, node: Node, now_s: float) -> list[HookOutput]:
        """Send the held messages whose lie is known or can now be planned."""
        out: list[HookOutput] = []
        still: list[_Held] = []
        for held in self.held:
            if self._planned(held.message) or self._try_plan(held, node, now_s):
                out += self._transform(held.message, node, now_s)
            else:
                still.append(held)
        self.held = still
        if still:
            out.append(WakeAfter(GATE_POLL_S))
        return out

    def _try_plan(self, held: _Held, node: Node, now_s: float) -> bool:
        """Plan the lie if this member should now: the leader once its inputs are in,
        anyone once the wait ran out. Returns whether a plan now exists."""
        key = _key(held.message)
        timed_out = now_s - held.since_s >= self.plan_wait_s
        leader = self._leader(node) == self.me
        if not timed_out and not (leader and self._inputs_ready(key, node, held, now_s)):
            return False
        alone = timed_out and not leader
        self.fallbacks += alone
        self.coalition.lie_for(self.me, self._view(node, now_s, key))
        how = "alone, the coalition was silent" if alone else "as leader"
        self.note(f"zombie {int(self.me)}: step {key[0]} attempt {key[1]}: planned the lie {how}")
        return True

    def _inputs_ready(self, key: Key, node: Node, held: _Held, now_s: float) -> bool:
        live = self.coalition.members & (node.alive | {self.me})
        if not live <= set(self.points.get(key, {})):
            return False
        if self.behaviour.params.commit_reveal or not getattr(self.behaviour, "rushing", False):
            return True
        # Rushing under plain broadcast: aim at the honest reveals, as the simulator does.
        view = self._view(node, now_s, key)
        window = 0.6 * self.behaviour.params.commit_timeout_s
        return len(view.honest_reports) >= view.expected_honest or now_s >= held.since_s + window

    def _plan_post(self, key: Key) -> list[HookOutput]:
        if key in self.published_plans or key not in self.coalition.lies:
            return []
        self.published_plans.add(key)
        lies = self.coalition.lies[key]
        body = json.dumps({str(int(d)): list(p) for d, p in lies.items()}).encode()
        channel = f"plan/{key[0]}/{key[1]}"
        return [Post(body, key=keys.adversary(self.mission, channel))]

    # ---- behaviour -> daemon ----------------------------------------------------------------

    def _transform(self, message: Message, node: Node, now_s: float) -> list[HookOutput]:
        outputs = self.behaviour.transform(message, self._view(node, now_s, _key(message)))
        # Whoever planned publishes the plan, so that followers need not plan alone.
        return self._plan_post(_key(message)) + self._convert(outputs, now_s)

    def _convert(self, outputs: list[Output], now_s: float) -> list[HookOutput]:
        out: list[HookOutput] = []
        sent: set[object] = set()
        for item in outputs:
            if isinstance(item, Wake):
                self.behaviour_wakes.append(now_s + item.after_s)
                out.append(WakeAfter(item.after_s))
                continue
            post = _post_of(item)
            # Per-recipient copies collapse to one broadcast of each distinct message.
            tag: object = item.envelope if item.envelope is not None else item.message
            if post is not None and tag not in sent:
                sent.add(tag)
                out.append(post)
        return out

    def _view(self, node: Node, now_s: float, key: Key | None = None) -> LieView:
        step, attempt = key if key is not None else (node.step, node.attempt)
        liars = self.coalition.members
        own = dict(self.points.get((step, attempt), {}))
        if node.round.own_pos is not None and (node.round.step, node.round.attempt) == (
            step,
            attempt,
        ):
            own[self.me] = node.round.own_pos
        honest: dict[DroneId, tuple[float, ...]] = {}
        if (node.round.step, node.round.attempt) == (step, attempt):
            honest = {d: pos for d, (pos, _) in node.round.reveals.items() if d not in liars}
        expected = len(node.members - liars - node.round.withdrawn)
        return LieView(now_s, step, attempt, own, honest, expected)


def _key(message: Message) -> Key:
    return (message.header.step, message.header.attempt)


def _post_of(item: Send) -> Post | None:
    if item.envelope is not None:
        return Post(item.envelope, delay_s=item.delay_s)
    if item.message is not None:
        return Post(item.message, delay_s=item.delay_s)
    return None


__all__ = ["ZombieHook"]
