"""The simulator's network: a `Bus` per drone, seeded latency, loss and addressing."""

from __future__ import annotations

import numpy as np
import pytest

from launcher.simulation.simulator import VirtualClock
from swarmd.core.messages import DroneId
from swarmd.transport.memory import LinkModel, MemoryNetwork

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
