"""The drone's JSON-lines event log: written by the daemon, replayed offline.

Every line is one JSON object with `t_wall` (Unix seconds), `t_mission` (mission
seconds; 0 before the mission clock starts), `drone`, `event` and the event's fields:

  start       mission_id, drone, pid, time_scale, roster, alive, waited_s
  phase       step, attempt, phase
  fly         step, target_enu_m
  revealed    step, attempt   (our position went out: where a step's consensus starts)
  decided     step, attempt, waypoint_enu_m, inliers, outliers, adopted,
              reports [[id, [x, y(, z)]], ...], threshold
  abstained   step, attempt, reason, reports, threshold
  withdrew    step, attempt, reason
  excluded    step, excluded, reason   (`excluded` is the peer; `drone` is still us)
  aborted     step, reason
  finished    waypoint_enu_m
  membership  alive
  exit        code, reason, rejections {reason: count}, queue_overflow

Lines are flushed one by one, so a killed drone's log is complete up to its last line.

Replay. `replay(log, manifest)` re-runs `swarmd.core.geometry.solve` on the reports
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

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from swarmd.core.geometry import EXHAUSTIVE_LIMIT, Solution, solve
from swarmd.errors import MissionError
from swarmd.mission import Manifest, protocol_params

EXACT_M = 1e-6
EVENTS = frozenset(
    {
        "start",
        "phase",
        "fly",
        "revealed",
        "decided",
        "abstained",
        "withdrew",
        "excluded",
        "aborted",
        "finished",
        "membership",
        "exit",
        "evidence_withheld",
    }
)


class EventLog:
    """Appends events to a JSON-lines file (or nowhere, with `path=None`)."""

    def __init__(
        self, path: Path | None, drone: int, wall_clock: Callable[[], float] = time.time
    ) -> None:
        self.drone = drone
        self.wall_clock = wall_clock
        self.t_mission = 0.0
        self._out: IO[str] | None = None
        if path is not None:
            try:
                self._out = path.open("a", encoding="utf-8")
            except OSError as err:
                raise MissionError(f"--log {path}: cannot open ({err.strerror})") from None

    def write(self, event: str, t_mission: float | None = None, **fields: Any) -> None:
        """One line: `event` (one of EVENTS) with `fields`, at `t_mission` if given."""
        if event not in EVENTS:
            raise ValueError(f"unknown log event {event!r}")  # our bug
        if t_mission is not None:
            self.t_mission = t_mission
        record = {
            "t_wall": self.wall_clock(),
            "t_mission": self.t_mission,
            "drone": self.drone,
            "event": event,
            **fields,
        }
        if self._out is not None:
            self._out.write(json.dumps(record, allow_nan=False) + "\n")
            self._out.flush()

    def close(self) -> None:
        if self._out is not None:
            self._out.close()
            self._out = None


def read_log(path: Path) -> list[dict[str, Any]]:
    """Every record of a log; MissionError naming the line if one is not JSON."""
    records = []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as err:
        raise MissionError(f"{path}: cannot read ({err.strerror})") from None
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except ValueError:
            if number == len(lines):
                break  # a half-written last line from a killed process
            raise MissionError(f"{path}:{number}: not JSON") from None
        if not isinstance(record, dict) or record.get("event") not in EVENTS:
            raise MissionError(f"{path}:{number}: not a geoswarm log record")
        records.append(record)
    return records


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
    """Re-run every logged solve of `log_path`; the mismatches (empty: all replay)."""
    out: list[Mismatch] = []
    for line, record in enumerate(read_log(log_path), 1):
        solved = record["event"] == "abstained" or (
            record["event"] == "decided" and not record["adopted"]
        )
        if solved:
            out.extend(_replay_one(line, record, manifest))
    return out


def _replay_one(line: int, record: dict[str, Any], manifest: Manifest) -> list[Mismatch]:
    params = protocol_params(manifest)
    step, attempt = int(record["step"]), int(record["attempt"])
    ids = [int(drone) for drone, _ in record["reports"]]
    points = np.array([pos for _, pos in record["reports"]], dtype=np.float64)
    threshold = int(record["threshold"])

    def miss(what: str, logged: object, replayed: object) -> list[Mismatch]:
        return [Mismatch(line, step, attempt, what, logged, replayed)]

    if len(ids) < params.dim + 1:
        reason = "not_enough_reports"
        return [] if record.get("reason") == reason else miss("outcome", _logged(record), reason)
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
        return (
            [] if record.get("reason") == replayed else miss("outcome", _logged(record), replayed)
        )
    if record["event"] != "decided":
        return miss("outcome", record["reason"], "decided")
    exhaustive = math.comb(len(ids), params.dim + 1) <= EXHAUSTIVE_LIMIT
    waypoint = [float(x) for x in result.waypoint]
    error_m = math.dist(waypoint, record["waypoint_enu_m"])
    if error_m > (EXACT_M if exhaustive else params.match_m):
        return miss("waypoint_enu_m", record["waypoint_enu_m"], waypoint)
    inliers = sorted(ids[i] for i in result.inliers)
    if exhaustive and inliers != sorted(record["inliers"]):
        return miss("inliers", sorted(record["inliers"]), inliers)
    return []


def _logged(record: dict[str, Any]) -> object:
    return record.get("reason", "decided")


__all__ = ["EVENTS", "EventLog", "Mismatch", "read_log", "replay"]
