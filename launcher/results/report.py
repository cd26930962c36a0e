"""Mission results: the summary.json document and the per-step table.

One shape for `swarm sim` and `swarm run`: per step the true waypoint, every honest
drone's decision (or none) and its error, the inliers and outliers, and exclusions;
counts of rejected messages by reason; success. A `swarm run` adds the flown tracks
(`track_summary`).
"""

from __future__ import annotations

import itertools
import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from launcher.simulation.simulator import SimConfig, SimOutcome
from swarmd.core import events as ev
from swarmd.core.messages import DroneId
from swarmd.mission import Manifest, Truth

# Reasons the core drops honest traffic too: a message that arrives after its step or
# window closed, or a copy seen twice. Counted, but shown apart from real refusals.
ROUTINE_DROPS = frozenset({"stale_step", "duplicate", "late_commit", "late_reveal"})
Track = Sequence[tuple[float, tuple[float, ...]]]  # (mission s, ENU position), in order


@dataclass(frozen=True)
class DroneRecord:
    """What one drone reported about its mission (from the simulator or its log)."""

    drone: DroneId
    liar: bool
    decisions: dict[int, ev.Decided]
    exclusions: list[tuple[int, ev.Excluded]]
    aborted: ev.Aborted | None
    finished: bool
    lost: bool = False  # left the swarm (captured, destroyed): neither honest nor liar
    # What it refused before the sender was authenticated, and replays, by reason
    # (docs/security.md §4): counted apart from insiders' rejections.
    outsiders: Mapping[str, int] = field(default_factory=dict)
    # Lost messages recovered (swarmd.core.recovery): asks, answers, vouched commitments.
    recovery: Mapping[str, int] = field(default_factory=dict)


def summarize(
    manifest: Manifest,
    truth: Truth,
    records: list[DroneRecord],
    rejections: Counter[str],
    extra: dict[str, Any],
    *,
    outsiders: Mapping[str, int] | None = None,
    recovery: Mapping[str, int] | None = None,
) -> dict[str, Any]:
    """The summary.json document. `success`: every honest drone finished and every
    honest decision lies within the manifest's error bound. `outsiders`: what the
    drones refused from outsiders (default: the records' own counts, summed)."""
    honest = [r for r in records if not r.liar and not r.lost]
    steps = [_step(s, manifest, truth, honest) for s in range(manifest.waypoints)]
    wrong = sum(step["wrong_decisions"] for step in steps)
    aborted = sorted({r.aborted.step for r in honest if r.aborted is not None})
    success = wrong == 0 and all(r.finished for r in honest)
    return {
        "mission_id": manifest.mission_id,
        "success": success,
        "outcome": "success" if success else ("wrong_decision" if wrong else "aborted"),
        "drones": manifest.drones,
        "dim": manifest.dim,
        "fault_budget": manifest.fault_budget,
        "threshold": manifest.threshold,
        "error_bound_m": manifest.error_bound_m,
        "commit_reveal": manifest.commit_reveal,
        "liars": sorted(int(r.drone) for r in records if r.liar),
        "lost": sorted(int(r.drone) for r in records if r.lost),
        "honest_finished": sum(r.finished for r in honest),
        "honest_total": len(honest),
        "wrong_decisions": wrong,
        "aborted_at_steps": aborted,
        "steps": steps,
        "rejections": dict(sorted(rejections.items())),
        "outsiders": _outsiders(records) if outsiders is None else dict(sorted(outsiders.items())),
        # The honest drones' own recovery (a liar's core may ask, its hook decides).
        "recovery": _summed(r.recovery for r in honest) if recovery is None else dict(recovery),
        **extra,
    }


def _outsiders(records: list[DroneRecord]) -> dict[str, int]:
    return _summed(record.outsiders for record in records)


def _summed(counts: Iterable[Mapping[str, int]]) -> dict[str, int]:
    total: Counter[str] = Counter()
    for count in counts:
        total.update(count)
    return dict(sorted(total.items()))


def sim_summary(outcome: SimOutcome, config: SimConfig, wall_s: float) -> dict[str, Any]:
    """The summary.json document of a simulated mission: `summarize` of every drone's
    log, plus the simulator's configuration, message counts and times."""
    records = [
        DroneRecord(
            d,
            d in outcome.liars,
            log.decisions,
            log.exclusions,
            log.aborted,
            log.finished,
            lost=d in outcome.departed,
        )
        for d, log in sorted(outcome.logs.items())
    ]
    extra = {
        "mode": "sim",
        "config": {
            "zombies": config.zombies,
            "strategy": config.strategy,
            "from_step": config.from_step,
            "loss": config.loss,
            "burst_copies": config.burst_copies,
            "seed": config.seed,
        },
        "messages": {"sent": outcome.messages_sent, "lost": outcome.messages_lost},
        "sim_time_s": outcome.end_time_s,
        "wall_time_s": wall_s,
    }
    return summarize(
        outcome.manifest,
        outcome.truth,
        records,
        outcome.rejections,
        extra,
        outsiders=outcome.outsiders,
        recovery=dict(sorted(outcome.recovery.items())),
    )


