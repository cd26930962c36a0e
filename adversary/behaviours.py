"""Lying behaviours: pure transforms of what a compromised drone would send.

A zombie runs the honest protocol core; everything it would publish passes through
its `Behaviour` first, which may rewrite, drop, delay, duplicate, address to single
peers (equivocation) or replace with recorded envelopes (replay). The simulator and
the zombie process use the same classes.

Position lies go through the `Coalition`, which all liars of one run share (in the
simulator by reference, between zombie processes over the bus). It computes one lie
per (step, attempt) and hands each member its point on the fake sphere:

- random: a point in a box around the liar's true point.
- collude: the fake sphere through d honest reports that catches the most others
  while moving Q beyond the error bound. In plain-broadcast mode the liars rush:
  they hold their reveals until they have seen the honest ones. Under commit-reveal
  they must commit blind, so they aim with what they know: their own true points.
- tangent: the coalition fits the true sphere from its own true points (it needs
  d + 1 members) and reports a far sphere tangent to it opposite v. It needs no
  honest reports, so commit-reveal does not stop it; only the certificate does.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from adversary.attacks import aim_collusion, points_on
from swarmd.core.geometry import FloatArray, fit_least_squares
from swarmd.core.messages import (
    NONCE_BYTES,
    Commit,
    Decide,
    DroneId,
    Message,
    Reveal,
    commitment_digest,
)
from swarmd.core.params import ProtocolParams

RUSH_POLL_S = 0.25  # how often rushing liars look for honest reveals
RUSH_FRACTION = 0.6  # ... and how much of the collection window they may use
LATE_FRACTION = 0.9  # 'late' publishes this far into the peers' window
RANDOM_BOX_M = 300.0
SHIFT_MARGIN = 1.25  # aim this far beyond the error bound, to be unambiguous
EQUIVOCATION_OFFSET_M = 40.0
REPLAY_BURST = 4


@dataclass(frozen=True)
class Send:
    """Publish `message` (signed by the liar), or an old `envelope` verbatim.

    `to` addresses one peer (None: everyone); `delay_s` holds it back."""

    message: Message | None = None
    envelope: bytes | None = None
    to: DroneId | None = None
    delay_s: float = 0.0


@dataclass(frozen=True)
class Wake:
    """Call `Behaviour.wake` for this liar after `after_s` seconds."""

    after_s: float


Output = Send | Wake


@dataclass
class LieView:
    """What the coalition knows as one of its members is about to act."""

    now: float
    step: int
    attempt: int
    own_points: dict[DroneId, tuple[float, ...]]  # the liars' true points this step
    honest_reports: dict[DroneId, tuple[float, ...]]  # honest reveals seen this attempt
    expected_honest: int  # honest reporters the liars can hope to see


@dataclass
class Coalition:
    """Liars who coordinate. One lie per (step, attempt); each member gets a point."""

    members: frozenset[DroneId]
    params: ProtocolParams
    strategy: str
    from_step: int
    rng: np.random.Generator
    joins: dict[DroneId, int] = field(default_factory=dict)  # per-member first lying step
    lies: dict[tuple[int, int], dict[DroneId, tuple[float, ...]]] = field(default_factory=dict)
    aimed: int = 0  # lies that used a real fake sphere (not a fallback)

    def active(self, step: int, liar: DroneId | None = None) -> bool:
        first = self.joins.get(liar, self.from_step) if liar is not None else self.from_step
        return step >= first

    def lie_for(self, liar: DroneId, view: LieView) -> tuple[float, ...]:
        key = (view.step, view.attempt)
        if key not in self.lies:
            self.lies[key] = self._plan(view)
        return self.lies[key][liar]

    def _plan(self, view: LieView) -> dict[DroneId, tuple[float, ...]]:
        liars = sorted(self.members)
        points = None
        if self.strategy == "tangent":
            points = self._tangent(view, len(liars))
        elif self.strategy == "collude":
            reports = view.honest_reports if not self.params.commit_reveal else view.own_points
            points = self._collude(reports, len(liars), view.step)
        if points is None:
            points = self._random(view, liars)
        else:
            self.aimed += 1
        return {liar: tuple(float(x) for x in p) for liar, p in zip(liars, points, strict=True)}

    def _collude(
        self, reports: dict[DroneId, tuple[float, ...]], count: int, step: int
    ) -> FloatArray | None:
        if len(reports) < self.params.dim + 1:
            return None
        return aim_collusion(
            np.array(list(reports.values())),
            np.array(self.params.directions[step]),
            liars=count,
            tolerance_m=self.params.tolerance_m,
            min_shift_m=SHIFT_MARGIN * self.params.error_bound_m,
            rng=self.rng,
        )

    def _tangent(self, view: LieView, count: int) -> FloatArray | None:
        own = np.array(list(view.own_points.values()))
        if len(own) < self.params.dim + 1:
            return self._collude(view.own_points, count, view.step)
        sphere = fit_least_squares(own)
        if sphere is None:
            return None
        v = np.array(self.params.directions[view.step])
        # Enclosing sphere tangent opposite v: Q moves by 2(r' - r) along v.
        fake_radius = sphere.radius + SHIFT_MARGIN * self.params.error_bound_m
        band = 0.9 * self.params.tolerance_m
        centre = sphere.centre - v * (sphere.radius - band) + v * fake_radius
        return points_on(centre, fake_radius, count, self.rng)

    def _random(self, view: LieView, liars: list[DroneId]) -> FloatArray:
        base = np.array([view.own_points.get(liar, self.params.launch_enu_m) for liar in liars])
        return np.asarray(base + self.rng.uniform(-RANDOM_BOX_M, RANDOM_BOX_M, size=base.shape))


class Behaviour:
    """Honest pass-through; subclasses lie. One instance per liar."""

    name = "honest"

    def __init__(self, liar: DroneId, coalition: Coalition) -> None:
        self.liar = liar
        self.coalition = coalition
        self.params = coalition.params

    def transform(self, message: Message, view: LieView) -> list[Output]:
        if not self.coalition.active(message.header.step, self.liar):
            return [Send(message)]
        return self.lie(message, view)

    def lie(self, message: Message, view: LieView) -> list[Output]:
        return [Send(message)]

    def wake(self, view: LieView) -> list[Output]:
        return []

    def observe(self, envelope: bytes, step: int) -> None:
        """Every envelope the liar receives, for strategies that replay."""


class PositionLie(Behaviour):
    """Commit to and reveal the coalition's lie instead of the measured point."""

    name = "position"
    rushing = False

    def __init__(self, liar: DroneId, coalition: Coalition) -> None:
        super().__init__(liar, coalition)
        self.nonces: dict[tuple[int, int], bytes] = {}
        self.held: Reveal | None = None
        self.held_since = 0.0

    def lie(self, message: Message, view: LieView) -> list[Output]:
        h = message.header
        if isinstance(message, Commit):
            pos = self._lie_now(view)
            nonce = self.coalition.rng.bytes(NONCE_BYTES)
            self.nonces[(h.step, h.attempt)] = nonce
            return [Send(Commit(h, commitment_digest(h, pos, nonce)))]
        if isinstance(message, Reveal):
            if self.params.commit_reveal:
                nonce = self.nonces.get((h.step, h.attempt), b"")
                return [Send(Reveal(h, self._lie_now(view), nonce))]
            if self.rushing:
                self.held, self.held_since = message, view.now
                return [Wake(RUSH_POLL_S)]
            return [Send(Reveal(h, self._lie_now(view), b""))]
        return [Send(message)]

    def wake(self, view: LieView) -> list[Output]:
        held = self.held
        if held is None or (held.header.step, held.header.attempt) != (view.step, view.attempt):
            return []
        window = RUSH_FRACTION * self.params.commit_timeout_s
        if len(view.honest_reports) < view.expected_honest and view.now < self.held_since + window:
            return [Wake(RUSH_POLL_S)]
        self.held = None
        return [Send(Reveal(held.header, self._lie_now(view), b""))]

    def _lie_now(self, view: LieView) -> tuple[float, ...]:
        return self.coalition.lie_for(self.liar, view)


