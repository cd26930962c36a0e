"""`swarm experiment`: studies that reproduce and extend the paper's results.

Each study is a sub-command with its own flags; `campaign` is the paper's §V experiment
(Fig. 9). A new study adds one entry to `STUDIES`.

    swarm experiment campaign --lambdas 1,1 1,5 2,5 2,10 --drones 5:100:5 --waypoints 10 \
        --trials 20000 --seed 1 --out results/campaign

The campaign writes campaign.png, campaign.csv and campaign.json into --out. Every point has an
exact value (Markov chain) and a Monte-Carlo estimate with a Wilson interval; see
`launcher.study.campaign` for the model and docs/paper-reproduction.md for its assumptions. With
`--simulate` the protocol criteria are also flown through the full-protocol simulator
(`launcher.study.campaign_sim`) at the `--sim-drones` sizes, beside the model evaluated with the
planned missions' m*.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from launcher.cli.experiment_sim import (
    SimulatorRequest,
    add_simulator_flags,
    parse_simulator,
    simulator_parameters,
    simulator_study,
    simulator_table,
)
from launcher.mission_dir import check_writable
from launcher.results.save import ResultsNotSavedError
from launcher.study.campaign import (
    MAX_DRONES,
    MAX_WAYPOINTS,
    Attack,
    Criterion,
    IntArray,
    Quorum,
    success_curve,
)
from launcher.study.campaign_mc import simulate_missions, wilson_interval
from launcher.study.campaign_report import Series, plot_campaign, write_csv, write_json
from launcher.study.campaign_sim import Variant
from swarmd.errors import ConfigError

MAX_TRIALS = 10**9
DEFAULT_LAMBDAS = ("1,1", "1,5", "2,5", "2,10")


@dataclass(frozen=True)
class CampaignRequest:
    """A validated `swarm experiment campaign` invocation."""

    attacks: tuple[Attack, ...]
    drones: tuple[int, ...]
    waypoints: int
    trials: int
    seed: int
    quorum: Quorum
    criteria: tuple[Criterion, ...]
    confidence: float
    out: Path
    simulator: SimulatorRequest | None = None  # --simulate

    def parameters(self) -> dict[str, Any]:
        """The request as JSON-ready data, stored beside the results."""
        return {
            "lambdas": [[a.zombie_rate, a.capture_rate] for a in self.attacks],
            "drones": list(self.drones),
            "waypoints": self.waypoints,
            "trials": self.trials,
            "seed": self.seed,
            "dim": self.quorum.dim,
            "m_star": self.quorum.m_star,
            "slack": self.quorum.slack,
            "criteria": [c.value for c in self.criteria],
            "confidence": self.confidence,
            "losses_take_effect": "on arrival at a waypoint, before that waypoint's solve",
        }


# ------------------------------------------------------------------------------ argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add one sub-command per study to `swarm experiment`."""
    studies = parser.add_subparsers(dest="study", required=True, metavar="STUDY")
    for name, (help_text, add_flags, _) in STUDIES.items():
        add_flags(studies.add_parser(name, help=help_text, description=help_text))


def run(args: argparse.Namespace) -> int:
    """Run the chosen study; 0 on success. Bad values raise ConfigError (exit 2)."""
    _, _, runner = STUDIES[args.study]
    return runner(args)


CAMPAIGN_EPILOG = """criteria:
  paper           at least one drone reaches B (the paper's Fig. 9)
  protocol-leave  zombies and captives leave, nobody lies; every waypoint's roster
                  must reach m* + 1 + slack so the localization can decide
  protocol-stay   zombies stay and lie, captives leave; every waypoint needs
                  roster >= 2 * zombies + m* + 1 + slack (DESIGN 4.5 fault budget)
losses take effect on arrival at a waypoint, before that waypoint's solve.
--simulate flies protocol-leave and protocol-stay through the full-protocol simulator:
one planned mission of K + 1 steps per --sim-drones size (fault budget from the live
roster), attacks at steps 1..K, compared with the model at that mission's m*.
see docs/paper-reproduction.md for the model and its assumptions."""