def track_summary(
    tracks: Mapping[DroneId, Track], states: Mapping[DroneId, str | None]
) -> dict[str, Any]:
    """Per drone: its track's points, the metres it flew, where it started and ended,
    and its autopilot's last state (None: not an autopilot)."""
    out: dict[str, Any] = {}
    for drone, track in sorted(tracks.items()):
        points = [p for _, p in track]
        out[str(int(drone))] = {
            "points": len(points),
            "flown_m": sum(math.dist(a, b) for a, b in itertools.pairwise(points)),
            "first_enu_m": list(points[0]) if points else None,
            "last_enu_m": list(points[-1]) if points else None,
            "vehicle": states.get(drone),
        }
    return out


def _step(step: int, manifest: Manifest, truth: Truth, honest: list[DroneRecord]) -> dict[str, Any]:
    true_q = np.array(truth.waypoints_enu_m[step])
    decisions: dict[str, Any] = {}
    errors = []
    for record in honest:
        decided = record.decisions.get(step)
        if decided is None:
            decisions[str(int(record.drone))] = None
            continue
        error = float(np.linalg.norm(np.array(decided.waypoint_enu_m) - true_q))
        errors.append(error)
        decisions[str(int(record.drone))] = {
            "waypoint_enu_m": list(decided.waypoint_enu_m),
            "error_m": error,
            "attempt": decided.attempt,
            "adopted": decided.adopted,
        }
    solved = [
        r.decisions[step] for r in honest if step in r.decisions and not r.decisions[step].adopted
    ]
    inliers, outliers = _consensus_sets(solved)
    return {
        "step": step,
        "true_waypoint_enu_m": list(truth.waypoints_enu_m[step]),
        "decided": len(errors),
        "max_error_m": max(errors) if errors else None,
        "median_error_m": float(np.median(errors)) if errors else None,
        "wrong_decisions": sum(e > manifest.error_bound_m for e in errors),
        "inliers": inliers,
        "outliers": outliers,
        "exclusions": sorted(
            {(int(e.drone), e.reason) for r in honest for s, e in r.exclusions if s == step}
        ),
        "decisions": decisions,
    }


def _consensus_sets(solved: list[ev.Decided]) -> tuple[list[int], list[int]]:
    """The inlier and outlier sets most honest solvers reported."""
    if not solved:
        return [], []
    counts = Counter((d.inliers, d.outliers) for d in solved)
    (inliers, outliers), _ = counts.most_common(1)[0]
    return [int(i) for i in inliers], [int(i) for i in outliers]


def _exclusions(pairs: list[tuple[int, str]]) -> str:
    """'5,7 (strikes)': the excluded drones grouped by reason, so the column stays short."""
    by_reason: dict[str, list[int]] = {}
    for drone, reason in pairs:
        by_reason.setdefault(reason, []).append(drone)
    return "; ".join(f"{','.join(map(str, ids))} ({r})" for r, ids in by_reason.items()) or "-"


def print_table(summary: dict[str, Any], console: Console) -> None:
    """A per-step table, then the verdict."""
    table = Table(title=f"mission {summary['mission_id']}")
    for column in ("step", "decided", "max error m", "median m", "wrong", "outliers", "excluded"):
        table.add_column(column, justify="right")
    for step in summary["steps"]:
        table.add_row(
            str(step["step"]),
            f"{step['decided']}/{summary['honest_total']}",
            _metres(step["max_error_m"]),
            _metres(step["median_error_m"]),
            str(step["wrong_decisions"]),
            ",".join(map(str, step["outliers"])) or "-",
            _exclusions(step["exclusions"]),
        )
    console.print(table)
    counts: dict[str, int] = summary["rejections"]
    routine = {k: v for k, v in counts.items() if k in ROUTINE_DROPS}
    refused = {k: v for k, v in counts.items() if k not in ROUTINE_DROPS}
    if routine:
        console.print(f"dropped as late or repeated (normal traffic): {_counts(routine)}")
    console.print(f"refused messages: {_counts(refused) or 'none'}")
    outsiders: dict[str, int] = summary.get("outsiders", {})
    if outsiders:
        console.print(f"refused from outsiders (unauthenticated, replays): {_counts(outsiders)}")
    verdict = (
        "[green]SUCCESS[/]" if summary["success"] else f"[red]FAILED ({summary['outcome']})[/]"
    )
    finished = f"{summary['honest_finished']}/{summary['honest_total']}"
    bound = f"{summary['error_bound_m']:.1f} m"
    console.print(
        f"{verdict}: {finished} honest drones finished, "
        f"{summary['wrong_decisions']} wrong decisions (error bound {bound})"
    )


def _counts(counts: dict[str, int]) -> str:
    return ", ".join(f"{k}={v}" for k, v in counts.items())


def _metres(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"