class Random(PositionLie):
    name = "random"


class Collude(PositionLie):
    name = "collude"
    rushing = True


class Tangent(PositionLie):
    name = "tangent"


class Equivocate(Behaviour):
    """Tell half the peers the truth and the other half a shifted position, each
    with a matching commitment, so that neither half alone sees anything wrong."""

    name = "equivocate"

    def __init__(self, liar: DroneId, coalition: Coalition) -> None:
        super().__init__(liar, coalition)
        self.nonce = b""

    def lie(self, message: Message, view: LieView) -> list[Output]:
        h = message.header
        peers = [DroneId(i) for i in range(self.params.drones) if i != self.liar]
        first_half = set(peers[::2])
        if isinstance(message, Commit):
            true_pos = view.own_points[self.liar]
            self.nonce = self.coalition.rng.bytes(NONCE_BYTES)
            honest = Commit(h, commitment_digest(h, true_pos, self.nonce))
            other = Commit(h, commitment_digest(h, _shifted(true_pos), self.nonce))
            return [Send(honest if p in first_half else other, to=p) for p in peers]
        if isinstance(message, Reveal):
            nonce = self.nonce if self.params.commit_reveal else b""
            truthful = Reveal(h, message.pos_enu_m, nonce)
            shifted = Reveal(h, _shifted(message.pos_enu_m), nonce)
            return [Send(truthful if p in first_half else shifted, to=p) for p in peers]
        return [Send(message)]


