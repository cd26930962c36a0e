"""Field checks and per-phase body schemas for `swarmd.codec` (see its docstring).

Every check raises `Reject(reason)`; the codec's public entry points turn that into
`PeerMisbehaved` (input from a peer) or `ValueError` (a message we were about to send).
Nothing here is public API outside the codec. `Reason` lives in `swarmd.core.reasons`
(every layer counts refusals by it) and is re-exported here and by `swarmd.codec`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Container, Sequence
from dataclasses import dataclass
from operator import index
from typing import NamedTuple, NoReturn, assert_never, cast

from swarmd.core.messages import (
    DIGEST_BYTES,
    FROZEN_DIGEST_BYTES,
    NONCE_BYTES,
    SEEN_ENTRY_BYTES,
    Abstain,
    Ask,
    Commit,
    Decide,
    DroneId,
    Evidence,
    Header,
    Message,
    MessageKind,
    Reveal,
    Withdraw,
)
from swarmd.core.reasons import Reason as Reason  # noqa: PLC0414 - re-exported for the codec

MAX_DRONES = 256
MAX_MESSAGE_BYTES = 4096  # any envelope but an Evidence (see swarmd.codec)
MAX_TEXT_BYTES = 64  # mission ids and withdraw/abstain reasons
MAX_COUNTER = 2**32 - 1  # steps and attempts; far above any mission, far below int64
MAX_COORD_M = 1e7  # |ENU coordinate|; beyond this a point is nonsense and squares overflow


class Reject(Exception):  # noqa: N818 - a signal inside the codec, never escapes it
    """A check failed. The public entry points turn it into PeerMisbehaved or ValueError."""

    def __init__(self, reason: Reason) -> None:
        super().__init__(reason)
        self.reason = reason


def reject(reason: Reason) -> NoReturn:
    raise Reject(reason)


# --- scalar checks -------------------------------------------------------------------------
# `type(x) is int`, never isinstance: msgpack true/false arrive as bool, and bool is an int.


def int_in(value: object, low: int, high: int) -> int:
    if type(value) is not int:
        reject(Reason.WRONG_TYPE)
    if not low <= value <= high:
        reject(Reason.BAD_FIELD)
    return value


def as_list(value: object) -> list[object]:
    if type(value) is not list:
        reject(Reason.WRONG_TYPE)
    return value


def blob(value: object, sizes: Container[int]) -> bytes:
    if type(value) is not bytes:
        reject(Reason.WRONG_TYPE)
    if len(value) not in sizes:
        reject(Reason.BAD_FIELD)
    return value


def text(value: object) -> str:
    if type(value) is not str:
        reject(Reason.WRONG_TYPE)
    # Printable only: these strings end up in logs and tables, so no control characters.
    if len(value.encode()) > MAX_TEXT_BYTES or not value.isprintable():
        reject(Reason.BAD_FIELD)
    return value


def distinct(values: Sequence[object]) -> None:
    if len(set(values)) != len(values):
        reject(Reason.BAD_FIELD)


@dataclass(frozen=True)
class Rules:
    """What the body checks need to know about the mission."""

    dims: tuple[int, ...]  # allowed vector lengths
    roster: int  # drone ids are 0 .. roster - 1
    nonce_sizes: tuple[int, ...]

    def vector(self, value: object) -> tuple[float, ...]:
        items = as_list(value)
        if len(items) not in self.dims:
            reject(Reason.WRONG_DIMENSION)
        # Plain loops, not any()/all() over generators: every Reveal and Decide has a
        # vector, and for three coordinates the generators cost more than the checks.
        for x in items:
            if type(x) is not float:
                reject(Reason.WRONG_TYPE)
        floats = cast(list[float], items)
        # One comparison per coordinate in the common case: NaN fails it, and so do
        # the infinities, which is all the other checks need to tell apart.
        for x in floats:
            if not -MAX_COORD_M <= x <= MAX_COORD_M:
                if not all(math.isfinite(y) for y in floats):
                    reject(Reason.NON_FINITE)
                reject(Reason.BAD_FIELD)
        return tuple(floats)

    def drone(self, value: object) -> DroneId:
        return DroneId(int_in(value, 0, self.roster - 1))

    def drones(self, value: object) -> tuple[DroneId, ...]:
        return cast(tuple[DroneId, ...], tuple(self.ids(value)))

    def seen(self, value: object) -> bytes:
        if type(value) is not bytes:
            reject(Reason.WRONG_TYPE)
        if len(value) % SEEN_ENTRY_BYTES:
            reject(Reason.BAD_FIELD)
        self.ids(value[::SEEN_ENTRY_BYTES])
        return value

    def bitmap(self, value: object) -> bytes:
        """`value` if it is an `id_bitmap` of roster ids: no bit at or past the roster
        size, and no trailing zero byte (so one set has one encoding)."""
        if type(value) is not bytes:
            reject(Reason.WRONG_TYPE)
        size = (self.roster + 7) // 8
        if len(value) > size or (value and value[-1] == 0):
            reject(Reason.BAD_FIELD)
        if len(value) == size and self.roster % 8 and value[-1] >> (self.roster % 8):
            reject(Reason.BAD_FIELD)  # a bit past the last roster id
        return value

    def ids(self, value: object) -> bytes:
        """`value` if it is a bin of distinct roster ids, one byte each."""
        # Id lists travel as bin, one byte per id (MAX_DRONES = 256): every check below
        # runs in C. A Decide at n = 100 carries three such lists, and as msgpack arrays of
        # ints and pairs its checks cost more than the MAC and the rest of the decode.
        if type(value) is not bytes:
            reject(Reason.WRONG_TYPE)
        if value.translate(None, _ROSTER_IDS[self.roster]):  # an id left: not in the roster
            reject(Reason.BAD_FIELD)
        distinct(value)
        return value


_ROSTER_IDS = [bytes(range(roster)) for roster in range(MAX_DRONES + 1)]  # by roster size


# What `encode` can check without a manifest: any supported dimension, the largest roster.
LOCAL_RULES = Rules(dims=(2, 3), roster=MAX_DRONES, nonce_sizes=(0, NONCE_BYTES))

# --- bodies --------------------------------------------------------------------------------

Body = dict[str, object]


def _commit(header: Header, body: Body, rules: Rules) -> Commit:
    return Commit(header, blob(body["h"], (DIGEST_BYTES,)))


def _reveal(header: Header, body: Body, rules: Rules) -> Reveal:
    position, nonce = rules.vector(body["p"]), blob(body["n"], rules.nonce_sizes)
    frozen, digest = rules.bitmap(body["c"]), blob(body["x"], (0, FROZEN_DIGEST_BYTES))
    if bool(frozen) != bool(digest):
        reject(Reason.BAD_FIELD)  # a commit set and its digest come together or not at all
    return Reveal(header, position, nonce, frozen, digest)


def _withdraw(header: Header, body: Body, rules: Rules) -> Withdraw:
    return Withdraw(header, text(body["r"]))


def _decide(header: Header, body: Body, rules: Rules) -> Decide:
    waypoint = rules.vector(body["q"])
    inliers, outliers = body["i"], body["o"]
    if type(inliers) is not bytes or type(outliers) is not bytes:
        reject(Reason.WRONG_TYPE)
    rules.ids(inliers + outliers)  # in the roster, and no id twice, in one list or both
    ids = cast(tuple[DroneId, ...], tuple(inliers)), cast(tuple[DroneId, ...], tuple(outliers))
    return Decide(header, waypoint, *ids, rules.seen(body["s"]))


def _abstain(header: Header, body: Body, rules: Rules) -> Abstain:
    return Abstain(header, text(body["r"]))


def _evidence(header: Header, body: Body, rules: Rules) -> Evidence:
    accused = rules.drone(body["a"])
    quoted = as_list(body["e"])
    if len(quoted) not in (1, 2):
        reject(Reason.BAD_FIELD)
    envelopes = tuple(blob(e, range(1, MAX_MESSAGE_BYTES + 1)) for e in quoted)
    distinct(envelopes)
    # The envelopes are verified on demand (`open_notice`, `open_proof`), not here: most
    # receivers only relay or count evidence, and each check costs two signature checks.
    return Evidence(header, accused, envelopes)


def _ask(header: Header, body: Body, rules: Rules) -> Ask:
    reveals, decides = body["r"], body["d"]
    ids = cast(tuple[DroneId, ...], tuple(rules.ids(reveals)))
    return Ask(header, ids, cast(tuple[DroneId, ...], tuple(rules.ids(decides))))


class Schema(NamedTuple):
    keys: tuple[str, ...]  # in wire order; `encode` writes them in exactly this order
    build: Callable[[Header, Body, Rules], Message]


SCHEMAS: dict[MessageKind, Schema] = {
    MessageKind.COMMIT: Schema(("h",), _commit),
    MessageKind.REVEAL: Schema(("p", "n", "c", "x"), _reveal),
    MessageKind.WITHDRAW: Schema(("r",), _withdraw),
    MessageKind.DECIDE: Schema(("q", "i", "o", "s"), _decide),
    MessageKind.ABSTAIN: Schema(("r",), _abstain),
    MessageKind.EVIDENCE: Schema(("a", "e"), _evidence),
    MessageKind.ASK: Schema(("r", "d"), _ask),
}


def wire_body(message: Message) -> Body:
    """The body map of `message`, keys in `SCHEMAS` order."""
    # index()/float()/bytes(): numpy scalars and bytearrays pack as msgpack ints/floats/bin.
    match message:
        case Commit():
            return {"h": bytes(message.digest)}
        case Reveal():
            return {
                "p": _floats(message.pos_enu_m),
                "n": bytes(message.nonce),
                "c": bytes(message.frozen),
                "x": bytes(message.frozen_digest),
            }
        case Withdraw() | Abstain():
            return {"r": message.reason}
        case Decide():
            return {
                "q": _floats(message.waypoint_enu_m),
                "i": _ids(message.inliers),
                "o": _ids(message.outliers),
                "s": bytes(message.seen),
            }
        case Evidence():
            return {"a": index(message.accused), "e": [bytes(e) for e in message.envelopes]}
        case Ask():
            return {"r": _ids(message.reveals), "d": _ids(message.decides)}
        case _:
            assert_never(message)


def _ids(ids: Sequence[int]) -> bytes:
    values = [index(d) for d in ids]
    if not all(0 <= d < MAX_DRONES for d in values):
        raise ValueError(f"cannot encode a drone id outside 0 .. {MAX_DRONES - 1}")
    return bytes(values)


def _floats(vector: Sequence[float]) -> list[float]:
    return [float(x) for x in vector]
