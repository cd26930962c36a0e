"""The Fig. 9 campaign flown through the full-protocol simulator (`launcher.simulation.simulator`).

Theory of operation
-------------------
Steps. The model's swarm solves once at A and once at each of its K attacked waypoints, and
the solve at waypoint K finds B. So K waypoints make a mission of K + 1 steps: step 0 is
solved from A and finds Q_0 (the model's waypoint 1); step s >= 1 is solved once the swarm has
decided Q_{s-1} (the model's waypoint s); Q_K is B. The attack at model waypoint s is scheduled
at step s, and step 0 is never attacked. The simulator applies a step's departures when the
first drone starts that step, and a scheduled zombie lies from that step on, so the losses at
waypoint s take effect before step s is solved, as in the model.

A trial draws the campaign as the model does (Z ~ Poisson(λ1) zombies capped at the honest
drones, C ~ Poisson(λ2·Z) captives capped at those left, chosen at random) and flies the same
draw once per variant on one planned mission. leave: zombies and captives are `departures`
at step s. stay: zombies are `zombies_at` step s and lie with `strategy` from then on;
captives depart. The protocol criterion scores it: an honest drone survives, every surviving
honest drone finishes, and no honest decision is outside the error bound (`sim_summary`).

Models. The planner certifies m*_s per step, usually above d, and the roster budget
f_s = floor((m_s - m*_s - 1 - slack) / 2) (`swarmd.core.params.fault_budget_for`) uses it, so
`planned_model_success` is the exact chain with each step's quorum. The protocol also
excludes a drone after `strike_limit` outlier strikes, which the model does not;
`excluding_model_success` adds that rule for staying zombies. Each trial records both models'
verdicts on its own draw (`model_verdict`), so a disagreement is a named mission.
"""

from __future__ import annotations

import enum
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from launcher.planning.plan import PlannedMission, PlanRequest, plan_mission
from launcher.results.report import sim_summary
from launcher.simulation.simulator import DroneLog, SimConfig, simulate
from launcher.study.campaign import (
    TAIL_MASS,
    Attack,
    Criterion,
    FloatArray,
    IntArray,
    poisson_pmf,
    step_loss_pmf,
    zombie_pmf,
)
from swarmd.core.messages import DroneId

DEFAULT_RADIUS_M = 1000.0  # the planner's largest default radius: the smallest m* it certifies
NO_SURVIVORS = "no_survivors"
_STREAM_TAG = 0x5133  # keeps simulator streams apart from the Monte Carlo's
Schedule = tuple[tuple[int, DroneId], ...]


class Variant(enum.Enum):
    """What the zombies do after turning: leave with their captives, or stay and lie."""

    LEAVE = "leave"
    STAY = "stay"

    @property
    def criterion(self) -> Criterion:
        """The protocol criterion this variant is scored against."""
        return Criterion.PROTOCOL_LEAVE if self is Variant.LEAVE else Criterion.PROTOCOL_STAY


@dataclass(frozen=True)
class SimSettings:
    """How the simulator flies the campaign. `waypoints` is the model's K."""

    waypoints: int
    trials: int = 30
    seed: int = 0
    dim: int = 2
    strategy: str = "collude"
    radius_m: float = DEFAULT_RADIUS_M


@dataclass(frozen=True)
class CampaignDraw:
    """One mission's attack: who turns and who is captured at which step (1..K)."""

    drones: int
    steps: int  # mission steps, K + 1
    zombies: Schedule
    captives: Schedule

    @property
    def survivors(self) -> frozenset[DroneId]:
        """Drones that are never turned or captured."""
        gone = {drone for _, drone in (*self.zombies, *self.captives)}
        return frozenset(DroneId(i) for i in range(self.drones)) - gone

    def counts(self) -> tuple[IntArray, IntArray]:
        """(honest drones, zombies so far) at the solve of every step 0..K."""
        turned = np.bincount([s for s, _ in self.zombies], minlength=self.steps).astype(np.int64)
        lost = np.bincount([s for s, _ in self.captives], minlength=self.steps).astype(np.int64)
        zombies = np.cumsum(turned)
        return self.drones - zombies - np.cumsum(lost), zombies


