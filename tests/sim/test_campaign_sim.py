"""The Fig. 9 campaign through the full-protocol simulator (`launcher.study.campaign_sim`).

Small missions (n = 7, K = 2 attacked waypoints, so 3 steps) keep every flight well under a
second. The model pieces are checked against `launcher.study.campaign` and against draws.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pytest

from launcher.cli import swarm as cli
from launcher.planning.plan import PlannedMission
from launcher.study.campaign import Attack, Criterion, Quorum, success_curve
from launcher.study.campaign_sim import (
    NO_SURVIVORS,
    CampaignDraw,
    SimSettings,
    Variant,
    draw_campaign,
    excluding_model_success,
    fly_trial,
    model_verdict,
    plan_for,
    planned_model_success,
    sim_config,
    simulate_point,
)
from swarmd.core.messages import DroneId

Main = Callable[[Sequence[str] | None], int]
SMALL = SimSettings(waypoints=2, trials=2, seed=3)
LEAVE, STAY = Variant.LEAVE, Variant.STAY


@pytest.fixture(scope="module")
def planned() -> PlannedMission:
    return plan_for(7, SMALL)


def _draw(zombies: Sequence[tuple[int, int]], captives: Sequence[tuple[int, int]]) -> CampaignDraw:
    def schedule(pairs: Sequence[tuple[int, int]]) -> tuple[tuple[int, DroneId], ...]:
        return tuple((step, DroneId(drone)) for step, drone in pairs)

    return CampaignDraw(7, 3, schedule(zombies), schedule(captives))


# ---------------------------------------------------------------------- drawing campaigns


def test_draws_are_capped_and_never_attack_step_zero() -> None:
    rng = np.random.default_rng(5)
    for _ in range(200):
        draw = draw_campaign(Attack(3, 5), 12, 4, rng)
        everyone = [drone for _, drone in (*draw.zombies, *draw.captives)]
        assert len(everyone) == len(set(everyone)) <= 12  # nobody is lost twice
        assert all(1 <= step <= 4 for step, _ in (*draw.zombies, *draw.captives))
        honest, zombies = draw.counts()
        assert honest[0] == 12 and zombies[0] == 0 and np.all(honest >= 0)
        assert honest[-1] == len(draw.survivors)


def test_the_variants_schedule_the_same_draw_differently() -> None:
    draw = _draw(zombies=[(1, 4)], captives=[(1, 5), (2, 6)])
    leave, stay = sim_config(draw, LEAVE, "collude", 9), sim_config(draw, STAY, "random", 9)
    assert set(leave.departures) == {(1, 4), (1, 5), (2, 6)} and leave.zombies_at == ()
    assert stay.zombies_at == ((1, 4),) and set(stay.departures) == {(1, 5), (2, 6)}
    assert stay.strategy == "random" and leave.seed == stay.seed == 9


# ------------------------------------------------------------------------------ the models


def test_verdicts_follow_the_quorum_of_each_step() -> None:
    two_zombies = _draw(zombies=[(1, 0), (1, 1)], captives=[])  # step 1: 5 honest, 2 zombies
    assert model_verdict(two_zombies, LEAVE, (2, 2, 2), 0) is None
    assert model_verdict(two_zombies, STAY, (2, 2, 2), 0) is None  # 5 - 2 = m* + 1
    assert model_verdict(two_zombies, STAY, (2, 2, 2), 1) == 1  # slack 1 needs one more
    assert model_verdict(two_zombies, STAY, (2, 2, 3), 0) == 2  # a harder last step
    assert model_verdict(two_zombies, LEAVE, (6, 2, 2), 0) is None  # step 0: 7 = m* + 1
    assert model_verdict(two_zombies, LEAVE, (7, 2, 2), 0) == 0


def test_strike_exclusions_only_help_after_the_limit() -> None:
    # Zombies turned at step 1 lie at steps 1 and 2; with a limit of 1 they are gone at 2.
    draw = _draw(zombies=[(1, 0), (1, 1)], captives=[(2, 2)])  # step 2: 4 honest, 2 zombies
    assert model_verdict(draw, STAY, (2, 2, 2), 0) == 2
    assert model_verdict(draw, STAY, (2, 2, 2), 0, strike_limit=2) == 2
    assert model_verdict(draw, STAY, (2, 2, 2), 0, strike_limit=1) is None


@pytest.mark.parametrize("attack", [Attack(1, 1), Attack(1, 5), Attack(2, 5), Attack(0, 3)])
@pytest.mark.parametrize("variant", list(Variant))
def test_planned_model_with_one_m_star_is_the_exact_chain(attack: Attack, variant: Variant) -> None:
    for n, m_star in ((7, 2), (20, 3), (50, 7)):
        chain = success_curve(attack, variant.criterion, Quorum(2, m_star, 1), 10, n)[n]
        ours = planned_model_success(attack, variant, (m_star,) * 11, 1, n)
        assert ours == pytest.approx(float(chain), rel=1e-12, abs=1e-15)


def test_a_harder_step_only_lowers_the_planned_model() -> None:
    base = planned_model_success(Attack(1, 1), STAY, (3,) * 11, 0, 30)
    harder = planned_model_success(Attack(1, 1), STAY, (3,) * 5 + (6,) + (3,) * 5, 0, 30)
    assert harder < base


def test_exclusions_after_the_mission_ends_change_nothing() -> None:
    # K = 2: a zombie turned at step 1 lies at steps 1 and 2 only, below a limit of 3.
    for attack in (Attack(1, 1), Attack(2, 5), Attack(0.5, 3)):
        plain = planned_model_success(attack, STAY, (2, 3, 2), 0, 25)
        assert excluding_model_success(attack, (2, 3, 2), 0, 25, 3) == pytest.approx(plain)


@pytest.mark.parametrize("strike_limit", [1, 2, 3])
def test_excluding_model_matches_verdicts_on_draws(strike_limit: int) -> None:
    attack, m_stars, trials = Attack(1, 1), (3,) * 7, 4000
    rng = np.random.default_rng(strike_limit)
    draws = [draw_campaign(attack, 20, 6, rng) for _ in range(trials)]
    passed = sum(model_verdict(d, STAY, m_stars, 0, strike_limit) is None for d in draws)
    exact = excluding_model_success(attack, m_stars, 0, 20, strike_limit)
    assert abs(passed / trials - exact) < 5 * np.sqrt(exact * (1 - exact) / trials) + 1e-3
    assert exact > planned_model_success(attack, STAY, m_stars, 0, 20)


# --------------------------------------------------------------------- through the simulator


def test_no_attack_always_succeeds_through_the_simulator(planned: PlannedMission) -> None:
    found = simulate_point(planned, Attack(0, 0), (LEAVE, STAY), SMALL)
    for point in found.values():
        assert point.successes == len(point.trials) == SMALL.trials
        assert point.model == point.excluding_model == 1.0
        assert all(t.outcome == "success" and t.model_fails_at is None for t in point.trials)


def test_a_heavy_attack_at_small_n_fails(planned: PlannedMission) -> None:
    found = simulate_point(planned, Attack(3, 5), (LEAVE, STAY), SMALL)
    assert all(point.successes == 0 and point.model < 0.01 for point in found.values())


def test_too_many_zombies_staying_make_the_protocol_fail(planned: PlannedMission) -> None:
    # Four liars among seven: the budget floor((7 - m* - 1) / 2) <= 2 cannot cover them.
    draw = _draw(zombies=[(1, 0), (1, 1), (1, 2), (1, 3)], captives=[])
    trial = fly_trial(planned, draw, STAY, "collude", seed=1)
    assert trial.model_fails_at == 1 and not trial.success
    assert trial.outcome in {"aborted", "wrong_decision"}
    assert trial.outcome != NO_SURVIVORS  # it was flown, not scored on paper


def test_leaving_drones_below_the_quorum_abort_the_mission(planned: PlannedMission) -> None:
    draw = _draw(zombies=[(2, 0)], captives=[(2, 1), (2, 2), (2, 3), (2, 4)])
    trial = fly_trial(planned, draw, LEAVE, "collude", seed=2)
    assert trial.model_fails_at == 2 and not trial.success
    assert trial.outcome == "aborted" and trial.aborted_at == 2


# ---------------------------------------------------------------------------------- the CLI


@pytest.fixture
def swarm(monkeypatch: pytest.MonkeyPatch) -> Main:
    monkeypatch.setattr(cli, "COMMANDS", {"experiment": cli.COMMANDS["experiment"]})
    return cli.main


FLAGS = ("experiment", "campaign", "--drones", "5,10", "--waypoints", "2", "--trials", "200")
SIM = ("--simulate", "--sim-trials", "2", "--sim-drones", "7", "--seed", "3")


def test_simulate_adds_the_simulator_series(swarm: Main, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert swarm([*FLAGS, *SIM, "--lambdas", "0,0", "--out", str(out)]) == 0
    assert (out / "campaign.png").read_bytes().startswith(b"\x89PNG")
    rows = list(csv.DictReader((out / "campaign.csv").open(encoding="utf-8")))
    sim = [r for r in rows if r["source"] == "simulator"]
    assert {r["criterion"] for r in sim} == {"protocol-leave", "protocol-stay"}
    assert all(r["drones"] == "7" and float(r["success"]) == 1.0 for r in sim)
    assert {r["criterion"] for r in rows if r["source"] == "exact-plan-strikes"} == {
        "protocol-stay"
    }
    document = json.loads((out / "campaign.json").read_text(encoding="utf-8"))
    simulator = document["parameters"]["simulator"]
    assert simulator["mission_steps"] == 3 and simulator["fault_mode"] == "roster"
    assert [p["successes"] for p in simulator["points"]] == [2, 2]


def test_without_simulate_there_is_no_simulator_series(swarm: Main, tmp_path: Path) -> None:
    assert swarm([*FLAGS, "--lambdas", "1,1", "--out", str(tmp_path)]) == 0
    document = json.loads((tmp_path / "campaign.json").read_text(encoding="utf-8"))
    assert "simulator" not in document["parameters"]
    assert {r["source"] for r in document["rows"]} == {"exact", "monte-carlo"}


@pytest.mark.parametrize(
    "flags",
    [
        ("--sim-trials", "0"),
        ("--sim-drones", "2"),
        ("--sim-drones", "7,500"),
        ("--sim-drones", "x"),
        ("--sim-radius", "-5"),
        ("--criterion", "paper"),
    ],
)
def test_bad_simulator_flags_exit_2(swarm: Main, tmp_path: Path, flags: tuple[str, ...]) -> None:
    assert swarm([*FLAGS, *SIM, *flags, "--out", str(tmp_path)]) == 2
    assert list(tmp_path.iterdir()) == []


def test_the_criteria_choose_the_simulated_variants(swarm: Main, tmp_path: Path) -> None:
    flags = [*FLAGS, *SIM, "--lambdas", "0,0", "--criterion", "protocol-leave"]
    assert swarm([*flags, "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "campaign.json").read_text(encoding="utf-8"))["rows"]
    assert {r["criterion"] for r in rows if r["source"] == "simulator"} == {
        Criterion.PROTOCOL_LEAVE.value
    }
