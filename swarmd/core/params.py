"""The protocol's public parameters, as the core sees them (built from the manifest).

The core cannot import the manifest module (it pulls in file and crypto code), so
`swarmd.mission.protocol_params` copies what the protocol needs into this plain
dataclass. Two things live here once: the fault-budget rule of DESIGN §4.5, and the
default deadlines (`ProtocolTiming`, which the manifest's `Timing` extends).
"""

from __future__ import annotations

from dataclasses import dataclass

from swarmd.core.messages import DroneId


@dataclass(frozen=True)
class ProtocolTiming:
    """The protocol's deadlines and tolerances, in mission seconds and metres, with
    their defaults: the manifest's `timing` (`swarmd.mission.Timing`) less what only
    the planner reads."""

    arrival_tolerance_m: float = 1.0
    measure_window_s: float = 1.0
    commit_timeout_s: float = 30.0
    reveal_timeout_s: float = 5.0
    reveal_delay_s: float = 0.2  # after freezing, so our commitment reaches everyone first
    decide_timeout_s: float = 5.0
    fly_timeout_s: float = 300.0
    retry_hold_s: float = 2.0
    max_retries: int = 2
    strike_limit: int = 3


_DEFAULT = ProtocolTiming()


@dataclass(frozen=True)
class ProtocolParams:
    mission_id: str
    drones: int
    dim: int
    launch_enu_m: tuple[float, ...]
    directions: tuple[tuple[float, ...], ...]  # v_s for every step
    m_stars: tuple[int, ...]  # certified m*_s for every step
    tolerance_m: float
    error_bound_m: float
    fault_mode: str  # "fixed" or "roster"
    fault_budget: int
    slack: int
    commit_reveal: bool
    arrival_tolerance_m: float = _DEFAULT.arrival_tolerance_m
    measure_window_s: float = _DEFAULT.measure_window_s
    commit_timeout_s: float = _DEFAULT.commit_timeout_s
    reveal_timeout_s: float = _DEFAULT.reveal_timeout_s
    reveal_delay_s: float = _DEFAULT.reveal_delay_s
    decide_timeout_s: float = _DEFAULT.decide_timeout_s
    fly_timeout_s: float = _DEFAULT.fly_timeout_s
    retry_hold_s: float = _DEFAULT.retry_hold_s
    max_retries: int = _DEFAULT.max_retries
    strike_limit: int = _DEFAULT.strike_limit

    @property
    def steps(self) -> int:
        return len(self.directions)

    @property
    def roster(self) -> frozenset[DroneId]:
        return frozenset(DroneId(i) for i in range(self.drones))

    @property
    def match_m(self) -> float:
        """Two decisions closer than this agree; farther, they are rivals."""
        return 4.0 * self.tolerance_m

    def fault_budget_at(self, step: int, live_members: int) -> int:
        return fault_budget_for(
            self.fault_mode, self.fault_budget, live_members, self.m_stars[step], self.slack
        )

    def threshold_at(self, step: int, live_members: int) -> int:
        """T_s = f_s + m*_s + 1: the support a decision needs."""
        return self.fault_budget_at(step, live_members) + self.m_stars[step] + 1


def fault_budget_for(mode: str, fixed: int, live_members: int, m_star: int, slack: int) -> int:
    """f_s: the manifest's fixed budget, or ⌊(m_s − m* − 1 − slack)/2⌋ from the live roster."""
    if mode == "fixed":
        return fixed
    return max(0, (live_members - m_star - 1 - slack) // 2)
