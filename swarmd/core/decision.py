"""Our own decision for a step, held back until someone needs it.

A drone that decided needs nobody's Decide, so only abstainers (to adopt) and the
equivocation check (`swarmd.core.evidence`) read them, and the check runs once the
reader is at its next point anyway. Sent at once, the N Decides of a step would be a
second all-to-all fan-in competing for the CPU and the links with the Reveals and
solves of the peers still deciding; held, they go out while the swarm flies. So the
Decide goes out at the first of: a peer abstains in that step (`answer`), we stop
flying to the next point (`release`, an action of every transition out of FLY), or
the step was the last (`answer`, at once).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

from swarmd.core.geometry import Solution
from swarmd.core.messages import Decide, DroneId, Header, pack_seen
from swarmd.core.round import Round


@dataclass
class OwnDecision:
    """Our decision for the step we left: whether its Decide is out, and which
    attempts' abstentions it has answered.

    The Decide itself is built when first asked for: its `seen` digests every reveal
    envelope of the round (a hash each, 99 at n = 100), and nobody needs it before it
    is released, which is after the step's decisions."""

    header: Header
    waypoint_enu_m: tuple[float, ...]
    inliers: tuple[DroneId, ...]
    outliers: tuple[DroneId, ...]
    reporters: tuple[DroneId, ...]  # whose reveals we used, ourselves included
    round: Round
    sent: bool = False
    answered: set[int] = field(default_factory=set)

    @functools.cached_property
    def decide(self) -> Decide:
        me, r = self.header.sender, self.round
        seen = pack_seen((d, r.reveal_digest(d) or b"") for d in self.reporters if d != me)
        return Decide(self.header, self.waypoint_enu_m, self.inliers, self.outliers, seen)

    def release(self) -> Decide | None:
        """The Decide to send now, unless it went out already."""
        if self.sent:
            return None
        self.sent = True
        return self.decide

    def answer(self, attempt: int) -> Decide | None:
        """The Decide to send for a peer that found no decision in `attempt`: again if
        it went out already (it may be what the peer lost), but once per attempt, so
        that a liar's abstentions cannot make us flood the swarm. A resend is
        byte-identical: a duplicate, not a lie."""
        if attempt in self.answered:
            return None
        self.answered.add(attempt)
        self.sent = True
        return self.decide


def own_decision(
    solution: Solution, reporters: list[DroneId], header: Header, round_: Round
) -> OwnDecision:
    """Our decision from a solution over the reveals of `reporters` (in solver order)."""
    return OwnDecision(
        header,
        tuple(float(x) for x in solution.waypoint),
        tuple(reporters[i] for i in solution.inliers),
        tuple(reporters[i] for i in solution.outliers),
        tuple(reporters),
        round_,
    )


@dataclass(frozen=True)
class StepEnd:
    """How a drone leaves a step: the waypoint it follows, and whose decision that is."""

    waypoint_enu_m: tuple[float, ...]
    inliers: tuple[DroneId, ...] = ()
    outliers: tuple[DroneId, ...] = ()
    own: OwnDecision | None = None  # None: adopted from peers' decisions

    @property
    def adopted(self) -> bool:
        return self.own is None
