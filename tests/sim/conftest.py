"""The harness for the swarm property tests: plan once, fly many times.

Planning certifies every step's geometry, which costs far more than a short flight,
so plans are cached per (n, d, σ, seed); the plain-broadcast variant of a plan is the
same mission with `commit_reveal` off, re-signed by its authority. `fly` runs the
in-process simulator (`launcher.simulation.simulator`: the real protocol core, real signatures, the
seeded lossy bus) and wraps the outcome with the questions the tests ask of it.

The control tests weaken the protocol without editing it: `uncertified` republishes a
plan with the certificate dropped (m* = d, the paper's exact-point budget), and
`Weakening` wraps the solver the core calls to switch its safety rules off.

Plain helpers, not fixtures, so that hypothesis tests can call them per example.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any
from unittest import mock

import numpy as np
import numpy.typing as npt
from hypothesis import assume, event
from hypothesis import strategies as st

import swarmd.core.node as node_module
from adversary.behaviours import LieView, Output, Send, Tangent
from launcher.planning.plan import PlannedMission, PlanRequest, plan_mission
from launcher.results.report import sim_summary
from launcher.simulation.simulator import SimConfig, SimOutcome, Simulation
from swarmd import codec
from swarmd.core.geometry import SolveResult, solve
from swarmd.core.messages import Decide, DroneId, Message
from swarmd.mission import Manifest, StepPublic

WAYPOINTS = 3  # steps per mission in the suite: enough for a strike to build up
STRATEGIES = ("random", "collude", "tangent", "equivocate", "withhold", "replay", "late")


@functools.cache
def planned(drones: int, dim: int, sigma_m: float, seed: int) -> PlannedMission:
    """A certified plan at the largest budget, cached for the whole session."""
    request = PlanRequest(drones=drones, dim=dim, seed=seed, waypoints=WAYPOINTS, sigma_m=sigma_m)
    return plan_mission(request)


@functools.cache
def mission(
    drones: int, dim: int, sigma_m: float, seed: int, commit_reveal: bool = True
) -> PlannedMission:
    """`planned`, with commit-reveal switched as asked (same geometry, re-signed)."""
    base = planned(drones, dim, sigma_m, seed)
    if base.manifest.commit_reveal == commit_reveal:
        return base
    manifest = dataclasses.replace(base.manifest, commit_reveal=commit_reveal)
    return dataclasses.replace(base, manifest=manifest.signed_by(base.authority))


def paper_bound(drones: int, dim: int) -> int:
    """The paper's largest f: n > 2f + d, so f ≤ ⌊(n − d − 1)/2⌋."""
    return (drones - dim - 1) // 2


def uncertified(planned: PlannedMission) -> PlannedMission:
    """The same mission as an uncertified planner would publish it (test-only): m* = d
    at every step, as if reports were exact, so the budget is the paper's bound and
    T = f + d + 1. Re-signed, so the drones accept it."""
    m = planned.manifest
    budget = paper_bound(m.drones, m.dim)
    manifest = dataclasses.replace(
        m,
        steps=tuple(StepPublic(s.direction, m.dim) for s in m.steps),
        m_star=m.dim,
        fault_budget=budget,
        threshold=budget + m.dim + 1,
    )
    return dataclasses.replace(planned, manifest=manifest.signed_by(planned.authority))


class ForgedDecisions(Tangent):
    """A liar outside the library: tangent positions, and every Decide it publishes moved
    3E along +x, so all liars agree on the same fake. Register it with
    `monkeypatch.setitem(behaviours.BEHAVIOURS, ForgedDecisions.name, ForgedDecisions)`."""

    name = "forged-decisions"

    def lie(self, message: Message, view: LieView) -> list[Output]:
        if not isinstance(message, Decide):
            return super().lie(message, view)
        fake = np.add(message.waypoint_enu_m, 0.0)
        fake[0] += 3.0 * self.params.error_bound_m
        return [Send(dataclasses.replace(message, waypoint_enu_m=tuple(map(float, fake))))]


@dataclass(frozen=True)
class Weakening:
    """Test-only switches on the solver the core calls."""

    outlier_bound: bool = True  # refuse spheres with more than f outliers
    ambiguity_check: bool = True  # abstain when two far-apart spheres both qualify


@contextmanager
def weakened(weakening: Weakening) -> Iterator[None]:
    def weak_solve(points_m: npt.ArrayLike, direction: npt.ArrayLike, **kwargs: Any) -> SolveResult:
        if not weakening.outlier_bound:
            kwargs["max_outliers"] = None
        if not weakening.ambiguity_check:
            kwargs["ambiguity_m"] = math.inf
        return solve(points_m, direction, **kwargs)

    with mock.patch.object(node_module, "solve", weak_solve):
        yield