@dataclass(frozen=True)
class TrialResult:
    """One flown mission, with the models' verdicts on the same draw."""

    success: bool
    outcome: str  # success, wrong_decision, aborted, or no_survivors (not flown)
    model_fails_at: int | None  # the first step whose quorum fails by the model (None: passes)
    excluding_fails_at: int | None  # the same with strike exclusions of zombies
    aborted_at: int | None = None  # the first step at which a surviving honest drone aborted
    retried: bool = False  # a surviving honest drone decided some step at a second attempt
    rescued: bool = False  # ... or, having abstained at a step, adopted its peers' decision
    liars_excluded: int = 0  # zombies that some surviving honest drone excluded
    abstentions: Counter[str] = field(default_factory=Counter)
    wall_s: float = 0.0


@dataclass
class PointResult:
    """Every trial of one (attack, variant, n) point, and the models' rates for it."""

    attack: Attack
    variant: Variant
    drones: int
    m_stars: tuple[int, ...]
    model: float  # planned_model_success
    excluding_model: float  # excluding_model_success (stay); the same as `model` for leave
    trials: list[TrialResult] = field(default_factory=list)

    @property
    def successes(self) -> int:
        return sum(t.success for t in self.trials)

    def summary(self) -> dict[str, Any]:
        """The point as JSON-ready data, with what explains any disagreement."""
        trials, abstentions = self.trials, Counter[str]()
        for trial in trials:
            abstentions.update(trial.abstentions)
        return {
            "lambda1": self.attack.zombie_rate,
            "lambda2": self.attack.capture_rate,
            "criterion": self.variant.criterion.value,
            "drones": self.drones,
            "m_star_per_step": list(self.m_stars),
            "trials": len(trials),
            "successes": self.successes,
            "model": self.model,
            "model_with_exclusions": self.excluding_model,
            "draws_vs_model": _confusion(trials, [t.model_fails_at is None for t in trials]),
            "draws_vs_model_with_exclusions": _confusion(
                trials, [t.excluding_fails_at is None for t in trials]
            ),
            "outcomes": dict(sorted(Counter(t.outcome for t in trials).items())),
            "aborts_at_the_step_the_model_fails": sum(
                t.aborted_at is not None and t.aborted_at == t.excluding_fails_at for t in trials
            ),
            "missions_with_retries": sum(t.retried for t in trials),
            "missions_rescued_by_adoption": sum(t.rescued for t in trials),
            "wrong_decisions_where_model_passes": sum(
                t.outcome == "wrong_decision" and t.excluding_fails_at is None for t in trials
            ),
            "zombies_excluded": sum(t.liars_excluded for t in trials),
            "abstentions": dict(sorted(abstentions.items())),
            "wall_s": round(sum(t.wall_s for t in trials), 3),
        }


def _confusion(trials: list[TrialResult], passes: list[bool]) -> dict[str, int]:
    # How the simulator's verdict on each draw compares with a model's verdict on it.
    pairs = Counter((p, t.success) for p, t in zip(passes, trials, strict=True))
    rescued = sum(t.success and t.rescued and not p for p, t in zip(passes, trials, strict=True))
    return {
        "both_pass": pairs[(True, True)],
        "both_fail": pairs[(False, False)],
        "model_pass_sim_fail": pairs[(True, False)],
        "model_fail_sim_pass": pairs[(False, True)],
        "model_fail_sim_pass_rescued": rescued,  # ... after adopting peers' decision
    }


# ------------------------------------------------------------------------- plan and draw


def plan_for(drones: int, settings: SimSettings) -> PlannedMission:
    """The mission every trial at this n flies: K + 1 steps, budget from the live roster."""
    seed = int(np.random.SeedSequence([settings.seed, drones, _STREAM_TAG]).generate_state(1)[0])
    request = PlanRequest(
        drones=drones, dim=settings.dim, seed=seed, waypoints=settings.waypoints + 1
    )
    radius = settings.radius_m
    return plan_mission(
        replace(request, fault_mode="roster", radius_min_m=radius, radius_max_m=radius)
    )


def draw_campaign(
    attack: Attack, drones: int, waypoints: int, rng: np.random.Generator
) -> CampaignDraw:
    """Draw who turns and who is captured at each of the K attacked steps, capped as the model."""
    honest = [DroneId(int(i)) for i in rng.permutation(drones)]
    zombies: list[tuple[int, DroneId]] = []
    captives: list[tuple[int, DroneId]] = []
    for step in range(1, waypoints + 1):
        turned = min(int(rng.poisson(attack.zombie_rate)), len(honest))
        captured = int(rng.poisson(attack.capture_rate * turned)) if turned else 0
        captured = min(captured, len(honest) - turned)
        zombies += [(step, drone) for drone in honest[:turned]]
        captives += [(step, drone) for drone in honest[turned : turned + captured]]
        honest = honest[turned + captured :]  # the order is already random
    return CampaignDraw(drones, waypoints + 1, tuple(zombies), tuple(captives))


