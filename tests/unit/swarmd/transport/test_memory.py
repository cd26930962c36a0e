"""The simulator's network: a `Bus` per drone, seeded latency, loss and addressing."""

from __future__ import annotations

import numpy as np
import pytest

from launcher.simulation.simulator import VirtualClock
from swarmd.core.messages import DroneId
from swarmd.transport.memory import BurstLoss, LinkModel, MemoryNetwork, Partition

A, B, C = DroneId(0), DroneId(1), DroneId(2)


def network(loss: float = 0.0, seed: int = 0) -> tuple[MemoryNetwork, VirtualClock]:
    clock = VirtualClock(10.0)
    link = LinkModel(0.01, 0.02, loss)
    return MemoryNetwork([A, B, C], link, np.random.default_rng(seed), clock), clock


def land_all(net: MemoryNetwork) -> list[float]:
    times = []
    while net.next_time() is not None:
        times.append(net.pop().at)
    return times


def test_a_publication_reaches_every_other_endpoint_after_its_latency() -> None:
    net, _ = network()
    net.endpoint(A).publish("k", b"x")
    times = land_all(net)
    assert len(times) == 2 and all(10.01 <= t <= 10.02 for t in times)
    assert net.endpoint(A).drain() == []
    assert net.endpoint(B).drain() == [("k", b"x")] == net.endpoint(C).drain()
    assert net.endpoint(B).drain() == []  # a drain empties the inbox


def test_to_addresses_one_recipient() -> None:
    net, _ = network()
    net.endpoint(A).publish("k", b"only for c", to=C)
    land_all(net)
    assert net.endpoint(B).drain() == []
    assert net.endpoint(C).drain() == [("k", b"only for c")]


def test_loss_is_seeded_and_counted() -> None:
    counts = []
    for _ in range(2):
        net, _ = network(loss=0.5, seed=7)
        for _ in range(200):
            net.endpoint(A).publish("k", b"x")
        counts.append((net.sent, net.lost))
    assert counts[0] == counts[1]
    sent, lost = counts[0]
    assert sent == 400 and 150 < lost < 250


def test_a_departed_drone_neither_sends_nor_receives_and_leaves_membership() -> None:
    net, _ = network()
    net.endpoint(A).publish("k", b"in flight to b")
    net.depart([B])
    net.endpoint(B).publish("k", b"from the dead")
    land_all(net)
    assert net.endpoint(B).drain() == []
    assert net.endpoint(C).drain() == [("k", b"in flight to b")]
    assert net.endpoint(C).alive() == frozenset({A, C})


def test_a_quieted_key_is_queued_without_waking() -> None:
    net, _ = network()
    endpoint = net.endpoint(B)
    endpoint.quiet(("geoswarm/m/s/0/decide/",))
    assert not endpoint.wakes_for("geoswarm/m/s/0/decide/3")
    assert endpoint.wakes_for("geoswarm/m/s/1/commit/3")


def test_a_closed_endpoint_publishes_nothing() -> None:
    net, _ = network()
    net.endpoint(A).close()
    net.endpoint(A).publish("k", b"x")
    assert net.next_time() is None and net.sent == 0


def test_bad_link_models_are_refused() -> None:
    with pytest.raises(ValueError, match="latency"):
        LinkModel(0.2, 0.1)
    with pytest.raises(ValueError, match="loss"):
        LinkModel(loss=1.0)


def send_many(net: MemoryNetwork, copies: int, sender: DroneId = A, to: DroneId = B) -> list[bool]:
    """Whether each of `copies` sends from `sender` to `to` arrived, in sending order."""
    for k in range(copies):
        net.endpoint(sender).publish("k", k.to_bytes(4, "big"), to=to)
    land_all(net)
    landed = {int.from_bytes(payload, "big") for _, payload in net.endpoint(to).drain()}
    return [k in landed for k in range(copies)]


def runs_of_losses(arrived: list[bool]) -> list[int]:
    runs, current = [], 0
    for ok in arrived:
        if not ok:
            current += 1
        elif current:
            runs.append(current)
            current = 0
    return runs


def test_burst_loss_keeps_its_mean_and_loses_in_runs() -> None:
    burst = BurstLoss.with_mean(0.05, burst_copies=8.0)
    assert burst.mean_loss == pytest.approx(0.05)
    clock = VirtualClock()
    net = MemoryNetwork([A, B, C], LinkModel(burst=burst), np.random.default_rng(3), clock)
    arrived = send_many(net, 40_000)
    assert 1 - sum(arrived) / len(arrived) == pytest.approx(0.05, rel=0.25)
    assert np.mean(runs_of_losses(arrived)) == pytest.approx(8.0, rel=0.3)
    # Independent loss at the same mean: runs of about one.
    net, _ = network(loss=0.05, seed=3)
    assert np.mean(runs_of_losses(send_many(net, 40_000))) < 1.2


def test_per_link_loss_is_asymmetric() -> None:
    clock = VirtualClock()
    link = LinkModel(per_link=((A, B, 0.5),))
    net = MemoryNetwork([A, B, C], link, np.random.default_rng(4), clock)
    a_to_b = send_many(net, 2000, A, B)
    b_to_a = send_many(net, 2000, B, A)
    assert 0.4 < 1 - np.mean(a_to_b) < 0.6
    assert all(b_to_a)


def test_a_partition_cuts_one_drone_off_for_its_window() -> None:
    clock = VirtualClock()
    link = LinkModel(partitions=(Partition(C, 5.0, 7.0),))
    net = MemoryNetwork([A, B, C], link, np.random.default_rng(5), clock)
    for now, reaches_c in ((4.9, True), (5.0, False), (6.9, False), (7.0, True)):
        clock.now = now
        assert send_many(net, 1, A, C) == [reaches_c]
        assert send_many(net, 1, C, B) == [reaches_c]
        assert send_many(net, 1, A, B) == [True]


def test_bad_loss_models_are_refused() -> None:
    with pytest.raises(ValueError, match="burst"):
        LinkModel(loss=0.1, burst=BurstLoss.with_mean(0.1, 4.0))
    with pytest.raises(ValueError, match="end"):
        BurstLoss(p_enter=0.1, p_leave=0.0)
    with pytest.raises(ValueError, match="partition"):
        LinkModel(partitions=(Partition(A, 2.0, 1.0),))
