"""Evidence against peers: the first message per slot, equivocation, relayed copies.

A slot is (sender, step, attempt, kind). Two different signed messages in one slot
prove equivocation: any peer can check the pair on its own, so the node publishes
it and excludes the sender at once. A decision's `seen` lists digests of the reveals
it used; where one differs from the reveal we hold, we relay our copy (a conflict
notice), so that whoever holds the other copy can prove the equivocation.

Outliers of our own decisions, and reveals that break their commitment, get strikes;
`strike_limit` strikes exclude the drone here (not swarm-wide: only a proof does that).
An excluded drone's messages are dropped and it leaves our count of live members.
`note`, `prune` and `notices_due` only record and compare; the functions that take the
node change its exclusions and return the actions that go with them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from swarmd.core import events as ev
from swarmd.core.messages import Decide, DroneId, Evidence, Message, MessageKind, kind_of
from swarmd.core.reasons import Reason
from swarmd.core.round import Round, header

if TYPE_CHECKING:
    from swarmd.core.node import Node

Slot = tuple[DroneId, int, int, MessageKind]  # sender, step, attempt, kind
# Never the subject of a proof: a drone may publish several pieces of evidence, and
# several asks (each naming what it still lacks), in one attempt.
_UNSLOTTED = frozenset({MessageKind.EVIDENCE, MessageKind.ASK})


@dataclass
class Record:
    """The first envelope seen in a slot, and how it came."""

    envelope: bytes
    message: Message
    as_input: bool  # False: only seen quoted in someone's evidence, not taken as input


@dataclass(frozen=True)
class Equivocation:
    """Two different signed envelopes from `accused` for one slot of `step`."""

    accused: DroneId
    step: int
    first: bytes
    second: bytes


def note(
    records: dict[Slot, Record], message: Message, envelope: bytes, *, as_input: bool
) -> Equivocation | Reason | None:
    """Remember the first message per slot.

    `as_input`: whether this copy is to be taken as input (a direct delivery, or a
    relay's answer to an ask), not only as evidence.

    None: the message is new (or the first copy as input of one seen only as evidence) and
    goes on. `Reason.DUPLICATE`: seen already, drop it. An `Equivocation`: the
    proof, and the message goes no further."""
    kind = kind_of(message)
    if kind in _UNSLOTTED:
        return None  # a drone may publish several of these per attempt
    h = message.header
    slot = (h.sender, h.step, h.attempt, kind)
    first = records.get(slot)
    if first is None:
        records[slot] = Record(envelope, message, as_input)
        return None
    if first.envelope != envelope and first.message != message:
        return Equivocation(h.sender, h.step, first.envelope, envelope)
    if as_input and not first.as_input:
        first.as_input = True  # seen as evidence before; this copy is the input
        return None
    return Reason.DUPLICATE


def prune(records: dict[Slot, Record], step: int) -> dict[Slot, Record]:
    """The records of `step` and later steps (the node forgets older ones)."""
    return {slot: r for slot, r in records.items() if slot[1] >= step}


def notices_due(
    rounds: tuple[Round, Round | None], decide: Decide, me: DroneId
) -> list[tuple[DroneId, bytes]]:
    """(drone, our copy of its reveal) for each reveal `decide` saw differently, each
    drone once per round.

    `rounds` are the current round and the one of the step just left; the decision is
    checked against the one of its step and attempt, if we keep it. The drones
    returned are marked in that round's `notices_sent`. Our own reveal is never
    relayed: we know what we sent, and nobody can forge our signature."""
    h = decide.header
    r = next((r for r in rounds if r is not None and r.step == h.step), None)
    if r is None or r.attempt != h.attempt:
        return []
    due = []
    for drone in r.seen_differently(decide.seen, h.sender, me):
        if drone not in r.notices_sent:
            r.notices_sent.add(drone)
            due.append((drone, r.reveals[drone][1]))
    return due


def take(
    node: Node, message: Message, envelope: bytes, *, as_input: bool
) -> list[ev.Action] | None:
    """Record a message for `node` (`note`). None: it goes on. Otherwise it stops
    here, with the actions that follow: none for a duplicate (counted), the proof and
    the exclusion for an equivocation."""
    seen = note(node.records, message, envelope, as_input=as_input)
    if seen is None:
        return None
    if isinstance(seen, Reason):
        node.rejections[seen] += 1
        return []
    h = header(node.params.mission_id, seen.step, node.attempt, node.me)
    proof = ev.Publish(Evidence(h, seen.accused, (seen.first, seen.second)))
    return [proof, *exclude(node, seen.accused, "equivocation")]


def relay(node: Node, decide: Decide) -> list[ev.Action]:
    """Conflict notices for the reveals `decide` saw differently (`notices_due`)."""
    h = header(node.params.mission_id, node.step, node.attempt, node.me)
    due = notices_due((node.round, node.left_round), decide, node.me)
    return [ev.Publish(Evidence(h, drone, (envelope,))) for drone, envelope in due]


def strike(node: Node, drone: DroneId) -> list[ev.Action]:
    """One strike against `drone`; at the limit, it is excluded."""
    node.strikes[drone] += 1
    if node.strikes[drone] >= node.params.strike_limit:
        return exclude(node, drone, "strikes")
    return []


def exclude(node: Node, drone: DroneId, reason: str) -> list[ev.Action]:
    """Exclude `drone` (never ourselves); Excluded the first time."""
    if drone in node.excluded or drone == node.me:
        return []
    node.excluded.add(drone)
    return [ev.Excluded(drone, reason)]