def sim_config(draw: CampaignDraw, variant: Variant, strategy: str, seed: int) -> SimConfig:
    """The simulator's schedule for one draw and variant."""
    if variant is Variant.LEAVE:
        return SimConfig(seed=seed, departures=draw.zombies + draw.captives)
    return SimConfig(
        seed=seed, strategy=strategy, zombies_at=draw.zombies, departures=draw.captives
    )


# ------------------------------------------------------------------------------ the model


def model_verdict(
    draw: CampaignDraw,
    variant: Variant,
    m_stars: tuple[int, ...],
    slack: int,
    strike_limit: int | None = None,
) -> int | None:
    """The first step whose quorum fails for this draw under the model's rule (None: none).

    With `strike_limit` S a stay-zombie is excluded after lying at S steps, so the liars at
    step t are only those turned at steps t - S + 1 .. t (see `excluding_model_success`).
    """
    honest, zombies = draw.counts()
    if variant is Variant.LEAVE:
        liars = np.zeros_like(zombies)
    elif strike_limit is None:
        liars = zombies
    else:
        liars = (
            zombies - np.concatenate((np.zeros(strike_limit, np.int64), zombies))[: len(zombies)]
        )
    for step, m_star in enumerate(m_stars):
        margin = honest[step] - liars[step]  # = roster - 2 liars
        if margin < m_star + 1 + slack:  # m* >= d, so this also gives roster >= d + 1
            return step
    return None


def planned_model_success(
    attack: Attack, variant: Variant, m_stars: tuple[int, ...], slack: int, drones: int
) -> float:
    """Exact P(success) for n = `drones` with the quorum m*_s + 1 + slack of every step.

    The clamped-walk chain of `launcher.study.campaign`, run forwards so the threshold may change
    from step to step: x_0 = n (step 0 is not attacked), x_s = x_{s-1} - X_s, and mass below
    step s's threshold is dropped as failed. With one m* for all steps this is `success_curve`.
    """
    weight = 2 if variant is Variant.STAY else 1
    pmf, _ = step_loss_pmf(attack, weight, drones)
    alive: FloatArray = np.zeros(drones + 1)
    alive[drones] = 1.0
    for step, m_star in enumerate(m_stars):
        if step > 0:
            moved: FloatArray = np.zeros_like(alive)
            for loss, probability in enumerate(pmf):  # new[y] = sum_k P(X = k) alive[y + k]
                moved[: drones + 1 - loss] += probability * alive[loss:]
            alive = moved
        alive[: min(m_star + 1 + slack, drones + 1)] = 0.0
    return float(alive.sum())


def excluding_model_success(
    attack: Attack, m_stars: tuple[int, ...], slack: int, drones: int, strike_limit: int
) -> float:
    """Exact P(success) when zombies stay but are excluded after `strike_limit` lying steps.

    A zombie lying at step s is an outlier of every honest decision there and earns a strike
    from each honest solver; at the limit it is excluded and leaves the roster. So the liars at
    step t are the zombies turned at the last S = strike_limit steps, and step t decides when
    h_t - (Z_t + ... + Z_{t-S+1}) >= m*_t + 1 + slack. The state is (h, Z_{t-1}, ...,
    Z_{t-S+1}); a capped draw empties the swarm, which fails, so only uncapped ones are kept.
    """
    zombies = zombie_pmf(attack.zombie_rate)[: drones + 1]
    width = len(zombies)
    window = sum(np.indices((width,) * (strike_limit - 1)), np.zeros(()))  # liars in the window
    heights = np.arange(drones + 1).reshape((-1,) + (1,) * (strike_limit - 1))
    state: FloatArray = np.zeros((drones + 1,) + (width,) * (strike_limit - 1))
    state[(drones,) + (0,) * (strike_limit - 1)] = float(drones >= m_stars[0] + 1 + slack)
    for m_star in m_stars[1:]:
        fresh: FloatArray = np.zeros_like(state)
        for turned, p_turned in enumerate(zombies):
            captures = poisson_pmf(np.array([attack.capture_rate * turned]), drones + 1)[0]
            for captured in range(drones + 1 - turned):
                weight = p_turned * captures[captured]
                if weight < TAIL_MASS:
                    continue
                after = state[turned + captured :]  # indexed by the new honest count h'
                margin = heights[: len(after)] - turned - window
                kept = np.where(margin >= m_star + 1 + slack, after, 0.0)
                if strike_limit > 1:
                    fresh[: len(after), turned] += weight * kept.sum(axis=-1)
                else:
                    fresh[: len(after)] += weight * kept
        state = fresh
    return float(state.sum())


