"""Replaying a drone's event log (`swarmd.eventlog`) offline.

`replay(log, manifest)` re-runs `swarmd.core.geometry.solve` on the reports
and threshold of every logged solve (`decided` with adopted false, and `abstained`)
with the manifest's tolerances; the fault budget is recovered from the threshold
(T = f + m* + 1). The node's RNG is not logged: it also draws the commit-reveal
nonces, so its seed must stay secret. Instead: where the solver searches
exhaustively (few reports) it is deterministic and the replayed waypoint must match
to `EXACT_M` and the inlier set exactly; where it uses RANSAC the replayed waypoint
must agree within the protocol's own agreement distance (`match_m` = 4τ) and the
inlier sets are not compared. A replayed NoDecision must give the logged reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarmd.core.geometry import EXHAUSTIVE_LIMIT, Solution, solve
from swarmd.eventlog import Abstained, Decided, read_log
from swarmd.mission import Manifest, protocol_params

EXACT_M = 1e-6


@dataclass(frozen=True)
class Mismatch:
    """A logged solve that does not replay: what differs, as logged and as replayed."""

    line: int
    step: int
    attempt: int
    what: str
    logged: object
    replayed: object


def replay(log_path: Path, manifest: Manifest) -> list[Mismatch]:
    """Re-run every logged solve of `log_path`; the mismatches (empty: all replay).
    `LogFormatError` if the log does not read (`swarmd.eventlog.read_log`)."""
    out: list[Mismatch] = []
    for entry in read_log(log_path):
        record = entry.record
        if isinstance(record, Abstained) or (isinstance(record, Decided) and not record.adopted):
            out.extend(_replay_one(entry.line, record, manifest))
    return out


def _replay_one(line: int, record: Decided | Abstained, manifest: Manifest) -> list[Mismatch]:
    params = protocol_params(manifest)
    step, attempt, threshold = record.step, record.attempt, record.threshold
    ids = [int(drone) for drone, _ in record.reports]
    points = np.array([pos for _, pos in record.reports], dtype=np.float64)
    logged = record.reason if isinstance(record, Abstained) else "decided"

    def miss(what: str, logged: object, replayed: object) -> list[Mismatch]:
        return [Mismatch(line, step, attempt, what, logged, replayed)]

    if len(ids) < params.dim + 1:
        reason = "not_enough_reports"
        return [] if logged == reason else miss("outcome", logged, reason)
    result = solve(
        points.reshape(len(ids), params.dim),
        np.array(params.directions[step]),
        tolerance_m=params.tolerance_m,
        threshold=threshold,
        rng=np.random.default_rng(0),
        ambiguity_m=params.match_m,
        max_outliers=threshold - params.m_stars[step] - 1,
    )
    if not isinstance(result, Solution):
        replayed = result.reason.value
        return [] if logged == replayed else miss("outcome", logged, replayed)
    if not isinstance(record, Decided):
        return miss("outcome", logged, "decided")
    exhaustive = math.comb(len(ids), params.dim + 1) <= EXHAUSTIVE_LIMIT
    waypoint = [float(x) for x in result.waypoint]
    error_m = math.dist(waypoint, record.waypoint_enu_m)
    if error_m > (EXACT_M if exhaustive else params.match_m):
        return miss("waypoint_enu_m", list(record.waypoint_enu_m), waypoint)
    inliers = sorted(ids[i] for i in result.inliers)
    if exhaustive and inliers != sorted(record.inliers):
        return miss("inliers", sorted(record.inliers), inliers)
    return []


__all__ = ["Mismatch", "replay"]
