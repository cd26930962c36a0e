"""Only emitters the mission launched act (swarmd.rfenv, swarmd.rfauth): the table is
bounded, entries expire, ranges have a ceiling, and every refusal is counted."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import msgpack
import pytest

from adversary.emitter import forged_credential
from swarmd.crypto import Signer, Verifier
from swarmd.errors import ConfigError
from swarmd.rfauth import (
    AuthorisationError,
    Credential,
    grant,
    load_credential,
    open_authorisation,
    write_credential,
)
from swarmd.rfenv import (
    CHECKS_FOR_NEW_S,
    CHECKS_PER_EMITTER_S,
    EMITTER_TTL_S,
    MAX_CLOCK_SKEW_S,
    MAX_EMITTERS,
    RFEnvironment,
)
from swarmd.vehicle import rf

MISSION = "m1"
AUTHORITY = Signer.generate()
T0 = 1_766_000_000.0
JAMMER = rf.Emitter("jam-1", "jam", (10.0, 20.0), 300.0)


@dataclass
class WallClock:
    now: float = T0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock() -> WallClock:
    return WallClock()


@pytest.fixture
def env(clock: WallClock) -> RFEnvironment:
    return RFEnvironment(MISSION, Verifier.from_hex(AUTHORITY.public_hex), wall_clock=clock)


def credential(emitter: rf.Emitter = JAMMER, lifetime_s: float = 3600.0) -> Credential:
    return grant(AUTHORITY, MISSION, emitter, now_s=T0, lifetime_s=lifetime_s)


def message(emitter: rf.Emitter, cred: Credential, sent_s: float) -> bytes:
    auth = cred.authorisation_bytes
    return rf.encode(emitter, sent_s=sent_s, authorisation=auth, sign=cred.signer.sign)


def test_a_launched_emitter_acts(env: RFEnvironment, clock: WallClock) -> None:
    assert env.admit(message(JAMMER, credential(), clock.now)) == JAMMER
    assert env.emitters == 1 and not env.refused


def test_the_issue_19_jammer_is_refused_unsigned_or_self_signed(
    env: RFEnvironment, clock: WallClock
) -> None:
    huge = dataclasses.replace(JAMMER, range_m=1e9)
    v1 = {"v": 1, "id": "j", "kind": "jam", "pos": [0.0, 0.0], "range": 1e9, "on": True,
          "drift": [], "max": 0.0}  # fmt: skip
    assert env.admit(msgpack.packb(v1)) is None  # the 60-byte message of the issue
    near = dataclasses.replace(JAMMER, range_m=5000.0)
    assert env.admit(message(near, forged_credential(MISSION, near), clock.now)) is None
    assert env.admit(message(huge, credential(near), clock.now)) is None  # over the ceiling
    assert env.refused == {"bad_keys": 1, "unauthorised": 1, "over_ceiling": 1}
    assert env.emitters == 0


def test_a_range_beyond_the_authorised_one_is_refused(env: RFEnvironment, clock: WallClock) -> None:
    wider = dataclasses.replace(JAMMER, range_m=JAMMER.range_m + 1)
    assert env.admit(message(wider, credential(), clock.now)) is None
    assert env.refused == {"over_authorised_range": 1}


def test_another_emitters_or_missions_authorisation_is_refused(
    env: RFEnvironment, clock: WallClock
) -> None:
    other_id = dataclasses.replace(JAMMER, emitter_id="jam-2")
    assert env.admit(message(other_id, credential(), clock.now)) is None  # jam-1's, as jam-2
    spoofer = dataclasses.replace(JAMMER, kind="spoof", drift_enu_m_s=(1.0, 0.0))
    assert env.admit(message(spoofer, credential(), clock.now)) is None  # a jammer's
    elsewhere = grant(AUTHORITY, "m2", JAMMER, now_s=T0, lifetime_s=60.0)
    assert env.admit(message(JAMMER, elsewhere, clock.now)) is None
    assert env.refused == {"unauthorised": 3}


def test_a_bad_emitter_signature_is_refused(env: RFEnvironment, clock: WallClock) -> None:
    cred = credential()
    stolen_auth = dataclasses.replace(cred, private_key=Signer.generate().private_hex)
    assert env.admit(message(JAMMER, stolen_auth, clock.now)) is None
    assert env.refused == {"bad_signature": 1}


def test_replays_and_stale_or_future_messages_are_refused(
    env: RFEnvironment, clock: WallClock
) -> None:
    cred = credential()
    first = message(JAMMER, cred, clock.now)
    assert env.admit(first) == JAMMER
    clock.now += 1
    off = message(dataclasses.replace(JAMMER, on=False), cred, clock.now)
    assert env.admit(off) is not None
    assert env.admit(first) is None  # replaying the "on" after the "off"
    assert env.admit(message(JAMMER, cred, clock.now - MAX_CLOCK_SKEW_S - 1)) is None
    assert env.admit(message(JAMMER, cred, clock.now + MAX_CLOCK_SKEW_S + 1)) is None
    assert env.refused == {"replay": 1, "stale": 1, "future": 1}


def test_a_silent_emitter_is_switched_off_then_forgotten(
    env: RFEnvironment, clock: WallClock
) -> None:
    cred = credential()
    env.admit(message(JAMMER, cred, clock.now))
    clock.now += EMITTER_TTL_S / 2
    assert env.expire() == []
    clock.now += EMITTER_TTL_S
    assert env.expire() == [dataclasses.replace(JAMMER, on=False)]
    clock.now += 1
    assert env.expire() == []  # once
    assert env.emitters == 1  # still known, so a replay of its last message is too
    clock.now += 2 * MAX_CLOCK_SKEW_S
    env.expire()
    assert env.emitters == 0
    # A refresh brings it back.
    assert env.admit(message(JAMMER, cred, clock.now)) == JAMMER


def test_an_expired_authorisation_acts_no_more(env: RFEnvironment, clock: WallClock) -> None:
    cred = credential(lifetime_s=2.0)
    assert env.admit(message(JAMMER, cred, clock.now)) == JAMMER
    clock.now += 1.5
    assert env.admit(message(JAMMER, cred, clock.now)) == JAMMER
    clock.now += 1.0
    assert env.expire() == [dataclasses.replace(JAMMER, on=False)]
    assert env.admit(message(JAMMER, cred, clock.now)) is None
    assert env.refused == {"expired": 1}


def test_the_table_is_bounded(env: RFEnvironment, clock: WallClock) -> None:
    for i in range(MAX_EMITTERS + 3):
        clock.now += 1.0  # under the check budget for new emitters
        jam = dataclasses.replace(JAMMER, emitter_id=f"jam-{i}")
        env.admit(message(jam, credential(jam), clock.now))
    assert env.emitters == MAX_EMITTERS
    assert env.refused == {"table_full": 3}


def test_a_flood_of_distinct_forgeries_costs_a_bounded_number_of_checks(
    env: RFEnvironment, clock: WallClock
) -> None:
    launched = credential()
    assert env.admit(message(JAMMER, launched, clock.now)) == JAMMER
    forged = forged_credential(MISSION, JAMMER)
    started = clock.now
    for i in range(6000):  # the issue's flood: 6,000 emitters within one second
        clock.now += 1e-4
        env.admit(message(dataclasses.replace(JAMMER, emitter_id=f"f{i}"), forged, clock.now))
    assert env.emitters == 1
    checked = env.refused["unauthorised"]
    # A burst, then the budget's rate: the rest were refused before any signature check.
    assert checked <= CHECKS_FOR_NEW_S * (1 + clock.now - started)
    assert env.refused["rate_limited"] == 6000 - checked
    # The launched emitter keeps its own budget through the flood.
    assert env.admit(message(JAMMER, launched, clock.now)) == JAMMER


def test_a_flood_copying_a_launched_authorisation_starves_only_that_emitter(
    env: RFEnvironment, clock: WallClock
) -> None:
    launched = credential()
    stolen = dataclasses.replace(launched, private_key=Signer.generate().private_hex)
    assert env.admit(message(JAMMER, launched, clock.now)) == JAMMER
    for _ in range(1000):
        clock.now += 1e-4
        env.admit(message(JAMMER, stolen, clock.now))
    assert env.refused["bad_signature"] <= CHECKS_PER_EMITTER_S
    assert env.emitters == 1  # nothing forged acted


def test_authorisations_parse_strictly() -> None:
    good = credential().authorisation_bytes
    assert open_authorisation(good, Verifier.from_hex(AUTHORITY.public_hex)).emitter_id == "jam-1"
    for bad in (b"", b"\xc1", msgpack.packb([1, 2, 3]), good[:-1]):
        with pytest.raises(AuthorisationError):
            open_authorisation(bad, Verifier.from_hex(AUTHORITY.public_hex))
    with pytest.raises(AuthorisationError, match="not signed"):
        open_authorisation(good, Verifier.from_hex(Signer.generate().public_hex))


def test_the_launcher_grants_no_range_past_the_ceiling() -> None:
    with pytest.raises(ConfigError, match="range must be in"):
        credential(dataclasses.replace(JAMMER, range_m=rf.MAX_RANGE_M * 2))


def test_a_credential_file_round_trips_and_is_private(tmp_path: Path) -> None:
    path = tmp_path / "emitter-jam-1.json"
    write_credential(path, credential())
    assert path.stat().st_mode & 0o077 == 0
    loaded = load_credential(path, MISSION, "jam-1")
    assert open_authorisation(loaded.authorisation_bytes, Verifier.from_hex(AUTHORITY.public_hex))
    with pytest.raises(ConfigError, match="not 'jam-2'"):
        load_credential(path, MISSION, "jam-2")
