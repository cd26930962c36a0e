"""The Fig. 9 campaign: exact model, Monte Carlo, and `swarm experiment campaign`."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from launcher.cli import swarm as cli
from launcher.study.campaign import (
    Attack,
    Criterion,
    FloatArray,
    Quorum,
    poisson_pmf,
    step_loss_pmf,
    success_curve,
    zombie_pmf,
)
from launcher.study.campaign_mc import WaypointSampler, simulate_missions, wilson_interval
from swarmd.errors import ConfigError

FIG9 = [Attack(1, 1), Attack(1, 5), Attack(2, 5), Attack(2, 10)]
Main = Callable[[Sequence[str] | None], int]
PAPER, LEAVE, STAY = Criterion.PAPER, Criterion.PROTOCOL_LEAVE, Criterion.PROTOCOL_STAY


def exact(attack: Attack, criterion: Criterion, n: int, waypoints: int, **quorum: int) -> float:
    return float(success_curve(attack, criterion, Quorum(**quorum), waypoints, n)[n])


# ------------------------------------------------------------------------- Poisson tables


def test_poisson_pmf_matches_the_formula() -> None:
    table = poisson_pmf(np.array([0.0, 0.5, 7.0, 200.0]), 400)
    for row, mean in enumerate([0.0, 0.5, 7.0, 200.0]):
        for k in (0, 1, 5, 180, 399):
            expected = (
                float(k == 0)
                if mean == 0
                else math.exp(k * math.log(mean) - mean - math.lgamma(k + 1))
            )
            assert table[row, k] == pytest.approx(expected, rel=1e-9, abs=1e-300)


@pytest.mark.parametrize("rate", [0.0, 0.3, 2.0, 100.0])
def test_zombie_pmf_is_truncated_only_in_a_negligible_tail(rate: float) -> None:
    pmf = zombie_pmf(rate)
    assert 1.0 - pmf.sum() < 1e-14
    assert pmf[-1] > 0 or rate == 0


@pytest.mark.parametrize("attack", [*FIG9, Attack(0, 3), Attack(3, 0), Attack(100, 100)])
@pytest.mark.parametrize("weight", [1, 2])
@pytest.mark.parametrize("size", [0, 3, 60, 1000])
def test_step_loss_distribution_sums_to_one(attack: Attack, weight: int, size: int) -> None:
    pmf, tail = step_loss_pmf(attack, weight, size)
    assert pmf.shape == (size + 1,)
    assert np.all(pmf >= 0) and tail >= 0
    assert pmf.sum() + tail == pytest.approx(1.0, abs=1e-12)


# ------------------------------------------------------------------- exact model by hand


@pytest.mark.parametrize("attack", FIG9)
def test_two_drones_one_waypoint_by_hand(attack: Attack) -> None:
    # Success needs at most one loss: no zombie, or one zombie that captures nobody.
    l1, l2 = attack.zombie_rate, attack.capture_rate
    expected = math.exp(-l1) + l1 * math.exp(-l1) * math.exp(-l2)
    assert exact(attack, PAPER, 2, 1) == pytest.approx(expected, rel=1e-12)


def test_five_drones_one_waypoint_by_hand() -> None:
    l1, l2 = 1.5, 0.7
    p_z = [math.exp(-l1) * l1**z / math.factorial(z) for z in range(3)]
    # leave: quorum m >= 3, so at most 2 losses: Z=0; Z=1, C<=1; Z=2, C=0.
    leave = p_z[0] + p_z[1] * math.exp(-l2) * (1 + l2) + p_z[2] * math.exp(-2 * l2)
    # stay: m - 2z >= 3 with m = 5 - C, so 2Z + C <= 2: Z=0; Z=1, C=0.
    stay = p_z[0] + p_z[1] * math.exp(-l2)
    assert exact(Attack(l1, l2), LEAVE, 5, 1) == pytest.approx(leave, rel=1e-12)
    assert exact(Attack(l1, l2), STAY, 5, 1) == pytest.approx(stay, rel=1e-12)


def test_one_drone_survives_two_waypoints_only_if_nobody_turns() -> None:
    assert exact(Attack(0.8, 4), PAPER, 1, 2) == pytest.approx(math.exp(-1.6), rel=1e-12)


@pytest.mark.parametrize("criterion", list(Criterion))
@pytest.mark.parametrize("dim", [2, 3])
def test_no_zombies_means_success_whenever_the_swarm_can_decide(
    criterion: Criterion, dim: int
) -> None:
    curve = success_curve(Attack(0, 10), criterion, Quorum(dim, dim), 50, 30)
    smallest = 1 if criterion is PAPER else dim + 1
    assert np.all(curve[:smallest] == 0.0)
    assert np.allclose(curve[smallest:], 1.0, atol=1e-12)


@pytest.mark.parametrize("criterion", [LEAVE, STAY])
@pytest.mark.parametrize("dim", [2, 3])
def test_a_swarm_of_d_drones_never_decides(criterion: Criterion, dim: int) -> None:
    curve = success_curve(Attack(0.1, 0.1), criterion, Quorum(dim, dim), 1, dim)
    assert np.all(curve == 0.0)


def _compound_poisson_success(attack: Attack, weight: int, threshold: int, n: int, k: int) -> float:
    # Independent derivation: over K waypoints the zombies total Poisson(K λ1) and, given that
    # total z, the captives total Poisson(λ2 z); success iff weight·z + captives <= n - threshold.
    budget, total_rate = n - threshold, k * attack.zombie_rate
    if budget < 0:
        return 0.0
    probability = 0.0
    for z in range(budget // weight + 1):
        p_z = (
            math.exp(z * math.log(total_rate) - total_rate - math.lgamma(z + 1))
            if total_rate
            else float(z == 0)
        )
        mean = attack.capture_rate * z
        p_c = sum(
            math.exp(c * math.log(mean) - mean - math.lgamma(c + 1)) if mean else float(c == 0)
            for c in range(budget - weight * z + 1)
        )
        probability += p_z * p_c
    return probability


@pytest.mark.parametrize("attack", FIG9)
@pytest.mark.parametrize("n", [4, 25, 80])
@pytest.mark.parametrize("waypoints", [1, 3, 10])
def test_chain_matches_the_compound_poisson_closed_form(
    attack: Attack, n: int, waypoints: int
) -> None:
    quorum = Quorum(dim=2, m_star=3, slack=1)  # threshold m* + 1 + slack = 5
    for criterion, weight, threshold in ((PAPER, 1, 1), (LEAVE, 1, 5), (STAY, 2, 5)):
        chain = float(success_curve(attack, criterion, quorum, waypoints, n)[n])
        closed = _compound_poisson_success(attack, weight, threshold, n, waypoints)
        assert chain == pytest.approx(closed, rel=1e-9, abs=1e-13)


def test_leave_is_the_paper_curve_shifted_by_the_quorum() -> None:
    quorum = Quorum(dim=3, m_star=4, slack=2)
    paper = success_curve(Attack(1, 5), PAPER, quorum, 10, 200)
    leave = success_curve(Attack(1, 5), LEAVE, quorum, 10, 200)
    shift = quorum.m_star + quorum.slack  # m* + 1 + slack drones needed instead of 1
    assert np.allclose(leave[shift:], paper[: len(paper) - shift], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("attack", FIG9)
def test_stay_is_harder_than_leave_which_is_harder_than_the_paper(attack: Attack) -> None:
    curves = [success_curve(attack, c, Quorum(), 10, 300) for c in (PAPER, LEAVE, STAY)]
    assert np.all(curves[0] >= curves[1] - 1e-15)
    assert np.all(curves[1] >= curves[2] - 1e-15)


rates = st.floats(min_value=0.0, max_value=6.0, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(l1=rates, l2=rates, bump=st.floats(0.01, 2.0), waypoints=st.integers(1, 12))
def test_success_rises_with_n_and_falls_with_lambda(
    l1: float, l2: float, bump: float, waypoints: int
) -> None:
    for criterion in Criterion:
        base = success_curve(Attack(l1, l2), criterion, Quorum(), waypoints, 120)
        assert np.all(np.diff(base) >= -1e-13)
        more_zombies = success_curve(Attack(l1 + bump, l2), criterion, Quorum(), waypoints, 120)
        more_captives = success_curve(Attack(l1, l2 + bump), criterion, Quorum(), waypoints, 120)
        longer = success_curve(Attack(l1, l2), criterion, Quorum(), waypoints + 1, 120)
        for harder in (more_zombies, more_captives, longer):
            assert np.all(harder <= base + 1e-13)


# ----------------------------------------------------------------------- the fault budget


@given(
    roster=st.integers(0, 60),
    liars=st.integers(0, 30),
    dim=st.sampled_from([2, 3]),
    extra=st.integers(0, 4),
    slack=st.integers(0, 3),
)
def test_quorum_is_the_design_fault_budget(
    roster: int, liars: int, dim: int, extra: int, slack: int
) -> None:
    quorum = Quorum(dim=dim, m_star=dim + extra, slack=slack)
    budget = (roster - quorum.m_star - 1 - slack) // 2  # DESIGN §4.5, derived from the roster
    expected = roster >= dim + 1 and budget >= liars
    decided = quorum.decides(np.array([roster], np.int64), np.array([liars], np.int64))
    assert bool(decided[0]) is expected


@pytest.mark.parametrize(
    ("dim", "m_star", "slack"), [(1, 1, 0), (4, 4, 0), (2, 1, 0), (3, 2, 0), (2, 2, -1)]
)
def test_impossible_quorums_are_rejected(dim: int, m_star: int, slack: int) -> None:
    with pytest.raises(ConfigError):
        Quorum(dim=dim, m_star=m_star, slack=slack)


@pytest.mark.parametrize("rates", [(-1, 1), (1, -0.5), (math.nan, 1), (1, math.inf), (101, 1)])
def test_bad_rates_are_rejected(rates: tuple[float, float]) -> None:
    with pytest.raises(ConfigError):
        Attack(*rates)


# ---------------------------------------------------------------------------- Monte Carlo


def _cell_probabilities(sampler: WaypointSampler) -> FloatArray:
    return np.diff(sampler.cdf_bits.astype(np.float64), prepend=0.0) / 2.0**64


def test_sampler_cells_are_the_joint_poisson_with_tails_lumped_at_the_cap() -> None:
    sampler = WaypointSampler.build(Attack(2, 1), cap=3)
    pairs = zip(sampler.zombies.tolist(), sampler.captives.tolist(), strict=True)
    cells = dict(zip(pairs, _cell_probabilities(sampler), strict=True))
    p_z = [math.exp(-2) * 2**z / math.factorial(z) for z in range(3)]
    assert cells[(0, 0)] == pytest.approx(p_z[0])
    assert cells[(1, 1)] == pytest.approx(p_z[1] * math.exp(-1))
    assert cells[(1, 3)] == pytest.approx(p_z[1] * (1 - math.exp(-1) * (1 + 1 + 1 / 2)))
    assert cells[(3, 0)] + cells[(3, 1)] + cells[(3, 2)] + cells[(3, 3)] == pytest.approx(
        1 - sum(p_z)
    )
    assert max(sampler.zombies) == 3 and max(sampler.captives) == 3


def test_sampler_draws_have_the_poisson_moments() -> None:
    sampler = WaypointSampler.build(Attack(1.5, 4), cap=1000)
    zombies, captives = sampler.draw(np.random.default_rng(11), 400_000)
    assert zombies.mean() == pytest.approx(1.5, abs=5 * math.sqrt(1.5 / 400_000))
    assert zombies.var() == pytest.approx(1.5, rel=0.02)
    # Compound Poisson: E[C] = λ1 λ2 and Var[C] = λ1 λ2 (1 + λ2).
    assert captives.mean() == pytest.approx(6.0, abs=5 * math.sqrt(30 / 400_000))
    assert captives.var() == pytest.approx(30.0, rel=0.03)
    assert np.mean(zombies == 0) == pytest.approx(math.exp(-1.5), abs=0.003)


def test_sampler_without_zombies_draws_nothing() -> None:
    zombies, captives = WaypointSampler.build(Attack(0, 7), cap=50).draw(
        np.random.default_rng(1), 999
    )
    assert not zombies.any() and not captives.any()


def test_wilson_interval_known_values() -> None:
    lower, upper = wilson_interval(np.array([0, 5, 10]), 10, confidence=0.95)
    z2 = 1.959963984540054**2
    assert lower[0] == 0.0 and upper[0] == pytest.approx(z2 / (10 + z2))
    assert lower[1] < 0.5 < upper[1] and lower[1] + upper[1] == pytest.approx(1.0)
    assert upper[2] == 1.0 and lower[2] == pytest.approx(10 / (10 + z2))
    with pytest.raises(ConfigError):
        wilson_interval(np.array([0]), 0)


@pytest.mark.parametrize("quorum", [Quorum(), Quorum(dim=3, m_star=4, slack=1)])
def test_monte_carlo_agrees_with_the_exact_model(quorum: Quorum) -> None:
    rng = np.random.default_rng(20240521)
    trials, waypoints, misses = 20_000, 6, []
    for attack in [*FIG9, Attack(0.5, 2)]:
        for n in (4, 8, 15, 30, 60):
            found = simulate_missions(
                attack, quorum, waypoints=waypoints, drones=n, trials=trials, rng=rng, chunk=7_000
            )
            for criterion, successes in found.items():
                lower, upper = wilson_interval(np.array([successes]), trials, confidence=0.9999)
                truth = float(success_curve(attack, criterion, quorum, waypoints, n)[n])
                if not lower[0] - 1e-12 <= truth <= upper[0] + 1e-12:
                    misses.append((attack, n, criterion, successes / trials, truth))
    assert misses == []


def test_monte_carlo_without_zombies_always_succeeds() -> None:
    rng = np.random.default_rng(3)
    found = simulate_missions(
        Attack(0, 9), Quorum(), waypoints=4, drones=3, trials=999, rng=rng, chunk=100
    )
    assert found == {PAPER: 999, LEAVE: 999, STAY: 999}
    too_few = simulate_missions(Attack(0, 9), Quorum(), waypoints=4, drones=2, trials=50, rng=rng)
    assert too_few == {PAPER: 50, LEAVE: 0, STAY: 0}


# -------------------------------------------------------------------------------- the CLI


@pytest.fixture
def swarm(monkeypatch: pytest.MonkeyPatch) -> Main:
    # Only this command's module is imported, so other commands in progress cannot break us.
    monkeypatch.setattr(cli, "COMMANDS", {"experiment": cli.COMMANDS["experiment"]})
    return cli.main


def _run(swarm: Main, *flags: str) -> int:
    return swarm(["experiment", "campaign", *flags])


SMALL = ("--drones", "5:20:5", "--waypoints", "3", "--trials", "300", "--seed", "7")


def test_campaign_writes_png_csv_and_json(swarm: Main, tmp_path: Path) -> None:
    assert _run(swarm, *SMALL, "--lambdas", "1,1", "2,5", "--out", str(tmp_path / "out")) == 0
    out = tmp_path / "out"
    assert (out / "campaign.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    rows = list(csv.DictReader((out / "campaign.csv").open(encoding="utf-8")))
    assert len(rows) == 2 * 2 * 3 * 4  # sources x attacks x criteria x sizes
    document = json.loads((out / "campaign.json").read_text(encoding="utf-8"))
    assert document["parameters"]["waypoints"] == 3 and document["parameters"]["m_star"] == 2
    sampled = [r for r in document["rows"] if r["source"] == "monte-carlo"]
    assert all(r["ci_low"] <= r["success"] <= r["ci_high"] and r["trials"] == 300 for r in sampled)
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_campaign_is_reproducible_and_keyed_by_point(swarm: Main, tmp_path: Path) -> None:
    flags = (*SMALL, "--criterion", "protocol-stay", "--lambdas")
    assert _run(swarm, *flags, "1,5", "--out", str(tmp_path / "a")) == 0
    assert _run(swarm, *flags, "2,5", "1,5", "--out", str(tmp_path / "b")) == 0
    first = json.loads((tmp_path / "a" / "campaign.json").read_text(encoding="utf-8"))["rows"]
    second = json.loads((tmp_path / "b" / "campaign.json").read_text(encoding="utf-8"))["rows"]
    assert {r["criterion"] for r in first} == {"protocol-stay"}
    assert first == [r for r in second if r["lambda1"] == 1]


@pytest.mark.parametrize(
    "flags",
    [
        ("--lambdas", "1"),
        ("--lambdas", "1,2,3"),
        ("--lambdas", "a,b"),
        ("--lambdas=-1,1",),
        ("--lambdas", "1,nan"),
        ("--lambdas", "inf,1"),
        ("--lambdas", "1,1", "1.0,1"),
        ("--drones", "0:10:1"),
        ("--drones", "10:5:1"),
        ("--drones", "5:10:0"),
        ("--drones", "5:10"),
        ("--drones", "x"),
        ("--drones", "20000"),
        ("--trials", "0"),
        ("--waypoints", "0"),
        ("--seed", "-1"),
        ("--m-star", "1"),
        ("--dim", "3", "--m-star", "2"),
        ("--slack", "-1"),
        ("--confidence", "1.5"),
    ],
)
def test_bad_values_exit_2_with_one_line(
    swarm: Main, tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: tuple[str, ...]
) -> None:
    assert _run(swarm, *SMALL, *flags, "--out", str(tmp_path)) == 2
    error = capsys.readouterr().err
    assert error.startswith("swarm experiment: error: ") and error.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "flags",
    [
        ("--dim", "4"),
        ("--criterion", "bogus"),
        ("--trials", "many"),
        ("--no-such-flag",),
    ],
)
def test_bad_flags_exit_2(swarm: Main, tmp_path: Path, flags: tuple[str, ...]) -> None:
    assert _run(swarm, *flags, "--out", str(tmp_path)) == 2


def test_missing_out_or_study_exits_2(swarm: Main, tmp_path: Path) -> None:
    assert _run(swarm, *SMALL) == 2
    assert swarm(["experiment"]) == 2
    file_not_dir = tmp_path / "taken"
    file_not_dir.write_text("x", encoding="utf-8")
    assert _run(swarm, *SMALL, "--out", str(file_not_dir)) == 2
