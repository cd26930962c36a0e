"""Adopting peers' decisions: follow a waypoint more live peers decided than liars
could forge, so that at least one of them is honest.

Within the budget f_s + 1 matching decisions would do. Taking the paper's bound
P = ⌊(m - d - 1)/2⌋ instead (no algorithm tolerates more liars than that) keeps a
forged set of decisions out up to P liars, while a drone that missed a report still
finds P + 1 honest peers to follow (T_s would often be too many).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from swarmd.core.messages import Decide, DroneId


def decisions_needed(members: int, dim: int, fault_budget: int) -> int:
    """How many matching decisions from `members` live peers make a waypoint safe."""
    paper_bound = (members - dim - 1) // 2
    return max(fault_budget, paper_bound) + 1


def adoptable(
    decisions: Mapping[DroneId, Decide],
    members: frozenset[DroneId],
    *,
    dim: int,
    match_m: float,
    needed: int,
) -> tuple[float, ...] | None:
    """The waypoint to adopt from members' `decisions` (None: none is safe yet).

    Two decisions match within `match_m`. The largest group of decisions that match
    one of them wins if it has `needed` members; its waypoint is their median."""
    chosen = [d for sender, d in decisions.items() if sender in members]
    if len(chosen) < needed:
        return None
    rows = np.array([d.waypoint_enu_m for d in chosen], dtype=np.float64).reshape(len(chosen), dim)
    # All pairs at once: decision i's group is every decision within match_m of it.
    gaps = np.linalg.norm(rows[:, None, :] - rows[None, :, :], axis=2)
    close = gaps <= match_m
    best = int(np.argmax(close.sum(axis=1)))  # the first of the largest groups
    if int(close[best].sum()) < needed:
        return None
    return tuple(float(x) for x in np.median(rows[close[best]], axis=0))
