"""The stand-in ArduCopter's settings and what it records (`tests.fakes.arducopter`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from swarmd.vehicle import mavlink_messages as mm


@dataclass
class FakeConfig:
    """How the stand-in behaves; seconds are its own simulated seconds."""

    system: int = 1
    component: int = 1
    home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)  # lat, lon, AMSL m
    ekf_ready_s: float = 40.0  # arming is refused until then
    position_s: float | None = None  # GUIDED refused until then (None: ekf_ready_s / 2)
    auto_disarm_s: float = 5.0
    arm_refusal: int = mm.RESULT_FAILED
    prearm_reason: str = "PreArm: Need Position Estimate"
    speed_m_s: float = 10.0
    climb_m_s: float = 2.5
    land_m_s: float = 1.5
    gps_sigma_m: float = 0.3
    fix_type: int = 6  # what SITL's simulated u-blox reports (RTK fixed); 1 when disabled
    naming: str | None = "new"
    filler_params: int = 40
    params_per_step: int = 25  # how fast the parameter list streams out
    lose_param_every: int = 0  # drop every n-th PARAM_VALUE of a list (0: none)
    ekf_failsafe_s: float | None = 8.0  # jammed this long in flight: LAND (as SITL)
    mode_switch_s: float | None = 1.0  # the RC mode switch sets STABILIZE (None: never)
    refuse_takeoffs: int = 0  # refuse the first n NAV_TAKEOFFs
    refused_modes: frozenset[int] = frozenset()  # DO_SET_MODE to these fails
    autopilot: int = mm.AUTOPILOT_ARDUPILOTMEGA  # what the HEARTBEAT says it is
    mav_type: int = 2  # MAV_TYPE_QUADROTOR
    seed: int = 7


def sim_params(naming: str | None, fillers: int) -> dict[str, float]:
    """The parameter table: some real names, the SIM_GPS set of `naming`, fillers."""
    params = {"ARMING_CHECK": 1.0, "FS_GCS_ENABLE": 0.0, "WPNAV_SPEED": 1000.0}
    if naming == "new":
        params |= {"SIM_GPS1_ENABLE": 1.0, "SIM_GPS1_JAM": 0.0}
        params |= {f"SIM_GPS1_GLTCH_{a}": 0.0 for a in "XYZ"}
    elif naming == "old":
        params |= {"SIM_GPS_DISABLE": 0.0} | {f"SIM_GPS_GLITCH_{a}": 0.0 for a in "XYZ"}
    return params | {f"FILLER_{i:03d}": float(i) for i in range(fillers)}


@dataclass
class Record:
    """What the stand-in saw, for tests to check."""

    commands: list[tuple[float, int, int]] = field(default_factory=list)  # t, cmd, result
    setpoints: list[tuple[float, int, int, int]] = field(default_factory=list)  # t, frame...
    param_sets: list[tuple[float, str, float]] = field(default_factory=list)
    modes: list[tuple[float, str]] = field(default_factory=list)
    intervals: dict[int, float] = field(default_factory=dict)
