"""`adversary.emitter.broadcast`: repeats the emitter, and always switches it off last."""

from __future__ import annotations

from adversary.emitter import broadcast, forged_credential
from swarmd.vehicle import rf

JAMMER = rf.Emitter("jam-1", "jam", (10.0, 20.0), 50.0)
CREDENTIAL = forged_credential("m", JAMMER)  # the signatures are swarmd.rfenv's to check


class FakeTime:
    def __init__(self) -> None:
        self.now = 0.0

    def clock(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds


def test_it_repeats_every_period_then_switches_off_when_its_time_is_up() -> None:
    fake, sent = FakeTime(), []
    broadcast(
        lambda key, payload: sent.append((fake.now, key, rf.decode(payload).emitter)),
        "k",
        JAMMER,
        credential=CREDENTIAL,
        period_s=0.25,
        duration_s=1.0,
        should_stop=lambda: False,
        clock=fake.clock,
        sleep=fake.sleep,
    )
    *repeats, (t_off, _, last) = sent
    assert [round(t, 2) for t, _, _ in repeats] == [0.0, 0.25, 0.5, 0.75]
    assert all(e == JAMMER for _, _, e in repeats)
    assert t_off >= 1.0 and not last.on and last.emitter_id == "jam-1"


def test_a_stop_ends_it_at_once_and_it_still_switches_off() -> None:
    fake, sent = FakeTime(), []
    broadcast(
        lambda key, payload: sent.append(rf.decode(payload).emitter),
        "k",
        JAMMER,
        credential=CREDENTIAL,
        period_s=5.0,
        duration_s=None,
        should_stop=lambda: fake.now >= 1.0,  # a signal arrives a second in
        clock=fake.clock,
        sleep=fake.sleep,
    )
    assert [e.on for e in sent] == [True, False]
    assert fake.now < 1.2  # it noticed within its short naps, not at the next period
