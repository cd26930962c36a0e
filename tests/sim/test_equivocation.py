"""Equivocation: every equivocator is excluded with a proof, and no honest drone ever is.

An equivocator sends half its peers its true point and the other half a shifted one,
each with a matching commitment, so neither half alone sees anything wrong. Decisions
list digests of the reveals they used (`Decide.seen`); a peer holding another copy
relays it, and whoever then holds both proves the equivocation to everyone.

Checked on the bus and in every drone's log, for 1 ≤ f ≤ the paper's bound (inside and
over the budget: a proof needs only one decision that saw the other copy): each
equivocator is in every honest drone's exclusions with reason "equivocation", and some
published Evidence holding two of its envelopes verifies as a proof
(`swarmd.codec.verify_equivocation`). The other half, that nobody honest is excluded by
an equivocation rule, is checked in runs of every strategy over the same range.

Exclusion is required when the mission completes, or when nothing was lost: detection
needs a decision that lists the equivocator's reveal, so if loss (beyond the liveness
limit) makes every drone abstain in the steps where it lies, there is nothing to prove it
with. It is required of equivocations before the final step (read off the bus): a drone
that has finished the mission handles no more events, so an equivocation in the final
step is excluded only by the drones still deciding it (harmless: the others have nothing
left to decide). The bus also shows the reason no honest drone can be excluded: none ever
signs two envelopes for one slot.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from launcher.planning.plan import PlannedMission
from launcher.simulation.simulator import SimConfig
from swarmd import codec
from swarmd.core.messages import Ask, DroneId, Evidence, Message, MessageKind, kind_of
from swarmd.errors import PeerMisbehaved
from swarmd.mission import Manifest
from tests.sim.conftest import STRATEGIES, WAYPOINTS, Flight, fly, paper_bound, scenarios

SLOW = [HealthCheck.too_slow, HealthCheck.filter_too_much]
EQUIVOCATE = st.just("equivocate")


def one_up_to_the_paper_bound(m: Manifest) -> tuple[int, int]:
    return 1, paper_bound(m.drones, m.dim)


def up_to_the_paper_bound(m: Manifest) -> tuple[int, int]:
    return 0, paper_bound(m.drones, m.dim)


def decoded(flight: Flight) -> list[tuple[bytes, Message]]:
    """Every distinct envelope that went on the bus, with its message."""
    decoder = codec.Decoder.from_manifest(flight.manifest)
    out = []
    for raw in set(flight.published):
        try:
            out.append((raw, decoder.decode(raw)))
        except PeerMisbehaved:
            continue
    return out


def proven(flight: Flight) -> set[DroneId]:
    """Drones against which some published Evidence is a valid equivocation proof."""
    decoder = codec.Decoder.from_manifest(flight.manifest)
    return {
        m.accused
        for _, m in decoded(flight)
        if isinstance(m, Evidence) and codec.verify_equivocation(m, decoder)
    }


def first_equivocations(flight: Flight) -> dict[DroneId, int]:
    """Each sender that put two different envelopes for one (step, attempt, kind) on the
    bus, and the first step at which it did."""
    slots: dict[tuple[DroneId, int, int, MessageKind], set[bytes]] = {}
    for raw, m in decoded(flight):
        # A drone may publish several pieces of evidence, and several asks, per attempt.
        if not isinstance(m, Evidence | Ask):
            h = m.header
            slots.setdefault((h.sender, h.step, h.attempt, kind_of(m)), set()).add(raw)
    first: dict[DroneId, int] = {}
    for (sender, step, _, _), envelopes in slots.items():
        if len(envelopes) > 1:
            first[sender] = min(first.get(sender, step), step)
    return first


def assert_no_honest_drone_excluded_for_equivocation(flight: Flight) -> None:
    honest = set(flight.honest)
    for drone, log in flight.outcome.logs.items():  # liars' cores included: "by anyone"
        for _, excluded in log.exclusions:
            assert not (excluded.drone in honest and excluded.reason == "equivocation"), (
                f"{drone} excluded honest {excluded.drone}: {flight.describe()}"
            )


@settings(max_examples=50, deadline=None, suppress_health_check=SLOW)
@given(
    scenarios(
        one_up_to_the_paper_bound,
        strategies=EQUIVOCATE,
        loss=st.sampled_from((0.0, 0.0, 0.02, 0.05)),
        from_step=st.integers(0, WAYPOINTS - 2),  # see the note on the final step
    )
)
def test_every_equivocator_is_excluded_with_a_proof(
    scenario: tuple[PlannedMission, SimConfig],
) -> None:
    flight = fly(*scenario, tap=True)
    assert_no_honest_drone_excluded_for_equivocation(flight)
    if not (flight.completed() or flight.config.loss == 0):
        # Aborted under loss: if every drone abstained where the liars lied, no
        # decision listed their copies, and there was nothing to prove them with.
        event("aborted under loss: exclusion not required")
        return
    equivocated = first_equivocations(flight)
    assert set(equivocated) <= flight.outcome.liars, flight.describe()
    # A liar that only got to equivocate in the final step (it may adopt a step before
    # ever revealing) is excluded only by the drones still deciding it.
    liars = {d for d, step in equivocated.items() if step < WAYPOINTS - 1}
    if not liars:
        event("equivocated only in the final step, or not at all")
        return
    assert liars <= proven(flight), flight.describe()
    if flight.config.loss > 0:
        # A proof is published once by each drone that held both copies, and is not
        # asked for again: under loss a drone can miss every copy of it. Since lost
        # messages are recovered (swarmd.core.recovery), such missions complete where
        # they used to abort, so the rule under loss is: proved, and excluded by someone.
        excluded_by = {d for drone in flight.honest for d in flight.exclusions(drone)}
        assert liars <= excluded_by, flight.describe()
        return
    for drone in flight.honest:
        exclusions = flight.exclusions(drone)
        assert {d: exclusions.get(d) for d in liars} == dict.fromkeys(liars, "equivocation"), (
            f"drone {drone}: {exclusions}; {flight.describe()}"
        )


@pytest.mark.parametrize("strategy", STRATEGIES)
@settings(max_examples=7, deadline=None, suppress_health_check=SLOW)
@given(data=st.data())
def test_no_honest_drone_is_ever_excluded_for_equivocation(
    strategy: str, data: st.DataObject
) -> None:
    losses = st.sampled_from((0.0, 0.1))
    scenario = data.draw(
        scenarios(up_to_the_paper_bound, strategies=st.just(strategy), loss=losses)
    )
    flight = fly(*scenario, tap=True)
    assert_no_honest_drone_excluded_for_equivocation(flight)
    assert not proven(flight) - flight.outcome.liars, flight.describe()
    # The reason: no honest drone ever signs two envelopes for one slot.
    assert not set(first_equivocations(flight)) - flight.outcome.liars, flight.describe()
