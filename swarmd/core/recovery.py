"""Getting lost messages back: vouched commitments, asks and their answers.

A lost message used to be gone for good: the drone that missed a peer's Commit or
Reveal solved with one report fewer, and at the full fault budget one report is
often all the margin there is. Two mechanisms bring them back, and neither adds a
message while nothing is lost.

Commitments are vouched for, never resent. A Commit accepted after our commit set
froze would let a liar commit once it has seen honest reveals, which is exactly what
commit-reveal forbids. So every Reveal says which commit set its sender froze (a
bitmap and a digest over those commitments, `messages.frozen_set_digest`). A reveal
whose commitment we lost is held (`Round.unvouched`): its own position and nonce
give the commitment it claims to open, and once f_s + 1 revealers froze with exactly
that commitment (their digest, recomputed from ours plus the claimed one, matches),
at least one of them is honest and held it before it froze. That is the guarantee a
commitment received directly has, so the reveal is accepted like any other.

Reveals and Decides are asked for. A drone that is still missing the reveal of a
member that committed (by our set, or listed in a revealer's), or the decisions of
its peers while it waits to adopt, publishes an `Ask` naming them, at most MAX_ASKS
times an attempt and phase, each ASK_SHARE of the phase's deadline after the last ask and
after the attempt's last news (what still trickles in is late, not lost). Two kinds of
drone answer:

- The named drone sends its own message again, byte-identical (encoding is canonical
  and Ed25519 deterministic), so it is a duplicate to whoever has it, never an
  equivocation, and it was published already, so an ask reveals nothing before its
  time.
- From an asker's second ask of the attempt on, RELAYS_PER_ASK other drones, drawn
  afresh for every ask (`relayers`), quote their signed copy of it in an `Evidence`
  (`relay_copies`). Links lose in bursts: the link
  that lost the message is likely to lose the owner's answer too, while a third
  drone's link is another link. The asker verifies the quoted envelope by its
  owner's signature, exactly like a direct one, and takes it as input
  (`usable_copy`); only Reveals and Decides of the attempt are ever taken so, never a
  Commit, so a relay is no way around commit-reveal, and two different copies of one
  slot are a proof of equivocation whichever way each came.

Each drone answers one asker at most MAX_ASKS times per step and attempt, and sends one
message (its own, or its copy of a peer's) at most once per RESEND_GAP_S, so a liar's
asks cannot make it flood the swarm.
"""

from __future__ import annotations

import hashlib
import struct
from typing import TYPE_CHECKING

from swarmd.core import events as ev
from swarmd.core import evidence
from swarmd.core.messages import (
    Ask,
    Decide,
    DroneId,
    Evidence,
    Header,
    Message,
    MessageKind,
    Reveal,
    bitmap_ids,
    frozen_set_digest,
    id_bitmap,
)
from swarmd.core.phases import Phase
from swarmd.core.placement import Placement
from swarmd.core.reasons import Reason
from swarmd.core.round import Round, header

if TYPE_CHECKING:
    from swarmd.core.node import Node

MAX_ASKS = 3  # asks per attempt and phase
ASKS_PER_ATTEMPT = 2 * MAX_ASKS  # asks answered per asker, step and attempt (two phases ask)
RELAYS_PER_ASK = 2  # drones that quote their copy of each message asked for
ASK_SHARE = 0.2  # asks go out this share of the phase's deadline apart (1 s by default)
RESEND_GAP_S = 0.25  # one message is sent again at most this often (it is broadcast)
_RELAY_SEED = struct.Struct(">qqqqq")  # step, attempt, asker, owner, nth ask
REVEAL, DECIDE = MessageKind.REVEAL, MessageKind.DECIDE
ResentSlot = tuple[int, int, MessageKind, DroneId]  # step, attempt, kind, whose message


# ---- commitments, by vouching ---------------------------------------------------------


def own_frozen(r: Round) -> tuple[bytes, bytes]:
    """(bitmap, digest) of the commit set we froze, for our Reveal."""
    return _own_bitmap(r), frozen_set_digest(r.commits)


def note_voucher(node: Node, reveal: Reveal) -> None:
    """Remember what the sender of `reveal` froze, and whom it lists that we lack."""
    r = node.round
    if not reveal.frozen or reveal.header.sender in r.vouchers:
        return
    r.vouchers[reveal.header.sender] = (reveal.frozen, reveal.frozen_digest)
    if reveal.frozen != _own_bitmap(r):
        for drone in bitmap_ids(reveal.frozen):
            if drone not in r.commits and drone != node.me:
                r.listed[drone] += 1


