"""Tables and the Fig. 9-style plot for the campaign study.

Every curve is a `Series`: one source of points ("exact", "monte-carlo", the full-protocol
"simulator", and the model re-evaluated for the simulator's planned missions, "exact-plan" and
"exact-plan-strikes") for one attack and one criterion. The writers and the plot take a
list of series and know nothing about where they came from, so a new source is one more list
entry (and, optionally, one more entry in `SOURCE_STYLES`).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from launcher.study.campaign import Attack, Criterion, FloatArray, IntArray
from swarmd.config import write_bytes_atomic, write_json_atomic

CSV_COLUMNS = (
    "source",
    "lambda1",
    "lambda2",
    "criterion",
    "drones",
    "success",
    "ci_low",
    "ci_high",
    "successes",
    "trials",
)

# How each source is drawn; unknown sources fall back to DEFAULT_STYLE.
SOURCE_STYLES: dict[str, dict[str, Any]] = {
    "exact": {"linestyle": "-", "marker": "", "linewidth": 1.6},
    "monte-carlo": {"linestyle": "", "marker": "o", "markersize": 3.5, "capsize": 2.0},
    "simulator": {
        "linestyle": "",
        "marker": "s",
        "markersize": 5.0,
        "markerfacecolor": "white",
        "capsize": 2.5,
    },
    "exact-plan": {"linestyle": "--", "marker": "", "linewidth": 1.1},
    "exact-plan-strikes": {"linestyle": ":", "marker": "", "linewidth": 1.4},
}
SOURCE_LABELS = {
    "exact": "exact model",
    "monte-carlo": "Monte Carlo",
    "simulator": "full-protocol simulator",
    "exact-plan": "exact, planned m*",
    "exact-plan-strikes": "exact, planned m*, strike exclusions",
}
DEFAULT_STYLE: dict[str, Any] = {"linestyle": "", "marker": "^", "markersize": 4.0}

CRITERION_TITLES = {
    Criterion.PAPER: "paper: ≥ 1 drone reaches B",
    Criterion.PROTOCOL_LEAVE: "protocol, zombies leave",
    Criterion.PROTOCOL_STAY: "protocol, zombies stay and lie",
}


@dataclass(frozen=True)
class Series:
    """Success rate against swarm size for one (source, attack, criterion).

    `lower`/`upper` are the confidence bounds and `successes`/`trials` the raw counts for
    sampled sources; all four are None for the exact model.
    """

    source: str
    attack: Attack
    criterion: Criterion
    drones: IntArray
    success: FloatArray
    lower: FloatArray | None = None
    upper: FloatArray | None = None
    successes: IntArray | None = None
    trials: int | None = None


def table_rows(series: Sequence[Series]) -> list[dict[str, Any]]:
    """One flat row per (series, n), with the columns of CSV_COLUMNS."""
    return [row for one in series for row in _rows(one)]


def _rows(one: Series) -> list[dict[str, Any]]:
    def at(values: FloatArray | IntArray | None, index: int) -> Any:
        return None if values is None else values[index].item()

    return [
        {
            "source": one.source,
            "lambda1": one.attack.zombie_rate,
            "lambda2": one.attack.capture_rate,
            "criterion": one.criterion.value,
            "drones": int(n),
            "success": float(one.success[index]),
            "ci_low": at(one.lower, index),
            "ci_high": at(one.upper, index),
            "successes": at(one.successes, index),
            "trials": one.trials,
        }
        for index, n in enumerate(one.drones)
    ]


def write_csv(series: Sequence[Series], path: Path) -> None:
    """Write the long-format table (one row per point) atomically."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in table_rows(series):
        writer.writerow({key: "" if value is None else value for key, value in row.items()})
    write_bytes_atomic(path, text.getvalue().encode("utf-8"))


def write_json(series: Sequence[Series], parameters: Mapping[str, Any], path: Path) -> None:
    """Write the run's parameters and every point as JSON, atomically."""
    write_json_atomic(
        path, {"study": "campaign", "parameters": dict(parameters), "rows": table_rows(series)}
    )


def plot_campaign(series: Sequence[Series], path: Path, *, title: str) -> None:
    """Plot success rate against n, one panel per criterion, one colour per (λ1, λ2)."""
    criteria = list(dict.fromkeys(one.criterion for one in series))
    attacks = list(dict.fromkeys(one.attack for one in series))
    # Figure without pyplot: no global backend state, always rendered by Agg.
    figure = Figure(figsize=(4.6 * len(criteria), 4.2), layout="constrained")
    axes = figure.subplots(1, len(criteria), sharey=True, squeeze=False)[0]
    for panel, criterion in zip(axes, criteria, strict=True):
        for one in series:
            if one.criterion is criterion:
                _draw(panel, one, colour=f"C{attacks.index(one.attack) % 10}")
        _decorate(panel, criterion)
    axes[0].set_ylabel("success rate")
    handles = _legend_handles(series, attacks)
    figure.legend(handles=handles, loc="outside lower center", ncol=min(5, len(handles)))
    figure.suptitle(title, fontsize=11)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=150)
    write_bytes_atomic(path, buffer.getvalue())


def _legend_handles(series: Sequence[Series], attacks: list[Attack]) -> list[Line2D]:
    # Colour says which attack, line or marker style which source: one entry for each.
    colours = [
        Line2D([], [], color=f"C{index % 10}", linewidth=6.0, label=attack.label)
        for index, attack in enumerate(attacks)
    ]
    sources = list(dict.fromkeys(one.source for one in series))
    styles = [
        Line2D([], [], color="0.25", label=SOURCE_LABELS.get(source, source), **_line_style(source))
        for source in sources
    ]
    return colours + styles


def _line_style(source: str) -> dict[str, Any]:
    style = SOURCE_STYLES.get(source, DEFAULT_STYLE)
    return {key: value for key, value in style.items() if key != "capsize"}


def _draw(panel: Any, one: Series, colour: str) -> None:
    if one.lower is None or one.upper is None:
        panel.plot(one.drones, one.success, color=colour, **_line_style(one.source))
        return
    # Rounding can put a bound a hair inside the estimate; matplotlib rejects negative bars.
    error = np.maximum(np.vstack((one.success - one.lower, one.upper - one.success)), 0.0)
    style = SOURCE_STYLES.get(one.source, DEFAULT_STYLE)
    panel.errorbar(one.drones, one.success, yerr=error, color=colour, **style)


def _decorate(panel: Any, criterion: Criterion) -> None:
    panel.set_title(CRITERION_TITLES[criterion], fontsize=10)
    panel.set_xlabel("drones in the swarm, n")
    panel.set_ylim(-0.02, 1.02)
    panel.set_xlim(left=0)
    panel.grid(True, alpha=0.3)