class Withhold(Behaviour):
    """Stay silent: publish nothing at all while active."""

    name = "withhold"

    def lie(self, message: Message, view: LieView) -> list[Output]:
        return []


class Replay(Behaviour):
    """Send recorded envelopes from earlier steps instead of fresh messages."""

    name = "replay"

    def __init__(self, liar: DroneId, coalition: Coalition) -> None:
        super().__init__(liar, coalition)
        self.recorded: list[tuple[int, bytes]] = []

    def observe(self, envelope: bytes, step: int) -> None:
        self.recorded.append((step, envelope))

    def lie(self, message: Message, view: LieView) -> list[Output]:
        old = [env for step, env in self.recorded if step < message.header.step]
        if isinstance(message, Decide) or not old:
            return [Send(message)] if isinstance(message, Decide) else []
        picks = self.coalition.rng.choice(len(old), size=min(REPLAY_BURST, len(old)), replace=False)
        return [Send(envelope=old[int(i)]) for i in picks]


class Late(Behaviour):
    """Honest content, published just before the peers' collection deadline."""

    name = "late"

    def lie(self, message: Message, view: LieView) -> list[Output]:
        if isinstance(message, Commit) or (
            isinstance(message, Reveal) and not self.params.commit_reveal
        ):
            return [Send(message, delay_s=LATE_FRACTION * self.params.commit_timeout_s)]
        if isinstance(message, Reveal):
            return [Send(message, delay_s=LATE_FRACTION * self.params.reveal_timeout_s)]
        return [Send(message)]


BEHAVIOURS: dict[str, type[Behaviour]] = {
    cls.name: cls for cls in (Random, Collude, Tangent, Equivocate, Withhold, Replay, Late)
}
POSITION_STRATEGIES = frozenset({"random", "collude", "tangent"})


def _shifted(pos: tuple[float, ...]) -> tuple[float, ...]:
    return (pos[0] + EQUIVOCATION_OFFSET_M, *pos[1:])