def vouch(node: Node) -> list[tuple[Reveal, bytes]]:
    """The held reveals that enough revealers now vouch for: their commitments move to
    `Round.vouched`, and the reveals are returned for the node to accept."""
    r = node.round
    if not r.unvouched:
        return []
    claimed = {sender: held[2] for sender, held in r.unvouched.items()}
    known = {**r.commits, **r.vouched, **claimed}
    support = dict.fromkeys(claimed, 0)
    for voucher, (bitmap, digest) in r.vouchers.items():
        if voucher in node.excluded:
            continue
        if voucher not in r.verdicts:
            listed = bitmap_ids(bitmap)
            if any(d not in known for d in listed):
                continue  # we cannot check it yet
            # Final: every commitment it lists is known now, and none of them changes.
            matched = frozen_set_digest({d: known[d] for d in listed}) == digest
            r.verdicts[voucher] = tuple(listed) if matched else ()
        for drone in r.verdicts[voucher]:
            if drone in support:
                support[drone] += 1
    needed = node.params.fault_budget_at(node.step, len(node.members)) + 1
    accepted = []
    for drone, count in support.items():
        if count >= needed:
            r.vouched[drone] = claimed[drone]
            reveal, envelope, _ = r.unvouched.pop(drone)
            accepted.append((reveal, envelope))
    return accepted


def _own_bitmap(r: Round) -> bytes:
    # Most revealers froze exactly what we froze: one comparison says so. Our set is
    # fixed once frozen (vouched commitments are kept apart), so it is built once.
    if r.frozen_bitmap is None:
        r.frozen_bitmap = id_bitmap(r.commits)
    return r.frozen_bitmap


# ---- asks -----------------------------------------------------------------------------


def missing(node: Node) -> tuple[tuple[DroneId, ...], tuple[DroneId, ...]]:
    """(reveals, decides) we would ask for now: in REVEAL, the reveals of committed
    members we lack; in DECIDE, the decisions of members that neither decided to our
    knowledge nor abstained. Empty outside those phases, in plain mode's REVEAL (whose
    collection waits for members still flying), and before our own reveal is out."""
    r, members = node.round, node.members
    if node.phase is Phase.REVEAL and node.params.commit_reveal and r.frozen:
        if r.reporting and not r.revealed:
            return (), ()
        committed = set(r.commits) | set(r.vouched) | set(r.listed)
        lacking = committed - set(r.reveals) - set(r.unvouched) - r.withdrawn
        return tuple(sorted(d for d in lacking if d in members and d != node.me)), ()
    if node.phase is Phase.DECIDE:
        unheard = members - set(node.decisions) - r.abstained - {node.me}
        return (), tuple(sorted(unheard))
    return (), ()


def ask_due_at(node: Node) -> float | None:
    """When our next ask falls due (None: all MAX_ASKS of this phase have): a gap after
    the latest of the phase's start, our last ask and the attempt's last news from a
    peer (`Round.news_at`). What still trickles in is late, not lost: on a loaded
    machine at n = 50 a phase's fan-in outlasts the first gap, and asking then made
    every drone ask, answer and relay (650-890 frames a step against 150). Whether
    anything is missing is only asked when the ask falls due (`ask`): in REVEAL
    something always is until the phase ends, and the check costs a pass over the
    members."""
    r, p = node.round, node.params
    sent = r.asks_sent[node.phase.value]
    if sent >= MAX_ASKS:
        return None
    if node.phase is Phase.REVEAL and r.frozen_at is not None:
        start, gap = r.frozen_at + p.reveal_delay_s, ASK_SHARE * p.reveal_timeout_s
    elif node.phase is Phase.DECIDE:
        start, gap = node.phase_since, ASK_SHARE * p.decide_timeout_s
    else:
        return None
    return max(t for t in (start, r.asked_at, r.news_at) if t is not None) + gap


def ask(node: Node, now: float) -> list[ev.Action]:
    """The ask that fell due: an Ask for what is missing now (nothing if nothing is)."""
    asking_in = node.phase.value
    node.round.asks_sent[asking_in] += 1  # the slot is used, whether or not we ask
    node.round.asked_at = now
    reveals, decides = missing(node)
    if not reveals and not decides:
        return []
    node.recovery["asks_sent"] += 1
    h = header(node.params.mission_id, node.step, node.attempt, node.me)
    return [ev.Publish(Ask(h, reveals, decides))]


# ---- answers --------------------------------------------------------------------------


