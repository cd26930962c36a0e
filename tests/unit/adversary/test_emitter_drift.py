"""An --emitters file refuses a spoofer drift over `rf.MAX_DRIFT_M_S` (regression found
by fuzz/, docs/fuzzing.md: drones would have refused it, or with an older drone taken
infinite fixes from it)."""

from __future__ import annotations

import dataclasses

import pytest

from adversary.emitter import check_emitter
from launcher.planning.plan import PlanRequest, plan_mission
from swarmd.errors import ConfigError
from swarmd.vehicle import rf

SPOOFER = rf.Emitter("spoof-1", "spoof", (0.0, 0.0, 50.0), 500.0, True, (2.0, -1.0, 0.0))


def test_a_drift_over_the_ceiling_is_a_config_error() -> None:
    manifest = plan_mission(PlanRequest(drones=5, dim=3, waypoints=1, seed=1)).manifest
    assert check_emitter(SPOOFER, manifest) == SPOOFER
    for drift in ((1e308, 1e308, 0.0), (rf.MAX_DRIFT_M_S + 1.0, 0.0, 0.0)):
        with pytest.raises(ConfigError, match="drift must be at most"):
            check_emitter(dataclasses.replace(SPOOFER, drift_enu_m_s=drift), manifest)
