"""The router's access control, generated from the mission: who may say what.

Subjects are certificate common names (`swarmd.transport.tls`), so the rules hold only
under mutual TLS, where the router knows who is on each link. Everything not granted
is denied (`default_permission: deny`), and `GRANTS` says, for every key function of
`swarmd.transport.keys`, which roles may put (or declare) it; a unit test fails when a
key function appears without an entry.

    drone-<i>        puts its own protocol messages (every step and phase, relays and
                     raw frames included: s/*/*/<i>) and its own telemetry; declares
                     its own liveliness token; subscribes to the mission; receives
                     every put and token of the mission.
    emitter-<id>     puts on its own RF key (env/gnss/<id>) and nothing else.
    observer-<name>  subscribes and receives; puts nothing.
    launcher         an observer that may also put control signals (ctl/*).
    router           another router of the mission (a router per site): everything
                     under the mission's root, both ways.

The colluding zombies' private channel (`keys.adversary`) is granted to nobody. A
zombie holds a real drone's certificate and may do what that drone may do; the
mission's own router owes a coalition no back channel. Under TLS colluding zombies
cannot agree over the bus: each one plans its lie alone once `plan_wait_s` runs out.

Rules are matched by zenoh for every message on the link from (ingress) or to (egress)
the subject. A rule applies to a message only if one of its key expressions includes
the message's key expression, so a subscription to `geoswarm/<m>/s/**` needs a rule
on `geoswarm/<m>/**`, and a put on `.../s/3/commit/2` a rule like `.../s/*/*/2`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from swarmd.core.messages import DroneId
from swarmd.transport import keys, tls

# Which roles may publish on each key function's keys ("put" for samples, "token" for
# liveliness). Read by the test that holds these rules against keys.py.
GRANTS: dict[str, frozenset[str]] = {
    "message": frozenset({"drone"}),  # its own id only
    "raw_message": frozenset({"drone"}),  # its own id only
    "all_messages": frozenset(),  # a subscription pattern: nobody puts on it
    "alive": frozenset({"drone"}),  # its own token only
    "all_alive": frozenset(),
    "telemetry": frozenset({"drone"}),  # its own id only
    "gnss_emitter": frozenset({"emitter"}),  # its own id only
    "all_gnss_emitters": frozenset(),
    "control": frozenset({"launcher"}),
    "adversary": frozenset(),  # see the module docstring
}
# Helpers of keys.py that build no key (phase_prefix: the start of `message` keys).
NOT_KEYS = frozenset({"phase_prefix", "phase_segment", "step_and_phase", "drone_of_alive_key"})

_RECEIVE = ["put", "liveliness_token", "declare_subscriber", "declare_liveliness_subscriber"]
_LISTEN = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
_ALL_MESSAGES = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
]


def router_acl(
    mission: str,
    drones: int,
    *,
    emitters: Iterable[str] = (),
    observers: Iterable[str] = (),
) -> dict[str, Any]:
    """The router's `access_control` section for a mission of `drones` drones and the
    given emitter ids and observer names (as plain data, zenoh's JSON5 layout)."""
    root = f"{keys.ROOT}/{mission}/**"
    rules: list[dict[str, Any]] = [
        _rule("listen", "ingress", _LISTEN, [root]),
        _rule("receive", "egress", [*_RECEIVE, "reply"], [root]),
        _rule("router-ingress", "ingress", _ALL_MESSAGES, [root]),
        _rule("router-egress", "egress", _ALL_MESSAGES, [root]),
        _rule("control", "ingress", ["put"], [keys.control(mission, "*")]),
    ]
    subjects: list[dict[str, Any]] = [
        _subject("router", [tls.ROUTER]),
        _subject("launcher", [tls.LAUNCHER]),
    ]
    policies = [
        _policy(["router-ingress", "router-egress"], ["router"]),
        _policy(["listen", "receive", "control"], ["launcher"]),
    ]
    listeners = ["launcher"]
    for i in range(drones):
        drone, me = tls.drone_name(i), DroneId(i)
        rules += [
            _rule(f"{drone}-put", "ingress", ["put"], _drone_puts(mission, me)),
            _rule(f"{drone}-token", "ingress", ["liveliness_token"], [keys.alive(mission, me)]),
        ]
        subjects.append(_subject(drone, [drone]))
        policies.append(_policy([f"{drone}-put", f"{drone}-token"], [drone]))
        listeners.append(drone)
    for emitter_id in emitters:
        emitter = tls.emitter_name(emitter_id)
        key = keys.gnss_emitter(mission, emitter_id)
        rules.append(_rule(f"{emitter}-put", "ingress", ["put"], [key]))
        subjects.append(_subject(emitter, [emitter]))
        policies.append(_policy([f"{emitter}-put"], [emitter]))  # it hears nothing
    for observer in observers:
        name = tls.observer_name(observer)
        subjects.append(_subject(name, [name]))
        listeners.append(name)
    policies.append(_policy(["listen", "receive"], listeners))
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def issued_names(tls_dir: Path) -> tuple[list[str], list[str]]:
    """The emitter ids and observer names with a certificate in `tls_dir`: the launcher
    issues one for each emitter it launches (`launcher.deploy.pki`), and only those
    may act on the RF topic."""
    emitters = _suffixes(tls_dir, tls.emitter_name(""))
    observers = _suffixes(tls_dir, tls.observer_name(""))
    return emitters, observers


def _suffixes(tls_dir: Path, prefix: str) -> list[str]:
    return sorted(p.stem.removeprefix(prefix) for p in tls_dir.glob(f"{prefix}*.pem"))


def _drone_puts(mission: str, me: DroneId) -> list[str]:
    """Every key drone `me` puts on: its messages of any step and phase, its telemetry."""
    messages = f"{keys.ROOT}/{mission}/s/*/*/{int(me)}"
    return [messages, keys.telemetry(mission, me)]


def _rule(
    rule_id: str, flow: str, messages: Sequence[str], key_exprs: Sequence[str]
) -> dict[str, Any]:
    return {
        "id": rule_id,
        "permission": "allow",
        "flows": [flow],
        "messages": list(messages),
        "key_exprs": list(key_exprs),
    }


def _subject(subject_id: str, common_names: Sequence[str]) -> dict[str, Any]:
    return {"id": subject_id, "cert_common_names": list(common_names)}


def _policy(rules: Sequence[str], subjects: Sequence[str]) -> dict[str, Any]:
    return {"rules": list(rules), "subjects": list(subjects)}