def answer(node: Node, request: Ask, now: float) -> list[ev.Action]:
    """What we send for `request`: our own Reveal and Decide of its step and attempt,
    if it names us and we published them, and our copies of the named peers' where we
    are among the ask's relayers (see the module docstring)."""
    h = request.header
    asked = (h.sender, h.step, h.attempt)
    nth = node.answered[asked]
    if nth >= ASKS_PER_ATTEMPT:
        return []  # this asker has had its answers for this attempt
    node.answered[asked] += 1
    out: list[ev.Action] = []
    if node.me in request.reveals:
        own = _own_reveal(node, h.step, h.attempt)
        if own is not None and _may_resend(node, (h.step, h.attempt, REVEAL, node.me), now):
            out.append(ev.Publish(own))
    if node.me in request.decides:
        decision = node.left_decision
        if decision is not None and decision.header.step == h.step:
            decide = decision.decide
            if _may_resend(node, (h.step, decide.header.attempt, DECIDE, node.me), now):
                decision.sent = True
                out.append(ev.Publish(decide))
    node.recovery["answers_sent"] += len(out)
    relayed = relay_copies(node, request, nth, now)
    node.recovery["copies_relayed"] += len(relayed)
    return out + relayed


def relayers(roster: frozenset[DroneId], ask: Header, owner: DroneId, nth: int) -> list[DroneId]:
    """The RELAYS_PER_ASK drones that quote `owner`'s message for the `nth` ask (from 0)
    its sender made in `ask`'s step and attempt. Every drone draws the same ones from
    those facts alone, a fresh draw for every ask (a silent liar drawn once is not
    drawn for good), and never the asker or the owner."""
    seed = _RELAY_SEED.pack(ask.step, ask.attempt, ask.sender, owner, nth)
    candidates = sorted(roster - {ask.sender, owner})
    rank = {d: hashlib.blake2b(seed + bytes((d,)), digest_size=8).digest() for d in candidates}
    return sorted(candidates, key=rank.__getitem__)[:RELAYS_PER_ASK]


def relay_copies(node: Node, request: Ask, nth: int, now: float) -> list[ev.Action]:
    """An Evidence quoting our copy of each named peer's message, for the peers whose
    relayers for this ask include us. It carries the asked step and attempt, so that
    the asker places it where the copy belongs."""
    h, me = request.header, node.me
    out: list[ev.Action] = []
    if nth == 0:
        return out  # the owner alone answers a first ask; relays mend what that did not
    wanted = [(d, REVEAL) for d in request.reveals] + [(d, DECIDE) for d in request.decides]
    for owner, kind in wanted:
        if owner == me or me not in relayers(node.params.roster, h, owner, nth):
            continue
        held = _held_copy(node, owner, h, kind)
        if held is None:
            continue
        if not _may_resend(node, (h.step, held.message.header.attempt, kind, owner), now):
            continue
        quoted = header(node.params.mission_id, h.step, h.attempt, me)
        out.append(ev.Publish(Evidence(quoted, owner, (held.envelope,))))
    return out


def usable_copy(message: Message, where: Placement | Reason) -> bool:
    """Whether a copy quoted in someone's Evidence is taken as input, like a direct
    delivery: a Reveal of the step and attempt we are in, or a Decide of the step (a
    relay's answer to an ask). Anything else quoted is only ever evidence."""
    return where is Placement.NOW and isinstance(message, Reveal | Decide)


def _held_copy(
    node: Node, owner: DroneId, ask: Header, kind: MessageKind
) -> evidence.Record | None:
    """The signed envelope of `owner`'s message of `kind` we took in for the asked step
    (and, for a Reveal, attempt; a Decide of any attempt decides the step)."""
    if kind is REVEAL:
        return node.records.get((owner, ask.step, ask.attempt, kind))
    for attempt in range(node.params.max_retries + 1):
        record = node.records.get((owner, ask.step, attempt, kind))
        if record is not None:
            return record
    return None


def _own_reveal(node: Node, step: int, attempt: int) -> Reveal | None:
    for r in (node.round, node.left_round):
        if r is not None and r.step == step and r.attempt == attempt:
            return r.own_reveal
    return None


def _may_resend(node: Node, message: ResentSlot, now: float) -> bool:
    """At most once per RESEND_GAP_S per message, ours or a peer's we relay: a resend
    is broadcast, so it reaches every asker."""
    last = node.resent_at.get(message)
    if last is not None and now - last < RESEND_GAP_S:
        return False
    node.resent_at[message] = now
    return True
