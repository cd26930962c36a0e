"""swarmd.transport.acl held against swarmd.transport.keys: no key left uncovered.

The generated rules are evaluated here by a small model of zenoh's ACL matching (a
rule applies to a message when one of its key expressions includes the message's;
default deny), and every key function of keys.py is asked: who may put on the keys
it builds? Exactly the roles `acl.GRANTS` names, each on its own keys only. A new key
function without a grant fails the first test. The real router is tried in
tests/integration/test_tls.py.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

import pytest

from swarmd.core.messages import DroneId, MessageKind
from swarmd.transport import acl, keys

MISSION = "0123456789abcdef"
OTHER_MISSION = "fedcba9876543210"
ACL = acl.router_acl(MISSION, 4, emitters=["jam-1"], observers=["ground"])
# Who tries, and the role each one plays in GRANTS; None: no role at all.
TRIERS = {
    "drone-2": "drone",
    "drone-1": None,  # another drone: never on drone 2's keys
    "emitter-jam-1": "emitter",
    "emitter-jam-2": None,  # not issued by the launcher: unknown to the ACL
    "observer-ground": None,
    "launcher": "launcher",
    "nobody": None,
}
SAMPLES: dict[str, Any] = {
    "step": 3,
    "drone": DroneId(2),
    "emitter": "jam-1",
    "command": "go",
    "channel": "plan/0/0",
}


def includes(rule: list[str], key: list[str]) -> bool:
    """Whether key expression `rule` includes `key` (chunks; `*` one, `**` any number)."""
    if not rule:
        return not key
    head, rest = rule[0], rule[1:]
    if head == "**":
        return includes(rest, key) or (bool(key) and includes(rule, key[1:]))
    if not key or key[0] == "**" or (head != "*" and key[0] == "*"):
        return False
    return (head in ("*", key[0])) and includes(rest, key[1:])


def allowed(cn: str, message: str, flow: str, key: str) -> bool:
    subjects = {s["id"] for s in ACL["subjects"] if cn in s["cert_common_names"]}
    rule_ids = {r for p in ACL["policies"] if subjects & set(p["subjects"]) for r in p["rules"]}
    return any(
        rule["permission"] == "allow"
        and flow in rule["flows"]
        and message in rule["messages"]
        and any(includes(k.split("/"), key.split("/")) for k in rule["key_exprs"])
        for rule in ACL["rules"]
        if rule["id"] in rule_ids
    )


def key_functions() -> dict[str, Callable[..., Any]]:
    return {
        name: fn
        for name, fn in inspect.getmembers(keys, inspect.isfunction)
        if fn.__module__ == keys.__name__ and not name.startswith("_")
    }


def sample_keys(name: str, fn: Callable[..., Any], mission: str = MISSION) -> list[str]:
    """Every key `fn` builds for drone 2 / emitter jam-1, in each phase it takes."""
    params = list(inspect.signature(fn).parameters)
    assert params[0] == "mission", f"keys.{name}: the mission comes first"
    unknown = [p for p in params[1:] if p not in (*SAMPLES, "phase")]
    assert not unknown, f"keys.{name}: give test_acl a sample value for {unknown}"
    phases = list(MessageKind) if "phase" in params else [None]
    out = []
    for phase in phases:
        args = [SAMPLES[p] if p != "phase" else phase for p in params[1:]]
        out.append(fn(mission, *args))
    return out


def test_every_key_function_has_a_grant() -> None:
    names = set(key_functions()) - acl.NOT_KEYS
    assert names == set(acl.GRANTS), "a key function of keys.py has no entry in acl.GRANTS"


@pytest.mark.parametrize("name", sorted(acl.GRANTS))
def test_each_key_is_put_by_exactly_its_roles(name: str) -> None:
    message = "liveliness_token" if name == "alive" else "put"
    for key in sample_keys(name, key_functions()[name]):
        may = {cn for cn in TRIERS if allowed(cn, message, "ingress", key)}
        granted = {cn for cn, role in TRIERS.items() if role in acl.GRANTS[name]}
        assert may == granted, f"{key}: {sorted(may)} may {message}, not {sorted(granted)}"
        assert allowed("router", message, "ingress", key)  # another router of the mission


@pytest.mark.parametrize("name", sorted(acl.GRANTS))
def test_nothing_is_granted_on_another_missions_keys(name: str) -> None:
    for key in sample_keys(name, key_functions()[name], OTHER_MISSION):
        for message in ("put", "liveliness_token", "declare_subscriber"):
            assert not any(allowed(cn, message, "ingress", key) for cn in [*TRIERS, "router"])


def test_drones_put_under_their_own_id_alone_in_every_step_and_phase() -> None:
    for step in (0, 7, 999):
        for phase in MessageKind:
            for me in range(4):
                key = keys.message(MISSION, step, phase, DroneId(me))
                assert {c for c in ACL_DRONES if allowed(c, "put", "ingress", key)} == {
                    f"drone-{me}"
                }
            raw = keys.raw_message(MISSION, step, DroneId(3))
            assert [c for c in ACL_DRONES if allowed(c, "put", "ingress", raw)] == ["drone-3"]


ACL_DRONES = [f"drone-{i}" for i in range(4)]


def test_drones_observers_and_the_launcher_listen_and_emitters_do_not() -> None:
    listeners = [*ACL_DRONES, "observer-ground", "launcher"]
    patterns = [
        ("declare_subscriber", keys.all_messages(MISSION)),
        ("declare_subscriber", keys.all_gnss_emitters(MISSION)),
        ("declare_subscriber", f"geoswarm/{MISSION}/**"),
        ("declare_liveliness_subscriber", keys.all_alive(MISSION)),
        ("liveliness_query", keys.all_alive(MISSION)),
    ]
    for message, key in patterns:
        assert all(allowed(c, message, "ingress", key) for c in listeners), (message, key)
        assert not allowed("emitter-jam-1", message, "ingress", key)
        assert not allowed("nobody", message, "ingress", key)
    assert not allowed("drone-0", "declare_subscriber", "ingress", "geoswarm/**")
    delivered = keys.message(MISSION, 0, MessageKind.REVEAL, DroneId(1))
    assert all(allowed(c, "put", "egress", delivered) for c in listeners)
    assert not allowed("emitter-jam-1", "put", "egress", delivered)


def test_observers_put_nothing_and_nobody_queries_or_deletes() -> None:
    every_key = [
        k for n, fn in key_functions().items() if n in acl.GRANTS for k in sample_keys(n, fn)
    ]
    for key in every_key:
        assert not allowed("observer-ground", "put", "ingress", key)
        for cn in TRIERS:
            for message in ("delete", "query", "declare_queryable"):
                assert not allowed(cn, message, "ingress", key), (cn, message, key)


def test_the_model_of_key_inclusion() -> None:
    def inc(a: str, b: str) -> bool:
        return includes(a.split("/"), b.split("/"))

    assert inc("a/**", "a/b/c") and inc("a/**", "a/b/**") and inc("a/*/c", "a/b/c")
    assert not inc("a/*/c", "a/b/d") and not inc("a/*", "a/**") and not inc("a/b", "a/*")
    assert inc("**", "a") and not inc("a/*/*/2", "a/1/x/3")