# ------------------------------------------------------------------------------ flying


def fly_trial(
    planned: PlannedMission, draw: CampaignDraw, variant: Variant, strategy: str, seed: int
) -> TrialResult:
    """Fly one drawn campaign through the simulator and score it."""
    manifest = planned.manifest
    m_stars = tuple(s.m_star for s in manifest.steps)
    fails_at = model_verdict(draw, variant, m_stars, manifest.slack)
    strikes = manifest.timing.strike_limit if variant is Variant.STAY else None
    excluding_fails_at = model_verdict(draw, variant, m_stars, manifest.slack, strikes)
    survivors = draw.survivors
    if not survivors:  # nobody left to reach B: a failure under every criterion, not flown
        return TrialResult(False, NO_SURVIVORS, fails_at, excluding_fails_at)
    config = sim_config(draw, variant, strategy, seed)
    started = time.perf_counter()
    outcome = simulate(manifest, list(planned.clues), planned.truth, config)
    wall_s = time.perf_counter() - started
    summary = sim_summary(outcome, config, wall_s)
    logs = [outcome.logs[drone] for drone in sorted(survivors)]
    aborts = [log.aborted.step for log in logs if log.aborted is not None]
    decisions = [d for log in logs for d in log.decisions.values()]
    return TrialResult(
        success=bool(summary["success"]),
        outcome=str(summary["outcome"]),
        model_fails_at=fails_at,
        excluding_fails_at=excluding_fails_at,
        aborted_at=min(aborts) if aborts else None,
        retried=any(d.attempt > 0 for d in decisions),
        rescued=any(_rescued(log) for log in logs),
        liars_excluded=len({e.drone for log in logs for _, e in log.exclusions} & outcome.liars),
        abstentions=Counter(a.reason for log in logs for a in log.abstentions),
        wall_s=wall_s,
    )


def _rescued(log: DroneLog) -> bool:
    abstained = {a.step for a in log.abstentions}
    return any(d.adopted and d.step in abstained for d in log.decisions.values())


def simulate_point(
    planned: PlannedMission,
    attack: Attack,
    variants: tuple[Variant, ...],
    settings: SimSettings,
    on_trial: Callable[[], None] = lambda: None,
) -> dict[Variant, PointResult]:
    """Fly `settings.trials` campaigns at one (attack, n); every variant flies the same draws."""
    results = {v: _empty_point(planned, attack, v) for v in variants}
    for draw, seed in _draws(attack, planned.manifest.drones, settings):
        for variant in variants:
            trial = fly_trial(planned, draw, variant, settings.strategy, seed)
            results[variant].trials.append(trial)
        on_trial()
    return results


def _empty_point(planned: PlannedMission, attack: Attack, variant: Variant) -> PointResult:
    manifest = planned.manifest
    m_stars, slack, drones = (
        tuple(s.m_star for s in manifest.steps),
        manifest.slack,
        manifest.drones,
    )
    model = planned_model_success(attack, variant, m_stars, slack, drones)
    excluding = model
    if variant is Variant.STAY:
        strikes = manifest.timing.strike_limit
        excluding = excluding_model_success(attack, m_stars, slack, drones, strikes)
    return PointResult(attack, variant, drones, m_stars, model, excluding)


def _draws(
    attack: Attack, drones: int, settings: SimSettings
) -> Iterator[tuple[CampaignDraw, int]]:
    # Keyed by the point's values, so a subset of a run reproduces its numbers.
    rates = np.array([attack.zombie_rate, attack.capture_rate], dtype=np.float64)
    entropy = [settings.seed, drones, _STREAM_TAG, *(int(b) for b in rates.view(np.uint64))]
    rng = np.random.default_rng(entropy)
    for _ in range(settings.trials):
        draw = draw_campaign(attack, drones, settings.waypoints, rng)
        yield draw, int(rng.integers(2**63))
