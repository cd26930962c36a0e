"""The drone shell's intake policy, on its own: no bus, no Zenoh, no clock."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from launcher.planning.plan import PlannedMission, PlanRequest, plan_mission
from swarmd import codec
from swarmd.core import events as ev
from swarmd.core.messages import (
    Commit,
    Decide,
    DroneId,
    Evidence,
    Header,
    Message,
    MessageKind,
    Withdraw,
    kind_of,
)
from swarmd.core.node import Node, Phase
from swarmd.core.reasons import Reason
from swarmd.crypto import PairwiseMacs, Signer
from swarmd.errors import ConfigError
from swarmd.intake import HELD_PER_SENDER, DeliberateLoss, Intake
from swarmd.mission import protocol_params
from swarmd.replays import Copies
from swarmd.transport import keys

ME, PEER, OTHER = DroneId(0), DroneId(1), DroneId(2)


@functools.cache
def planned() -> PlannedMission:
    return plan_mission(PlanRequest(drones=5, dim=2, seed=3, waypoints=3, faults=0))


def mission() -> str:
    return planned().manifest.mission_id


def make_node(step: int = 1, phase: Phase = Phase.COMMIT) -> Node:
    p = planned()
    offsets = tuple(s.offset_enu_m for s in p.clues[ME].steps)
    node = Node(protocol_params(p.manifest), ME, offsets, np.random.default_rng(0))
    node.step, node.phase = step, phase
    return node


def make_intake(*, hooked: bool = False) -> Intake:
    p = planned()
    signer = Signer.from_hex(p.clues[ME].private_key)
    macs = PairwiseMacs(signer, p.manifest.drone_keys, ME, mission())
    return Intake(mission(), codec.Decoder.from_manifest(p.manifest), macs, hooked=hooked)


def signed(message: Message) -> bytes:
    sender = message.header.sender
    return codec.encode(message, Signer.from_hex(planned().clues[sender].private_key))


def sample(message: Message) -> tuple[str, bytes]:
    """`message` as a peer puts it on the bus: on its key, framed with MAC tags."""
    h = message.header
    sender = h.sender
    signer = Signer.from_hex(planned().clues[sender].private_key)
    macs = PairwiseMacs(signer, planned().manifest.drone_keys, sender, mission())
    key = keys.message(mission(), h.step, kind_of(message), sender)
    return key, codec.frame(signed(message), macs)


def hdr(step: int, sender: DroneId = PEER, attempt: int = 0) -> Header:
    return Header(mission(), step, attempt, sender)


def commit(step: int, sender: DroneId = PEER, attempt: int = 0) -> Commit:
    return Commit(hdr(step, sender, attempt), bytes(32))


def decide(step: int, sender: DroneId = PEER) -> Decide:
    return Decide(hdr(step, sender), (1.0, 2.0), (), (), b"")


def admit(intake: Intake, node: Node, samples: list[tuple[str, bytes]]) -> list[ev.Event]:
    drain = intake.sort(samples, node.step)
    return intake.admit(drain.frames, node, 5.0) + intake.admit(drain.decides, node, 5.0)


def received(events: list[ev.Event]) -> list[Message]:
    return [e.message for e in events if isinstance(e, ev.Received)]


def test_sort_sends_rf_and_foreign_keys_apart_and_defers_current_decides() -> None:
    intake = make_intake()
    rf_key = f"{keys.all_gnss_emitters(mission()).removesuffix('*')}jam-1"
    telemetry = keys.telemetry(mission(), PEER)
    samples = [(rf_key, b"rf"), (telemetry, b"t"), sample(decide(1)), sample(commit(1))]
    drain = intake.sort(samples, step=1)
    assert drain.rf == [b"rf"]
    assert drain.other == [(telemetry, b"t")]
    assert [slot for _, _, slot in drain.frames] == [(1, "commit")]
    assert [slot for _, _, slot in drain.decides] == [(1, "decide")]


def test_a_hooked_intake_defers_nothing_and_sets_nothing_aside() -> None:
    intake, node = make_intake(hooked=True), make_node(step=2)
    drain = intake.sort([sample(decide(2)), sample(commit(0))], step=2)
    assert drain.decides == [] and len(drain.frames) == 2
    events = intake.admit(drain.frames, node, 5.0)
    assert len(received(events)) == 2 and intake.stale_dropped == 0


def test_a_finished_steps_frame_is_dropped_by_key_undecoded() -> None:
    intake, node = make_intake(), make_node(step=2)
    key, _ = sample(commit(0))
    events = admit(intake, node, [(key, b"not even msgpack")])
    assert events == [] and intake.stale_dropped == 1


def test_evidence_of_any_step_and_abstains_of_the_step_left_are_decoded() -> None:
    intake, node = make_intake(), make_node(step=2)
    first, second = signed(commit(0, OTHER)), signed(Commit(hdr(0, OTHER), bytes([1]) * 32))
    proof = Evidence(hdr(0), OTHER, (first, second))
    events = admit(intake, node, [sample(proof)])
    assert received(events)[0] == proof
    relayed = [e for e in events if isinstance(e, ev.Received) and e.relayed]
    assert [e.envelope for e in relayed] == [first, second]
    assert intake.stale_dropped == 0


def test_a_quoted_envelope_that_does_not_verify_is_rejected_by_reason() -> None:
    intake, node = make_intake(), make_node(step=0)
    good = signed(commit(0, OTHER))
    forged = good[:-1] + bytes([good[-1] ^ 1])
    events = admit(intake, node, [sample(Evidence(hdr(0), OTHER, (good, forged)))])
    assert [e.reason for e in events if isinstance(e, ev.Rejected)] == [Reason.BAD_SIGNATURE]


def test_a_bad_mac_is_an_outsiders_refusal_not_an_exception() -> None:
    intake, node = make_intake(), make_node(step=1)
    key, frame = sample(commit(1))
    events = admit(intake, node, [(key, frame[:-1] + bytes([frame[-1] ^ 1]))])
    # Flipping the last byte breaks the last drone's tag; ours (drone 0) is intact...
    assert received(events)
    tags = 5 * 8
    broken = bytearray(frame)
    broken[len(frame) - tags] ^= 1  # ...flipping the first tag's byte breaks ours
    # Nothing authenticated it: counted with the outsiders, not fed to the core.
    assert admit(intake, node, [(key, bytes(broken))]) == []
    assert intake.outsiders == {Reason.BAD_MAC: 1}


def test_the_step_lefts_decides_wait_until_we_are_at_our_next_point() -> None:
    intake, node = make_intake(), make_node(step=1, phase=Phase.FLY)
    assert admit(intake, node, [sample(decide(0))]) == []
    assert intake.held_keys() == [keys.message(mission(), 0, MessageKind.DECIDE, PEER)]
    assert intake.release(node, 6.0) == []  # still flying
    node.phase = Phase.MEASURE
    [event] = intake.release(node, 7.0)
    assert isinstance(event, ev.Received) and event.message == decide(0)
    assert event.now == 7.0 and intake.held == 0


def test_messages_for_a_later_step_or_attempt_are_held_and_fed_when_due() -> None:
    intake, node = make_intake(), make_node(step=1)
    later = [commit(2), commit(1, attempt=1)]
    assert received(admit(intake, node, [sample(m) for m in later])) == []
    assert intake.held == 2
    assert intake.release(node, 6.0) == []  # nothing changed since they came
    node.attempt = 1
    assert received(intake.release(node, 6.0)) == [commit(1, attempt=1)]
    node.step, node.attempt = 2, 0
    assert received(intake.release(node, 7.0)) == [commit(2)]
    assert intake.held == 0


def test_held_messages_that_became_stale_go_to_the_core_to_be_counted() -> None:
    intake, node = make_intake(), make_node(step=1)
    admit(intake, node, [sample(commit(2))])
    node.step = 3
    assert received(intake.release(node, 6.0)) == [commit(2)]  # placement: stale


def test_early_arrivals_are_bounded_per_sender() -> None:
    intake, node = make_intake(), make_node(step=1)
    flood = [sample(Withdraw(hdr(2, attempt=a), "x")) for a in range(HELD_PER_SENDER + 3)]
    events = admit(intake, node, flood)
    assert [e.reason for e in events if isinstance(e, ev.Rejected)] == [Reason.BUFFER_FULL] * 3
    assert intake.held == HELD_PER_SENDER
    # Another sender still has all its room.
    admit(intake, node, [sample(commit(2, OTHER))])
    assert intake.held == HELD_PER_SENDER + 1 and intake.overflow == {"1": 3}


def test_samples_before_the_start_are_held_bounded_and_handed_over_once() -> None:
    intake = make_intake()
    key, frame = sample(commit(0))
    intake.hold_until_start([(key, frame)] * (HELD_PER_SENDER + 1))
    assert intake.held == HELD_PER_SENDER
    assert intake.take_started() == [(key, frame)] * HELD_PER_SENDER
    assert intake.take_started() == [] and intake.held == 0


@pytest.mark.parametrize("kind", [MessageKind.COMMIT, MessageKind.DECIDE])
def test_garbage_on_a_protocol_key_is_counted_never_raised(kind: MessageKind) -> None:
    intake, node = make_intake(), make_node(step=0)
    key = keys.message(mission(), 0, kind, PEER)
    events = admit(intake, node, [(key, b"\xc1"), (key, b""), (key, bytes(5000))])
    assert events == [] and intake.outsiders.total() == 3


def test_deliberate_loss_drops_a_seeded_share_of_protocol_frames_only() -> None:
    def dropped(seed: int) -> tuple[int, list[bytes]]:
        intake, node = make_intake(), make_node(step=1)
        intake.test_drop = DeliberateLoss(0.3, seed)
        rf_key = f"{keys.all_gnss_emitters(mission()).removesuffix('*')}jam-1"
        frames = [sample(Withdraw(hdr(1, attempt=a), "x")) for a in range(200)]
        drain = intake.sort([*frames, (rf_key, b"rf")], node.step)
        assert drain.rf == [b"rf"]  # the RF environment is physics, not a link
        return intake.test_dropped, [payload for _, payload, _ in drain.frames]

    count, kept = dropped(seed=5)
    assert 40 < count < 80 and count + len(kept) == 200
    assert dropped(seed=5) == (count, kept)  # seeded: the same frames every run


@pytest.mark.parametrize("fraction", [-0.1, 1.0, float("nan")])
def test_a_deliberate_loss_outside_zero_to_one_is_refused(fraction: float) -> None:
    with pytest.raises(ConfigError, match="test-drop-fraction"):
        DeliberateLoss(fraction, 0)


def make_replay_intake() -> Intake:
    intake = make_intake()
    intake.copies = Copies()
    return intake


def test_a_replayed_commit_is_dropped_before_decoding_and_counted_with_the_outsiders() -> None:
    intake, node = make_replay_intake(), make_node(step=1)
    frame = sample(commit(1))
    assert received(admit(intake, node, [frame])) == [commit(1)]
    assert admit(intake, node, [frame, frame]) == []
    assert intake.outsiders == {Reason.REPLAY: 2}


def test_a_resent_decide_goes_to_the_core_as_a_duplicate_a_stale_copy_is_a_replay() -> None:
    intake, node = make_replay_intake(), make_node(step=1)
    frame = sample(decide(1))
    admit(intake, node, [frame])
    # Answers to an abstainer or an ask are byte-identical: the core counts them.
    assert received(admit(intake, node, [frame])) == [decide(1)]
    node.step = 3  # two steps on: nobody honest sends step 1's Decide again
    assert admit(intake, node, [frame]) == [] and intake.outsiders == {Reason.REPLAY: 1}


def test_a_late_frame_never_taken_in_is_stale_not_a_replay() -> None:
    intake, node = make_replay_intake(), make_node(step=3)
    assert admit(intake, node, [sample(commit(1))]) == []
    assert intake.stale_dropped == 1 and not intake.outsiders


def test_samples_before_the_start_cannot_open_a_bucket_per_key() -> None:
    intake = make_intake()
    rf = keys.all_gnss_emitters(mission()).removesuffix("*")
    prefix = keys.all_messages(mission()).removesuffix("**")
    samples = [(f"{rf}e{i}", b"x") for i in range(100)]
    samples += [(f"{prefix}0/commit/{i}", b"x") for i in range(5, 105)]  # not roster ids
    samples += [(f"{prefix}0/commit/0{int(PEER)}", b"x")] * 20  # one id, spelt with a 0
    intake.hold_until_start(samples)
    assert intake.held == 3 * HELD_PER_SENDER