@dataclass(frozen=True)
class Flight:
    """One simulated mission and its summary.json document."""

    planned: PlannedMission
    config: SimConfig
    outcome: SimOutcome
    summary: dict[str, Any]
    published: tuple[bytes, ...]  # every envelope put on the bus (when tapped)

    @property
    def manifest(self) -> Manifest:
        return self.planned.manifest

    @property
    def honest(self) -> list[DroneId]:
        gone = self.outcome.liars | self.outcome.departed
        return sorted(d for d in self.outcome.logs if d not in gone)

    def errors_m(self) -> list[tuple[DroneId, int, float]]:
        """(drone, step, error) for every decision of every honest drone."""
        truth = self.planned.truth.waypoints_enu_m
        return [
            (drone, step, float(np.linalg.norm(np.subtract(decided.waypoint_enu_m, truth[step]))))
            for drone in self.honest
            for step, decided in sorted(self.outcome.logs[drone].decisions.items())
        ]

    def wrong(self) -> list[tuple[DroneId, int, float]]:
        """Honest decisions further than the manifest's error bound from the truth."""
        bound = self.manifest.error_bound_m
        return [e for e in self.errors_m() if not e[2] <= bound]  # NaN counts as wrong

    def completed(self) -> bool:
        logs = self.outcome.logs
        return all(logs[d].finished and logs[d].aborted is None for d in self.honest)

    def aborted(self) -> list[DroneId]:
        return [d for d in self.honest if self.outcome.logs[d].aborted is not None]

    def exclusions(self, drone: DroneId) -> dict[DroneId, str]:
        """Whom `drone` excluded, and the reason given first."""
        found: dict[DroneId, str] = {}
        for _, excluded in self.outcome.logs[drone].exclusions:
            found.setdefault(excluded.drone, excluded.reason)
        return found

    def describe(self) -> str:
        m = self.manifest
        return (
            f"n={m.drones} d={m.dim} σ={m.sigma_m} f_budget={m.fault_budget} m*={m.m_star} "
            f"cr={m.commit_reveal} {self.config} -> {self.summary['outcome']}"
        )


def fly(
    planned: PlannedMission,
    config: SimConfig,
    *,
    weakening: Weakening | None = None,
    tap: bool = False,
) -> Flight:
    """Simulate one mission. `tap` records every envelope published on the network
    (the frame less its MAC tags, which only their recipients could check)."""
    sim = Simulation(planned.manifest, list(planned.clues), planned.truth, config)
    published: list[bytes] = []
    if tap:
        send, roster = sim.network.send, planned.manifest.drones

        def recording(sender: DroneId, key: str, payload: bytes, to: DroneId | None) -> None:
            with contextlib.suppress(ValueError):
                published.append(codec.unframe(payload, roster))
            send(sender, key, payload, to)

        sim.network.send = recording  # type: ignore[method-assign]
    if weakening is None:
        outcome = sim.run()
    else:
        with weakened(weakening):
            outcome = sim.run()
    summary = sim_summary(outcome, config, 0.0)
    return Flight(planned, config, outcome, summary, tuple(published))


# ---- hypothesis strategies ---------------------------------------------------------------

DRONES = (7, 9, 11, 13, 15, 21)
SIGMAS_M = (0.5, 2.0)
PLAN_SEEDS = (0, 1)  # few plans, many flights: plans are the expensive part


@st.composite
def missions(draw: st.DrawFn) -> PlannedMission:
    """A cached certified plan over n, d, σ, seed, with commit-reveal on or off."""
    return mission(
        draw(st.sampled_from(DRONES)),
        draw(st.sampled_from((2, 3))),
        draw(st.sampled_from(SIGMAS_M)),
        draw(st.sampled_from(PLAN_SEEDS)),
        draw(st.booleans()),
    )


ANY_STRATEGY = st.sampled_from(STRATEGIES)
NO_LOSS = st.just(0.0)
ANY_STEP = st.integers(0, WAYPOINTS - 1)
Regime = Callable[[Manifest], tuple[int, int]]  # the range of f to draw, both ends included


def within_budget(m: Manifest) -> tuple[int, int]:
    return 0, m.fault_budget


def beyond_budget(m: Manifest) -> tuple[int, int]:
    """budget < f ≤ the paper's bound (empty for some small swarms)."""
    return m.fault_budget + 1, paper_bound(m.drones, m.dim)


@st.composite
def scenarios(
    draw: st.DrawFn,
    regime: Regime,
    strategies: st.SearchStrategy[str] = ANY_STRATEGY,
    loss: st.SearchStrategy[float] = NO_LOSS,
    from_step: st.SearchStrategy[int] = ANY_STEP,
) -> tuple[PlannedMission, SimConfig]:
    """A plan and a SimConfig with f drawn from `regime`, lying from any step."""
    plan = draw(missions())
    low, high = regime(plan.manifest)
    assume(low <= high)
    config = SimConfig(
        zombies=draw(st.integers(low, high)),
        strategy=draw(strategies),
        from_step=draw(from_step),
        loss=draw(loss),
        seed=draw(st.integers(0, 2**32 - 1)),
    )
    event(f"n={plan.manifest.drones} d={plan.manifest.dim}")
    event(f"strategy={config.strategy}")
    return plan, config
