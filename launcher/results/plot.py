"""The mission plot: true path, spheres, reported points, decisions, liars marked.

One picture for both front ends. `from_sim` reads a simulator outcome and
`from_logs` the drones' JSON-lines logs; both give a `MissionPlot`, which `render`
draws with matplotlib's Agg backend (no display needed, no pyplot global state).

2-D missions get one E–N panel with the hidden circles. 3-D missions get the E–N
projection and the E–U projection side by side; a sphere's projection onto a plane
is a disc of the same radius, so each sphere is drawn as that circle outline.
Reported points are what the honest drones solved with (the `reports` of their
decisions and abstentions): honest reporters as dots, liars as red crosses.
Decisions are stars, black-edged when within the error bound and red when not.
A `swarm run` adds the tracks the drones flew (their `position` records): thin grey
lines, red for liars.
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from launcher.results.logs import DroneLog
from launcher.simulation.simulator import SimOutcome
from swarmd.config import write_bytes_atomic
from swarmd.core import events as ev
from swarmd.core.messages import DroneId
from swarmd.mission import Manifest, Truth

STEP_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:cyan")
LIAR_COLOUR = "red"
TRACK_COLOUR = "dimgrey"
PANEL_IN = 6.0
DPI = 110

Point = tuple[float, ...]


@dataclass(frozen=True)
class MissionPlot:
    """What the plot shows, independent of where it came from."""

    title: str
    dim: int
    launch_enu_m: Point
    waypoints_enu_m: tuple[Point, ...]
    centres_enu_m: tuple[Point, ...]
    radii_m: tuple[float, ...]
    error_bound_m: float
    reports: tuple[tuple[tuple[DroneId, Point], ...], ...]  # per step, distinct reports
    decisions: tuple[tuple[Point, ...], ...]  # per step, honest drones' decisions
    liars: frozenset[DroneId]
    tracks: tuple[tuple[DroneId, tuple[Point, ...]], ...] = ()  # flown, per drone


def build(
    manifest: Manifest,
    truth: Truth,
    decisions: Mapping[DroneId, Mapping[int, ev.Decided]],
    abstentions: Mapping[DroneId, Iterable[ev.Abstained]],
    *,
    liars: frozenset[DroneId],
    title: str,
) -> MissionPlot:
    """A plot of honest drones' `decisions` and the reports behind them and behind
    their `abstentions` (keys: honest drones only)."""
    steps = range(manifest.waypoints)
    reports: list[set[tuple[DroneId, Point]]] = [set() for _ in steps]
    for per_step in decisions.values():
        for step, decided in per_step.items():
            reports[step].update(decided.reports)
    for items in abstentions.values():
        for abstained in items:
            reports[abstained.step].update(abstained.reports)
    return MissionPlot(
        title=title,
        dim=manifest.dim,
        launch_enu_m=manifest.launch_enu_m,
        waypoints_enu_m=truth.waypoints_enu_m,
        centres_enu_m=tuple(s.centre_enu_m for s in truth.steps),
        radii_m=tuple(s.radius_m for s in truth.steps),
        error_bound_m=manifest.error_bound_m,
        reports=tuple(tuple(sorted(r)) for r in reports),
        decisions=tuple(
            tuple(d[s].waypoint_enu_m for d in decisions.values() if s in d) for s in steps
        ),
        liars=liars,
    )


def from_sim(outcome: SimOutcome, title: str = "") -> MissionPlot:
    """The plot of a `launcher.simulation.simulator` run."""
    honest = {
        d: log
        for d, log in outcome.logs.items()
        if d not in outcome.liars and d not in outcome.departed
    }
    return build(
        outcome.manifest,
        outcome.truth,
        {d: log.decisions for d, log in honest.items()},
        {d: log.abstentions for d, log in honest.items()},
        liars=outcome.liars,
        title=title or f"mission {outcome.manifest.mission_id} (simulator)",
    )


def from_logs(
    manifest: Manifest,
    truth: Truth,
    logs: Mapping[DroneId, DroneLog],
    *,
    liars: frozenset[DroneId],
    lost: frozenset[DroneId] = frozenset(),
    title: str = "",
) -> MissionPlot:
    """The plot of a `swarm run`, from the drones' parsed logs, with their tracks."""
    honest = {d: log for d, log in logs.items() if d not in liars | lost}
    picture = build(
        manifest,
        truth,
        {d: log.decisions for d, log in honest.items()},
        {d: log.abstentions for d, log in honest.items()},
        liars=liars,
        title=title or f"mission {manifest.mission_id}",
    )
    tracks = tuple(
        (d, tuple(p for _, p in log.track)) for d, log in sorted(logs.items()) if log.track
    )
    return replace(picture, tracks=tracks)


