"""Speed of the Fig. 9 campaign: exact model, vectorised Monte Carlo, plain per-trial loop.

Prints one JSON document. Run: `.venv/bin/python benchmarks/campaign.py`.

- exact_model: every success curve of Fig. 9 (4 attacks x 3 criteria) for all n = 0..1000 at
  once, over K = 100 waypoints. Target: under 1 s in total.
- monte_carlo: 10^6 missions of K = 10 at n = 50, (λ1, λ2) = (1, 5). Target: under 2 s.
- per_trial_loop: the same missions flown one at a time in plain Python (scalar numpy draws),
  on fewer missions, as missions per second; the speed-up is the ratio of the two rates.
- simulator: full-protocol missions (`launcher.study.campaign_sim`) at n = 21 with K = 10 attacked
  waypoints (11 protocol steps), as missions per second: a handful of (1, 1) campaign draws
  that leave some drone alive, with the zombies staying and lying, and a few missions with no
  attack (every step flown by all 21 drones). Planning is timed apart (once per n in a study).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from collections.abc import Callable, Sequence
from functools import partial

import numpy as np

from launcher.planning.plan import PlannedMission
from launcher.study.campaign import Attack, Criterion, Quorum, success_curve
from launcher.study.campaign_mc import simulate_missions
from launcher.study.campaign_sim import (
    NO_SURVIVORS,
    CampaignDraw,
    SimSettings,
    Variant,
    draw_campaign,
    fly_trial,
    plan_for,
)

FIG9 = (Attack(1, 1), Attack(1, 5), Attack(2, 5), Attack(2, 10))
MC_ATTACK, MC_DRONES, MC_WAYPOINTS = Attack(1, 5), 50, 10
MC_MISSIONS, LOOP_MISSIONS = 1_000_000, 20_000
SIM_ATTACK, SIM_DRONES, SIM_WAYPOINTS = Attack(1, 1), 21, 10
SIM_MISSIONS, SIM_QUIET_MISSIONS = 6, 3


def best_of(repeats: int, work: Callable[[], object]) -> float:
    """The fastest of `repeats` wall-clock timings of `work()`, in seconds."""
    timings = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        timings.append(time.perf_counter() - start)
    return min(timings)


def loop_missions(
    attack: Attack, quorum: Quorum, *, waypoints: int, drones: int, trials: int, seed: int
) -> dict[Criterion, int]:
    """The same model as `simulate_missions`, one mission at a time (the baseline)."""
    rng = np.random.default_rng(seed)
    successes = dict.fromkeys(Criterion, 0)
    for _ in range(trials):
        honest, zombies_total, leave_ok, stay_ok = drones, 0, True, True
        for _ in range(waypoints):
            zombies = min(int(rng.poisson(attack.zombie_rate)), honest)
            honest -= zombies
            if zombies:
                honest -= min(int(rng.poisson(attack.capture_rate * zombies)), honest)
            zombies_total += zombies
            leave_ok = leave_ok and honest >= quorum.dim + 1 and honest >= quorum.honest_margin
            roster = honest + zombies_total
            stay_ok = stay_ok and roster >= quorum.dim + 1
            stay_ok = stay_ok and roster - 2 * zombies_total >= quorum.honest_margin
        successes[Criterion.PAPER] += honest >= 1
        successes[Criterion.PROTOCOL_LEAVE] += leave_ok
        successes[Criterion.PROTOCOL_STAY] += stay_ok
    return successes


def exact_model_figures() -> dict[str, object]:
    """Time all twelve Fig. 9 curves for n = 0..1000 and K = 100."""

    def every_curve() -> None:
        for attack in FIG9:
            for criterion in Criterion:
                success_curve(attack, criterion, Quorum(), 100, 1000)

    slowest = max(
        best_of(3, partial(success_curve, attack, Criterion.PROTOCOL_STAY, Quorum(), 100, 1000))
        for attack in FIG9
    )
    return {
        "max_drones": 1000,
        "waypoints": 100,
        "curves": len(FIG9) * len(Criterion),
        "seconds_all_curves": round(best_of(3, every_curve), 4),
        "seconds_slowest_curve": round(slowest, 4),
        "target_seconds": 1.0,
    }


def monte_carlo_figures() -> dict[str, object]:
    """Time the vectorised Monte Carlo against the per-trial loop on the same model."""
    quorum = Quorum()
    found: dict[Criterion, int] = {}

    def vectorised() -> None:
        rng = np.random.default_rng(1)
        found.update(
            simulate_missions(
                MC_ATTACK, quorum, waypoints=MC_WAYPOINTS, drones=MC_DRONES,
                trials=MC_MISSIONS, rng=rng,
            )
        )  # fmt: skip

    vector_seconds = best_of(2, vectorised)
    looped: dict[Criterion, int] = {}

    def plain_loop() -> None:
        looped.update(
            loop_missions(
                MC_ATTACK, quorum, waypoints=MC_WAYPOINTS, drones=MC_DRONES,
                trials=LOOP_MISSIONS, seed=2,
            )
        )  # fmt: skip

    loop_seconds = best_of(2, plain_loop)
    vector_rate, loop_rate = MC_MISSIONS / vector_seconds, LOOP_MISSIONS / loop_seconds
    exact = {
        c: float(success_curve(MC_ATTACK, c, quorum, MC_WAYPOINTS, MC_DRONES)[-1])
        for c in Criterion
    }
    return {
        "attack": [MC_ATTACK.zombie_rate, MC_ATTACK.capture_rate],
        "drones": MC_DRONES,
        "waypoints": MC_WAYPOINTS,
        "missions": MC_MISSIONS,
        "seconds": round(vector_seconds, 4),
        "missions_per_second": round(vector_rate),
        "target_seconds": 2.0,
        "loop_missions": LOOP_MISSIONS,
        "loop_seconds": round(loop_seconds, 4),
        "loop_missions_per_second": round(loop_rate),
        "speedup_over_loop": round(vector_rate / loop_rate, 1),
        "estimates": {
            c.value: {
                "exact": round(exact[c], 6),
                "vectorised": found[c] / MC_MISSIONS,
                "loop": looped[c] / LOOP_MISSIONS,
                "loop_within_4_sigma": _agrees(exact[c], looped[c], LOOP_MISSIONS),
                "vectorised_within_4_sigma": _agrees(exact[c], found[c], MC_MISSIONS),
            }
            for c in Criterion
        },
    }


def _agrees(probability: float, successes: int, trials: int) -> bool:
    sigma = max(np.sqrt(probability * (1.0 - probability) / trials), 1.0 / trials)
    return bool(abs(successes / trials - probability) <= 4.0 * sigma)


def simulator_figures() -> dict[str, object]:
    """Full-protocol missions per second at n = 21, K = 10 (one planned mission)."""
    settings = SimSettings(waypoints=SIM_WAYPOINTS, seed=1)
    start = time.perf_counter()
    planned = plan_for(SIM_DRONES, settings)
    plan_seconds = time.perf_counter() - start
    attacked = _fly_all(planned, _flyable_draws(SIM_MISSIONS), Variant.STAY)
    quiet = CampaignDraw(SIM_DRONES, SIM_WAYPOINTS + 1, (), ())
    unattacked = _fly_all(planned, [quiet] * SIM_QUIET_MISSIONS, Variant.STAY)
    return {
        "drones": SIM_DRONES,
        "waypoints": SIM_WAYPOINTS,
        "mission_steps": SIM_WAYPOINTS + 1,
        "m_star": planned.manifest.m_star,
        "plan_seconds": round(plan_seconds, 3),
        "campaign": {"attack": [SIM_ATTACK.zombie_rate, SIM_ATTACK.capture_rate], **attacked},
        "no_attack": unattacked,
    }


def _flyable_draws(count: int) -> list[CampaignDraw]:
    # Draws that leave nobody are scored without flying, so they would time nothing.
    rng, draws = np.random.default_rng(4), list[CampaignDraw]()
    while len(draws) < count:
        draw = draw_campaign(SIM_ATTACK, SIM_DRONES, SIM_WAYPOINTS, rng)
        if draw.survivors:
            draws.append(draw)
    return draws


def _fly_all(
    planned: PlannedMission, draws: list[CampaignDraw], variant: Variant
) -> dict[str, object]:
    start = time.perf_counter()
    trials = [fly_trial(planned, draw, variant, "collude", seed) for seed, draw in enumerate(draws)]
    seconds = time.perf_counter() - start
    assert all(t.outcome != NO_SURVIVORS for t in trials)  # every one of them was flown
    return {
        "variant": variant.value,
        "missions": len(trials),
        "successes": sum(t.success for t in trials),
        "seconds": round(seconds, 3),
        "missions_per_second": round(len(trials) / seconds, 3) if seconds > 0 else None,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Measure and print the figures as JSON."""
    # No options; a parser all the same, so a mistyped flag is refused, not ignored.
    argparse.ArgumentParser(description=__doc__.split("\n")[0]).parse_args(argv)
    figures = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "exact_model": exact_model_figures(),
        "monte_carlo": monte_carlo_figures(),
        "simulator": simulator_figures(),
    }
    json.dump(figures, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
