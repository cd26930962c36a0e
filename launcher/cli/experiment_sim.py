"""`swarm experiment campaign --simulate`: flags, the study loop, series and the summary table.

The engine is `launcher.study.campaign_sim`; this module turns its per-point results into the
`Series` the report draws, and into the JSON the run stores. Every simulated (attack, variant)
gives three series: "simulator" (points with Wilson intervals), "exact-plan" (the exact model
with the planned missions' m*, the apples-to-apples comparison) and, for protocol-stay,
"exact-plan-strikes" (the same model where a zombie is excluded after `strike_limit` lying
steps, as the protocol's strike rule does).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from rich.table import Table

from adversary.behaviours import BEHAVIOURS
from launcher.study.campaign import Attack
from launcher.study.campaign_mc import wilson_interval
from launcher.study.campaign_report import Series
from launcher.study.campaign_sim import (
    DEFAULT_RADIUS_M,
    PointResult,
    SimSettings,
    Variant,
    plan_for,
    simulate_point,
)
from swarmd.errors import ConfigError

MAX_SIM_TRIALS, MAX_SIM_DRONES = 100_000, 200


@dataclass(frozen=True)
class SimulatorRequest:
    """The validated --simulate flags."""

    settings: SimSettings
    drones: tuple[int, ...]
    variants: tuple[Variant, ...]  # those whose protocol criterion was asked for

    @property
    def missions(self) -> int:
        """Campaign draws per attack over all sizes (each flown once per variant)."""
        return len(self.drones) * self.settings.trials


def add_simulator_flags(parser: argparse.ArgumentParser) -> None:
    """The --simulate group of `swarm experiment campaign`."""
    add = parser.add_argument_group("full-protocol simulator").add_argument
    add("--simulate", action="store_true", help="also fly the protocol criteria in the simulator")
    add("--sim-trials", type=int, default=30, metavar="T", help="missions per point (default 30)")
    add(
        "--sim-drones",
        default="10,20,30,50",
        metavar="SIZES",
        help="swarm sizes to simulate, as for --drones (default 10,20,30,50)",
    )
    add(
        "--sim-strategy",
        choices=sorted(BEHAVIOURS),
        default="collude",
        help="how staying zombies lie (default collude)",
    )
    add(
        "--sim-radius",
        type=float,
        default=DEFAULT_RADIUS_M,
        metavar="M",
        help=f"planned sphere radius in metres (default {DEFAULT_RADIUS_M:g})",
    )


def parse_simulator(
    args: argparse.Namespace, drones: tuple[int, ...], variants: tuple[Variant, ...]
) -> SimulatorRequest | None:
    """Validate the --sim-* flags (None without --simulate); `drones` is --sim-drones parsed."""
    if not args.simulate:
        return None
    if not 1 <= args.sim_trials <= MAX_SIM_TRIALS:
        raise ConfigError(f"--sim-trials must be in 1..{MAX_SIM_TRIALS}, got {args.sim_trials}")
    if not 0.0 < args.sim_radius < float("inf"):
        raise ConfigError(f"--sim-radius must be positive and finite, got {args.sim_radius}")
    if drones[0] < args.dim + 1 or drones[-1] > MAX_SIM_DRONES:
        raise ConfigError(
            f"--sim-drones: sizes must be in {args.dim + 1}..{MAX_SIM_DRONES},"
            f" got {args.sim_drones!r}"
        )
    if not variants:
        raise ConfigError("--simulate needs --criterion protocol-leave and/or protocol-stay")
    settings = SimSettings(
        waypoints=args.waypoints,
        trials=args.sim_trials,
        seed=args.seed,
        dim=args.dim,
        strategy=args.sim_strategy,
        radius_m=args.sim_radius,
    )
    return SimulatorRequest(settings, drones, variants)


def simulator_study(
    request: SimulatorRequest,
    attacks: Sequence[Attack],
    confidence: float,
    on_trial: Callable[[], None],
) -> tuple[list[Series], list[PointResult]]:
    """Fly every (n, attack), one planned mission per n; return the series and the points."""
    points: list[PointResult] = []
    for drones in request.drones:
        planned = plan_for(drones, request.settings)  # ~1 s, shared by every trial at this n
        for attack in attacks:
            found = simulate_point(planned, attack, request.variants, request.settings, on_trial)
            points += found.values()
    series = []
    for attack in attacks:
        for variant in request.variants:
            chosen = [p for p in points if (p.attack, p.variant) == (attack, variant)]
            series += _series(chosen, confidence)
    return series, points


def _series(points: list[PointResult], confidence: float) -> list[Series]:
    attack, variant = points[0].attack, points[0].variant
    criterion, trials = variant.criterion, len(points[0].trials)
    drones = np.array([p.drones for p in points], dtype=np.int64)
    successes = np.array([p.successes for p in points], dtype=np.int64)
    lower, upper = wilson_interval(successes, trials, confidence)
    rate = successes / trials
    series = [
        Series("simulator", attack, criterion, drones, rate, lower, upper, successes, trials),
        Series("exact-plan", attack, criterion, drones, np.array([p.model for p in points])),
    ]
    if variant is Variant.STAY:
        excluding = np.array([p.excluding_model for p in points])
        series.append(Series("exact-plan-strikes", attack, criterion, drones, excluding))
    return series


def simulator_parameters(request: SimulatorRequest, points: list[PointResult]) -> dict[str, Any]:
    """What the JSON stores about the simulated points, with their diagnostics."""
    settings = request.settings
    return {
        "drones": list(request.drones),
        "trials": settings.trials,
        "strategy": settings.strategy,
        "radius_m": settings.radius_m,
        "fault_mode": "roster",
        "mission_steps": settings.waypoints + 1,
        "attacked_steps": f"1..{settings.waypoints}; step 0 is solved from A and not attacked",
        "points": [p.summary() for p in points],
    }


def simulator_table(series: Sequence[Series]) -> Table:
    """Simulator rate and interval beside the model with the planned m* (and with strikes)."""
    table = Table(title="simulator against the model with the planned m*")
    for heading in ("criterion", "λ1, λ2", "n", "simulator [CI]", "model", "with strikes"):
        table.add_column(heading, justify="right")
    models = {(s.source, s.attack, s.criterion): s for s in series}
    for one in series:
        if one.source != "simulator" or one.lower is None or one.upper is None:
            continue
        plan = models[("exact-plan", one.attack, one.criterion)]
        strikes = models.get(("exact-plan-strikes", one.attack, one.criterion))
        for i, n in enumerate(one.drones.tolist()):
            table.add_row(
                one.criterion.value,
                one.attack.label,
                str(n),
                f"{one.success[i]:.2f} [{one.lower[i]:.2f}, {one.upper[i]:.2f}]",
                f"{plan.success[i]:.3f}",
                "-" if strikes is None else f"{strikes.success[i]:.3f}",
            )
    return table