def render(plot: MissionPlot, path: Path) -> Path:
    """Draw `plot` to the PNG file `path`, atomically."""
    panels = [(0, 1, "east (m)", "north (m)")]
    if plot.dim == 3:
        panels.append((0, 2, "east (m)", "up (m)"))
    fig = Figure(figsize=(PANEL_IN * len(panels), PANEL_IN), dpi=DPI, layout="constrained")
    for k, (a, b, xlabel, ylabel) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        _draw(ax, plot, a, b)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    fig.axes[0].legend(loc="best", fontsize="small")
    fig.suptitle(plot.title)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    write_bytes_atomic(path, buffer.getvalue())
    return path


def _draw(ax: Axes, plot: MissionPlot, a: int, b: int) -> None:
    _draw_tracks(ax, plot, a, b)
    for step, (centre, radius) in enumerate(zip(plot.centres_enu_m, plot.radii_m, strict=True)):
        colour = STEP_COLOURS[step % len(STEP_COLOURS)]
        ax.add_patch(Circle((centre[a], centre[b]), radius, fill=False, color=colour, alpha=0.5))
    path = np.array([plot.launch_enu_m, *plot.waypoints_enu_m])
    ax.plot(path[:, a], path[:, b], "k--", lw=1.2, label="true path")
    ax.plot(path[1:, a], path[1:, b], "ko", ms=4)
    ax.plot([path[0, a]], [path[0, b]], "k^", ms=8, label="launch")
    for step, q in enumerate(plot.waypoints_enu_m):
        ax.annotate(f"Q{step}", (q[a], q[b]), textcoords="offset points", xytext=(5, 5))
    _draw_reports(ax, plot, a, b)
    _draw_decisions(ax, plot, a, b)


def _draw_tracks(ax: Axes, plot: MissionPlot, a: int, b: int) -> None:
    honest_label, liar_label = "flown tracks", "liars' tracks"
    for drone, points in plot.tracks:
        if len(points) < 2 or len(points[0]) <= b:
            continue
        xs, ys = _columns(list(points), a, b)
        if drone in plot.liars:
            ax.plot(xs, ys, color=LIAR_COLOUR, lw=0.6, alpha=0.5, label=liar_label)
            liar_label = "_"
        else:
            ax.plot(xs, ys, color=TRACK_COLOUR, lw=0.6, alpha=0.6, label=honest_label)
            honest_label = "_"


def _draw_reports(ax: Axes, plot: MissionPlot, a: int, b: int) -> None:
    liar_label, honest_label = "liars' reports", "honest reports"
    for step, reports in enumerate(plot.reports):
        colour = STEP_COLOURS[step % len(STEP_COLOURS)]
        honest = [p for d, p in reports if d not in plot.liars]
        lies = [p for d, p in reports if d in plot.liars]
        if honest:
            xs, ys = _columns(honest, a, b)
            ax.scatter(xs, ys, s=12, color=colour, label=honest_label)
            honest_label = "_"
        if lies:
            xs, ys = _columns(lies, a, b)
            ax.scatter(xs, ys, s=40, marker="x", color=LIAR_COLOUR, label=liar_label)
            liar_label = "_"


def _draw_decisions(ax: Axes, plot: MissionPlot, a: int, b: int) -> None:
    good_label, bad_label = "decisions", "wrong decisions"
    for step, decided in enumerate(plot.decisions):
        if not decided:
            continue
        true_q = np.array(plot.waypoints_enu_m[step])
        errors = [float(np.linalg.norm(np.array(p) - true_q)) for p in decided]
        good = [p for p, e in zip(decided, errors, strict=True) if e <= plot.error_bound_m]
        bad = [p for p, e in zip(decided, errors, strict=True) if e > plot.error_bound_m]
        colour = STEP_COLOURS[step % len(STEP_COLOURS)]
        if good:
            xs, ys = _columns(good, a, b)
            ax.scatter(xs, ys, s=90, marker="*", color=colour, edgecolor="k", label=good_label)
            good_label = "_"
        if bad:
            xs, ys = _columns(bad, a, b)
            ax.scatter(xs, ys, s=140, marker="*", color=LIAR_COLOUR, label=bad_label)
            bad_label = "_"


def _columns(points: list[Point], a: int, b: int) -> tuple[list[float], list[float]]:
    return [p[a] for p in points], [p[b] for p in points]


__all__ = ["MissionPlot", "build", "from_logs", "from_sim", "render"]