def _add_campaign_flags(parser: argparse.ArgumentParser) -> None:
    parser.epilog = CAMPAIGN_EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    add = parser.add_argument
    add(
        "--lambdas",
        nargs="+",
        default=list(DEFAULT_LAMBDAS),
        metavar="L1,L2",
        help="(λ1, λ2) pairs: mean zombies per waypoint, mean captives per zombie",
    )
    add(
        "--drones",
        default="5:100:5",
        metavar="RANGE",
        help="swarm sizes: start:stop:step (stop included), or a comma list",
    )
    add("--waypoints", type=int, default=10, metavar="K", help="attacked waypoints (default 10)")
    add(
        "--trials",
        type=int,
        default=10_000,
        metavar="T",
        help="Monte-Carlo missions per point (default 10000)",
    )
    add("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    add("--out", type=Path, required=True, metavar="DIR", help="directory for PNG, CSV, JSON")
    add("--dim", type=int, choices=(2, 3), default=2, help="dimension d (default 2)")
    add(
        "--criterion",
        nargs="+",
        choices=[c.value for c in Criterion],
        dest="criteria",
        metavar="NAME",
        default=[c.value for c in Criterion],
        help="paper, protocol-leave and/or protocol-stay (default: all three)",
    )
    add(
        "--m-star",
        type=int,
        default=None,
        metavar="M",
        help="honest points a fake sphere can catch (default d, exact geometry)",
    )
    add("--slack", type=int, default=0, metavar="S", help="extra quorum margin (default 0)")
    add("--confidence", type=float, default=0.95, help="Wilson interval level (default 0.95)")
    add_simulator_flags(parser)


# ---------------------------------------------------------------------------- validation


def parse_request(args: argparse.Namespace) -> CampaignRequest:
    """Validate the campaign flags; raise ConfigError naming the first bad one."""
    if not 1 <= args.waypoints <= MAX_WAYPOINTS:
        raise ConfigError(f"--waypoints must be in 1..{MAX_WAYPOINTS}, got {args.waypoints}")
    if not 1 <= args.trials <= MAX_TRIALS:
        raise ConfigError(f"--trials must be in 1..{MAX_TRIALS}, got {args.trials}")
    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")
    if not 0.0 < args.confidence < 1.0:
        raise ConfigError(f"--confidence must be in (0, 1), got {args.confidence}")
    if args.out.exists() and not args.out.is_dir():
        raise ConfigError(f"--out {args.out}: exists and is not a directory")
    m_star = args.dim if args.m_star is None else args.m_star
    criteria = tuple(Criterion(value) for value in dict.fromkeys(args.criteria))
    variants = tuple(v for v in Variant if v.criterion in criteria)
    sim_drones = parse_drones(args.sim_drones, flag="--sim-drones") if args.simulate else ()
    attacks, drones = parse_lambdas(args.lambdas), parse_drones(args.drones)
    simulator = parse_simulator(args, sim_drones, variants)
    check_writable(args.out, "--out")  # last, once every flag is good: it makes the directory
    return CampaignRequest(
        attacks=attacks,
        drones=drones,
        waypoints=args.waypoints,
        trials=args.trials,
        seed=args.seed,
        quorum=Quorum(dim=args.dim, m_star=m_star, slack=args.slack),
        criteria=criteria,
        confidence=args.confidence,
        out=args.out,
        simulator=simulator,
    )


def parse_lambdas(texts: Sequence[str]) -> tuple[Attack, ...]:
    """Parse `L1,L2` pairs into attacks; reject malformed, non-finite, negative or repeated."""
    attacks = tuple(_parse_pair(text) for text in texts)
    if len(set(attacks)) != len(attacks):
        raise ConfigError("--lambdas: a (λ1, λ2) pair is repeated")
    return attacks


def _parse_pair(text: str) -> Attack:
    parts = text.split(",")
    try:
        rates = [float(part) for part in parts]
    except ValueError:
        rates = []
    if len(rates) != 2:
        raise ConfigError(f"--lambdas: expected L1,L2 (two numbers), got {text!r}")
    try:
        return Attack(zombie_rate=rates[0], capture_rate=rates[1])
    except ConfigError as err:
        raise ConfigError(f"--lambdas {text!r}: {err}") from err


def parse_drones(text: str, flag: str = "--drones") -> tuple[int, ...]:
    """Parse `start:stop:step` (stop included) or `n1,n2,...` into sorted swarm sizes."""
    try:
        if ":" in text:
            start, stop, step = (int(part) for part in text.split(":"))
            sizes = _checked_range(start, stop, step, flag)
        else:
            sizes = [int(part) for part in text.split(",")]
    except ValueError:
        raise ConfigError(f"{flag}: expected start:stop:step or n1,n2,..., got {text!r}") from None
    if min(sizes) < 1 or max(sizes) > MAX_DRONES:
        raise ConfigError(f"{flag}: sizes must be in 1..{MAX_DRONES}, got {text!r}")
    return tuple(sorted(set(sizes)))


def _checked_range(start: int, stop: int, step: int, flag: str) -> list[int]:
    if start < 1 or step < 1 or start > stop:
        raise ConfigError(
            f"{flag}: need 1 <= start <= stop and step >= 1, got {start}:{stop}:{step}"
        )
    return list(range(start, stop + 1, step))


# --------------------------------------------------------------------------------- study


def campaign_series(request: CampaignRequest, on_point: Callable[[], None]) -> list[Series]:
    """Exact and Monte-Carlo series for every attack and criterion of `request`.

    `on_point` is called after each Monte-Carlo point (for progress display).
    """
    series: list[Series] = []
    for attack in request.attacks:
        series += [_exact_series(request, attack, criterion) for criterion in request.criteria]
        series += _monte_carlo_series(request, attack, on_point)
    return series


def _exact_series(request: CampaignRequest, attack: Attack, criterion: Criterion) -> Series:
    drones = np.array(request.drones, dtype=np.int64)
    curve = success_curve(attack, criterion, request.quorum, request.waypoints, int(drones[-1]))
    return Series("exact", attack, criterion, drones, curve[drones])


def _monte_carlo_series(
    request: CampaignRequest, attack: Attack, on_point: Callable[[], None]
) -> list[Series]:
    counts = {criterion: np.zeros(len(request.drones), np.int64) for criterion in Criterion}
    for index, drones in enumerate(request.drones):
        rng = np.random.default_rng(_point_entropy(request.seed, attack, drones))
        found = simulate_missions(
            attack,
            request.quorum,
            waypoints=request.waypoints,
            drones=drones,
            trials=request.trials,
            rng=rng,
        )
        for criterion, successes in found.items():
            counts[criterion][index] = successes
        on_point()
    return [_sampled_series(request, attack, c, counts[c]) for c in request.criteria]


def _point_entropy(seed: int, attack: Attack, drones: int) -> list[int]:
    # Keyed by the point's values, not its position, so a subset of a run reproduces its numbers.
    rates = np.array([attack.zombie_rate, attack.capture_rate], dtype=np.float64)
    return [seed, drones, *(int(bits) for bits in rates.view(np.uint64))]


def _sampled_series(
    request: CampaignRequest, attack: Attack, criterion: Criterion, successes: IntArray
) -> Series:
    lower, upper = wilson_interval(successes, request.trials, request.confidence)
    return Series(
        source="monte-carlo",
        attack=attack,
        criterion=criterion,
        drones=np.array(request.drones, dtype=np.int64),
        success=successes / request.trials,
        lower=lower,
        upper=upper,
        successes=successes,
        trials=request.trials,
    )


def run_campaign(args: argparse.Namespace) -> int:
    """`swarm experiment campaign`: compute, then write PNG, CSV and JSON into --out."""
    request = parse_request(args)
    parameters, simulator = request.parameters(), request.simulator
    # A bar only for a person watching; redirected runs and tests get clean output.
    with Progress(console=Console(stderr=True), disable=not sys.stderr.isatty()) as progress:
        task = progress.add_task("Monte Carlo", total=len(request.attacks) * len(request.drones))
        series = campaign_series(request, lambda: progress.advance(task))
        if simulator is not None:
            sim_task = progress.add_task(
                "simulator", total=len(request.attacks) * simulator.missions
            )
            found, points = simulator_study(
                simulator, request.attacks, request.confidence, lambda: progress.advance(sim_task)
            )
            series += found
            parameters["simulator"] = simulator_parameters(simulator, points)
    try:  # the data before the picture: a full disk must not lose hours of trials
        write_json(series, parameters, request.out / "campaign.json")
        write_csv(series, request.out / "campaign.csv")
        plot_campaign(series, request.out / "campaign.png", title=_title(request))
    except OSError as err:
        raise ResultsNotSavedError(f"--out {request.out}: {err.strerror or err}") from None
    _print_summary(series, request)
    return 0


def _title(request: CampaignRequest) -> str:
    quorum = request.quorum
    title = (
        f"Fig. 9 campaign, K = {request.waypoints} waypoints, d = {quorum.dim},"
        f" m* = {quorum.m_star}, slack = {quorum.slack}. Lines: exact model; points:"
        f" {request.trials:,} missions each, {request.confidence:.0%} Wilson intervals"
    )
    if request.simulator is not None:
        title += (
            f"\nsquares: full-protocol simulator, {request.simulator.settings.trials} missions"
            " each; dashed: exact model with the planned m*; dotted: also with strike exclusions"
        )
    return title


def _print_summary(series: Sequence[Series], request: CampaignRequest) -> None:
    shown = sorted(
        {request.drones[0], int(statistics.median_low(request.drones)), request.drones[-1]}
    )
    table = Table(title="exact success rate")
    for heading in ("criterion", "λ1, λ2", *(f"n = {n}" for n in shown)):
        table.add_column(heading, justify="right")
    for one in series:
        if one.source == "exact":
            cells = [f"{one.success[request.drones.index(n)]:.4f}" for n in shown]
            table.add_row(one.criterion.value, one.attack.label, *cells)
    console = Console(width=100)
    console.print(table)
    if request.simulator is not None:
        console.print(simulator_table(series))
    console.print(f"wrote campaign.png, campaign.csv, campaign.json in {request.out}")


STUDIES: dict[
    str,
    tuple[str, Callable[[argparse.ArgumentParser], None], Callable[[argparse.Namespace], int]],
] = {
    "campaign": (
        "the paper's Fig. 9: mission success against swarm size under zombie attacks",
        _add_campaign_flags,
        run_campaign,
    ),
}
