"""A spoofer's drift has a ceiling (regression found by fuzz/, docs/fuzzing.md).

An authorised spoofer that claimed a drift of 1e308 m/s made a captured vehicle's
fixes infinite or NaN within seconds, and the drone's next Commit and Reveal could
not be encoded: one lying emitter crashed the drones in its range."""

from __future__ import annotations

import dataclasses

import pytest

from swarmd.crypto import Signer, Verifier
from swarmd.rfauth import grant
from swarmd.rfenv import RFEnvironment
from swarmd.vehicle import rf

MISSION = "m1"
AUTHORITY = Signer.generate()
T0 = 1_766_000_000.0
SPOOFER = rf.Emitter("spoof-1", "spoof", (0.0, 0.0, 50.0), 500.0, True, (2.0, -1.0, 0.0))


def admitted(emitter: rf.Emitter) -> tuple[rf.Emitter | None, dict[str, int]]:
    env = RFEnvironment(MISSION, Verifier.from_hex(AUTHORITY.public_hex), wall_clock=lambda: T0)
    cred = grant(AUTHORITY, MISSION, emitter, now_s=T0, lifetime_s=60.0)
    raw = rf.encode(
        emitter, sent_s=T0, authorisation=cred.authorisation_bytes, sign=cred.signer.sign
    )
    return env.admit(raw), dict(env.refused)


@pytest.mark.parametrize("drift", [(1e308, 0.0, 0.0), (-1.7e308, 1e308, 0.0), (80.0, 80.0, 0.0)])
def test_a_drift_over_the_ceiling_is_refused(drift: tuple[float, ...]) -> None:
    assert admitted(dataclasses.replace(SPOOFER, drift_enu_m_s=drift)) == (
        None,
        {"over_ceiling": 1},
    )


def test_a_drift_at_the_ceiling_acts() -> None:
    at_ceiling = dataclasses.replace(SPOOFER, drift_enu_m_s=(rf.MAX_DRIFT_M_S, 0.0, 0.0))
    assert admitted(at_ceiling) == (at_ceiling, {})
