"""The outsider's pacing (adversary.outsider_attack): the rate it reports when it stops
is at least the rate it was set, whatever the sleeps overshoot. On a fake clock and a
fake session, so the figures are exact: no sockets, no real sleeps."""

from __future__ import annotations

from typing import Any

import pytest

from adversary import outsider_attack
from adversary import outsider_payloads as pay
from adversary.outsider_attack import Outsider, Stats, target_of
from adversary.outsider_schedule import Attack, with_defaults
from launcher.planning.plan import PlannedMission, PlanRequest, plan_mission
from swarmd.core.messages import DroneId
from swarmd.crypto import Signer


class FakeClock:
    """`time.monotonic` and `time.sleep` for the attack loop: every sleep lasts what it
    was asked plus `overshoot_s`, as a loaded host's do."""

    def __init__(self, overshoot_s: float) -> None:
        self.now, self.overshoot_s = 1000.0, overshoot_s

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds + self.overshoot_s

    def time(self) -> float:
        return self.now


class Declared:
    def __init__(self, puts: list[bytes] | None = None) -> None:
        self.puts = puts

    def put(self, payload: bytes) -> None:
        assert self.puts is not None
        self.puts.append(payload)

    def undeclare(self) -> None:
        pass


class FakeSession:
    """What `Outsider` asks of a zenoh session, recording every put."""

    def __init__(self) -> None:
        self.puts: list[bytes] = []

    def declare_publisher(self, key: str) -> Declared:
        return Declared(self.puts)

    def declare_subscriber(self, key: str, *args: Any, **kwargs: Any) -> Declared:
        return Declared()

    def liveliness(self) -> FakeSession:
        return self

    def declare_token(self, key: str) -> Declared:
        return Declared()

    def put(self, key: str, payload: bytes) -> None:
        self.puts.append(payload)


@pytest.fixture(scope="module")
def mission() -> PlannedMission:
    return plan_mission(PlanRequest(drones=5, dim=2, seed=3, waypoints=2, faults=0))


def fly(
    mission: PlannedMission, monkeypatch: pytest.MonkeyPatch, attack: Attack, clock: FakeClock
) -> tuple[Stats, FakeSession]:
    monkeypatch.setattr(outsider_attack, "time", clock)
    session = FakeSession()
    stats = Stats(with_defaults(attack))
    forger = pay.Forger(target_of(mission.manifest), Signer.generate())
    outsider = Outsider(
        session,  # type: ignore[arg-type]
        mission.manifest,
        attack,
        stats=stats,
        forger=forger,
        out=None,
        victim=DroneId(0),
    )
    stop_at = clock.now + 3.0
    outsider.run(lambda: clock.now >= stop_at)
    return stats, session


@pytest.mark.parametrize("overshoot_s", [0.0, 0.0001, 0.001])
def test_a_flood_stopped_by_a_signal_reports_at_least_its_rate(
    mission: PlannedMission, monkeypatch: pytest.MonkeyPatch, overshoot_s: float
) -> None:
    attack = Attack(mode="flood", rate_hz=20_000)
    stats, session = fly(mission, monkeypatch, attack, FakeClock(overshoot_s))
    report = stats.as_json()
    assert report["achieved_hz"] >= 20_000
    # Ahead of the clock by the lead alone, not by a burst: within one and a half leads.
    assert report["achieved_hz"] <= 20_000 * (1 + 1.5 * outsider_attack.LEAD_S / stats.active_s)
    tokens = stats.by_family.get("liveliness", 0)
    assert len(session.puts) + tokens == stats.sent


def test_a_timed_flood_reports_at_least_its_rate(
    mission: PlannedMission, monkeypatch: pytest.MonkeyPatch
) -> None:
    attack = Attack(mode="flood", rate_hz=20_000, for_s=2.0)
    stats, _ = fly(mission, monkeypatch, attack, FakeClock(0.0001))
    assert stats.active_s == pytest.approx(2.0, abs=0.01)
    assert stats.as_json()["achieved_hz"] >= 20_000


def test_a_slow_mode_is_paced_too(mission: PlannedMission, monkeypatch: pytest.MonkeyPatch) -> None:
    attack = Attack(mode="garbage", rate_hz=300, keys=("protocol",))
    stats, session = fly(mission, monkeypatch, attack, FakeClock(0.0001))
    assert 300 <= stats.as_json()["achieved_hz"] <= 305
    assert len(session.puts) == stats.sent
