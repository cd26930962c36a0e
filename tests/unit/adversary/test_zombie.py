"""The zombie's hook (adversary.zombie): one lie per coalition, agreed over a channel.

Two hooks stand for two zombie processes; what one posts on the coalition's channel
is handed to the other's `observe`, as Zenoh would. Real protocol cores, no sockets.
"""

from __future__ import annotations

import numpy as np
import pytest

from adversary.behaviours import BEHAVIOURS, Coalition
from adversary.zombie import ZombieHook
from launcher.planning.plan import PlanRequest, plan_mission
from swarmd.core.messages import Commit, DroneId, Reveal, commitment_digest
from swarmd.core.node import Node
from swarmd.core.params import ProtocolParams
from swarmd.core.round import header
from swarmd.hooks import HookOutput, Post, WakeAfter
from swarmd.mission import protocol_params
from swarmd.transport import keys

LIARS = (DroneId(3), DroneId(5))


@pytest.fixture(scope="module")
def params() -> ProtocolParams:
    mission = plan_mission(PlanRequest(drones=9, dim=3, seed=7, waypoints=2, faults=2))
    return protocol_params(mission.manifest)


def zombie(
    params: ProtocolParams, me: DroneId, strategy: str = "collude"
) -> tuple[ZombieHook, Node]:
    coalition = Coalition(frozenset(LIARS), params, strategy, 0, np.random.default_rng(int(me)))
    hook = ZombieHook.build(me, BEHAVIOURS[strategy](me, coalition))
    hook.note = lambda text: None
    offsets = tuple((0.0, 0.0, 0.0) for _ in params.directions)
    node = Node(params, me, offsets, np.random.default_rng(0))
    node.start(0.0)
    node.round.own_pos = (100.0 + me, 50.0, 10.0)  # as if it had just measured
    return hook, node


def commit(params: ProtocolParams, me: DroneId, node: Node) -> Commit:
    h = header(params.mission_id, 0, 0, me)
    assert node.round.own_pos is not None
    return Commit(h, commitment_digest(h, node.round.own_pos, b"\0" * 16))


def channel(outputs: list[HookOutput], mission: str) -> list[Post]:
    prefix = keys.adversary(mission, "")
    return [o for o in outputs if isinstance(o, Post) and o.key and o.key.startswith(prefix)]


def protocol(outputs: list[HookOutput]) -> list[Post]:
    return [o for o in outputs if isinstance(o, Post) and o.key is None]


def deliver(posts: list[Post], to: ZombieHook) -> None:
    for post in posts:
        assert isinstance(post.payload, bytes) and post.key is not None
        to.observe(post.key, post.payload, None, 0.0)


def test_the_leader_plans_once_both_points_are_in_and_the_follower_takes_its_plan(
    params: ProtocolParams,
) -> None:
    (leader, l_node), (follower, f_node) = zombie(params, LIARS[0]), zombie(params, LIARS[1])
    out_leader = leader.outgoing(commit(params, LIARS[0], l_node), l_node, 1.0)
    assert protocol(out_leader) == [] and any(isinstance(o, WakeAfter) for o in out_leader)
    assert leader.wake(l_node, 1.2) == [WakeAfter(0.2)]  # the follower's point is missing
    out_follower = follower.outgoing(commit(params, LIARS[1], f_node), f_node, 1.3)
    assert protocol(out_follower) == []  # it waits for the leader's plan
    deliver(channel(out_follower, params.mission_id), leader)
    deliver(channel(out_leader, params.mission_id), follower)
    released = leader.wake(l_node, 1.4)
    assert len(protocol(released)) == 1 and isinstance(protocol(released)[0].payload, Commit)
    deliver(channel(released, params.mission_id), follower)  # the plan
    sent = follower.wake(f_node, 1.5)
    assert len(protocol(sent)) == 1
    assert leader.coalition.lies == follower.coalition.lies  # one lie for the coalition
    assert follower.fallbacks == 0
    lie = follower.coalition.lies[(0, 0)]
    assert set(lie) == set(LIARS) and lie[LIARS[1]] != f_node.round.own_pos


def test_a_member_plans_alone_when_the_coalition_stays_silent(params: ProtocolParams) -> None:
    follower, node = zombie(params, LIARS[1])
    follower.outgoing(commit(params, LIARS[1], node), node, 0.0)
    assert protocol(follower.wake(node, 0.2)) == []
    late = follower.wake(node, follower.plan_wait_s + 0.1)
    assert len(protocol(late)) == 1 and follower.fallbacks == 1


def test_strategies_without_a_shared_lie_pass_straight_through(params: ProtocolParams) -> None:
    hook, node = zombie(params, LIARS[0], "late")
    out = hook.outgoing(commit(params, LIARS[0], node), node, 0.0)
    posts = protocol(out)
    assert len(posts) == 1 and posts[0].delay_s > 0  # published late, not held


def test_equivocation_posts_each_version_once_to_everyone(params: ProtocolParams) -> None:
    hook, node = zombie(params, LIARS[0], "equivocate")
    posts = protocol(hook.outgoing(commit(params, LIARS[0], node), node, 0.0))
    assert len(posts) == 2 and posts[0].payload != posts[1].payload
    reveal = Reveal(header(params.mission_id, 0, 0, LIARS[0]), (1.0, 2.0, 3.0), b"\0" * 16)
    assert len(protocol(hook.outgoing(reveal, node, 0.5))) == 2


def test_garbage_on_the_channel_is_ignored(params: ProtocolParams) -> None:
    hook, _ = zombie(params, LIARS[0])
    for channel_name, payload in [("plan/0/0", b"\xff"), ("point/x/0/3", b"{}"), ("plan", b"[]")]:
        hook.observe(keys.adversary(params.mission_id, channel_name), payload, None, 0.0)
    assert hook.coalition.lies == {} and hook.points == {}
