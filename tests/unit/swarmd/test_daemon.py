"""The daemon loop over a hand-written in-process bus, on a fake clock.

Several daemons share one `FakeNetwork` and one `FakeClock`; the harness turns each
daemon once, then moves the clock to the earliest moment any of them wants to wake.
Nothing sleeps and nothing touches a socket: a whole mission runs in about a second.
"""

from __future__ import annotations

import json
import math
import random
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest

from adversary.emitter import forged_credential
from launcher.planning.plan import PlannedMission, PlanRequest, plan_mission
from launcher.results.logs import read_log as fold_log
from swarmd import eventlog
from swarmd.codec import encode, frame
from swarmd.core import events as ev
from swarmd.core.messages import DroneId, Evidence, Header, Message, MessageKind, Reveal, Withdraw
from swarmd.core.node import Node
from swarmd.core.node import Phase as NodePhase
from swarmd.core.reasons import Reason
from swarmd.crypto import PairwiseMacs, Signer
from swarmd.daemon import EXIT_CRASHED, Daemon, DaemonConfig, ExitStatus
from swarmd.eventlog import EventLog, read_log, to_json
from swarmd.hooks import HookOutput, Post
from swarmd.replay import replay
from swarmd.transport import keys
from swarmd.vehicle import rf
from swarmd.vehicle.autopilot import AutopilotState, AutopilotVehicle, VehicleFault
from swarmd.vehicle.base import VehicleEvent, VehicleSpec, spec_for
from swarmd.vehicle.kinematic import KinematicVehicle

TIME_SCALE = 20.0
MISSION_LIMIT_WALL_S = 600.0  # fake seconds; a 2-step mission needs about 10


@dataclass
class FakeClock:
    now: float = 1000.0

    def __call__(self) -> float:
        return self.now


@dataclass
class FakeNetwork:
    clock: FakeClock
    buses: dict[DroneId, FakeBus] = field(default_factory=dict)

    def join(self, me: DroneId) -> FakeBus:
        self.buses[me] = FakeBus(self, me)
        return self.buses[me]

    def broadcast(self, sender: FakeBus, key: str, payload: bytes) -> None:
        for bus in self.buses.values():
            if bus is not sender and bus.up:
                bus.inbox.append((key, payload))


@dataclass
class FakeBus:
    """`swarmd.transport.base.Bus`: instant delivery to every other live bus."""

    network: FakeNetwork
    me: DroneId
    inbox: list[tuple[str, bytes]] = field(default_factory=list)
    sent: list[tuple[str, bytes]] = field(default_factory=list)
    up: bool = True
    closes: int = 0
    overflow: int = 0
    quieted: tuple[str, ...] = ()

    def publish(self, key: str, payload: bytes, to: DroneId | None = None) -> None:
        assert self.closes == 0, "published after close"
        self.sent.append((key, payload))
        self.network.broadcast(self, key, payload)

    def drain(self) -> list[tuple[str, bytes]]:
        items, self.inbox = self.inbox, []
        return items

    def wait(self, timeout_s: float) -> None:
        self.network.clock.now += max(timeout_s, 1e-3)

    def quiet(self, prefixes: tuple[str, ...]) -> None:
        self.quieted = prefixes

    def alive(self) -> frozenset[DroneId]:
        return frozenset(d for d, b in self.network.buses.items() if b.up)

    def close(self) -> None:
        self.closes += 1
        self.up = False


@pytest.fixture(scope="module")
def planned() -> PlannedMission:
    return plan_mission(PlanRequest(drones=5, dim=2, seed=3, waypoints=2, faults=0))


@pytest.fixture
def network() -> FakeNetwork:
    return FakeNetwork(FakeClock())


def make_daemon(
    planned: PlannedMission,
    network: FakeNetwork,
    drone: int,
    log_dir: Path,
    **kwargs: Any,
) -> Daemon:
    manifest, clue = planned.manifest, planned.clues[drone]
    spec = spec_for(manifest, drone, seed=drone)
    vehicle = kwargs.pop("vehicle", None) or KinematicVehicle(spec, random.Random(drone))
    log = EventLog(log_dir / f"drone-{drone}.jsonl", drone, wall_clock=network.clock)
    config = kwargs.pop("config", DaemonConfig(time_scale=TIME_SCALE, start_wait_s=5.0))
    return Daemon(
        manifest,
        clue,
        network.join(DroneId(drone)),
        vehicle,
        log,
        config=config,
        clock=network.clock,
        rng=np.random.default_rng(100 + drone),
        **kwargs,
    )


def fly(daemons: list[Daemon], clock: FakeClock) -> dict[int, ExitStatus]:
    """Turn every daemon until all have exited, then shut it down as `Daemon.run` would."""
    done: dict[int, ExitStatus] = {}
    deadline = clock.now + MISSION_LIMIT_WALL_S
    while len(done) < len(daemons):
        assert clock.now < deadline, "mission did not end"
        for d in daemons:
            if int(d.me) not in done and (status := d.turn()) is not None:
                done[int(d.me)] = status
                d.shutdown(status)
        live = [d.wait_s() for d in daemons if int(d.me) not in done]
        clock.now += max(min(live, default=0.0), 1e-3)
    return done


def events(log_dir: Path, drone: int, name: str) -> list[dict[str, Any]]:
    # Through the strict reader, so that every log these tests write must fit the schema.
    entries = read_log(log_dir / f"drone-{drone}.jsonl")
    return [to_json(e) for e in entries if e.record.kind == name]


@pytest.fixture
def log_dir(tmp_path: Path) -> Iterator[Path]:
    yield tmp_path


def test_five_daemons_fly_the_mission_and_every_decision_replays(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    daemons = [make_daemon(planned, network, i, log_dir) for i in range(5)]
    done = fly(daemons, network.clock)
    assert {s.code for s in done.values()} == {0}
    truth = planned.truth.waypoints_enu_m
    for i in range(5):
        decided = events(log_dir, i, "decided")
        assert [r["step"] for r in decided] == [0, 1]
        # When our position went out, per step: where the consensus latency starts.
        revealed = events(log_dir, i, "revealed")
        assert [(r["step"], r["attempt"]) for r in revealed] == [(0, 0), (1, 0)]
        assert all(r["t_wall"] <= d["t_wall"] for r, d in zip(revealed, decided, strict=True))
        for r in decided:
            error_m = float(np.linalg.norm(np.subtract(r["waypoint_enu_m"], truth[r["step"]])))
            assert error_m < planned.manifest.error_bound_m
        assert replay(log_dir / f"drone-{i}.jsonl", planned.manifest) == []
        [start] = events(log_dir, i, "start")
        assert start["roster"] == [0, 1, 2, 3, 4] and start["time_scale"] == TIME_SCALE
        [exit_] = events(log_dir, i, "exit")
        assert exit_["code"] == 0 and exit_["reason"] == "finished"
        assert events(log_dir, i, "finished")


def test_every_log_line_has_the_common_fields(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    fly([make_daemon(planned, network, i, log_dir) for i in range(5)], network.clock)
    names = set()
    lines = (log_dir / "drone-2.jsonl").read_text().splitlines()
    for line in lines:
        record = json.loads(line)
        assert {"t_wall", "t_mission", "drone", "event"} <= set(record)
        assert record["drone"] == 2
        names.add(record["event"])
    assert {"start", "phase", "fly", "decided", "finished", "membership", "exit"} <= names
    # The schema reads every line back as it was written, the versioned header first.
    entries = read_log(log_dir / "drone-2.jsonl")
    assert entries[0].record == eventlog.Header(eventlog.SCHEMA_VERSION)
    assert [to_json(e) for e in entries] == [json.loads(line) for line in lines]


def test_telemetry_is_published_a_few_times_a_second(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    daemons = [make_daemon(planned, network, i, log_dir) for i in range(5)]
    started = network.clock.now
    fly(daemons, network.clock)
    wall_s = network.clock.now - started
    bus = network.buses[DroneId(1)]
    reports = [
        msgpack.unpackb(p)
        for k, p in bus.sent
        if k == keys.telemetry(planned.manifest.mission_id, DroneId(1))
    ]
    assert 1 <= len(reports) / wall_s <= 5
    assert set(reports[-1]) == {
        "drone",
        "step",
        "attempt",
        "phase",
        "pos_enu_m",
        "withheld",
        "t_mission",
    }


def test_the_loop_wakes_for_fixes_only_while_the_core_uses_them(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    # Flying and measuring, the next fix bounds the sleep; from committing until the
    # next flight only deadlines, timers and telemetry do (here: MAX_WAIT_S).
    config = DaemonConfig(time_scale=TIME_SCALE, start_wait_s=5.0, telemetry_period_s=60.0)
    daemons = [make_daemon(planned, network, i, log_dir, config=config) for i in range(5)]
    fix_wait = daemons[0].vehicle.poll_interval_s / TIME_SCALE
    waits: dict[NodePhase, set[float]] = {}
    for _ in range(10_000):
        for d in daemons:
            d.turn()
        if daemons[0].node.phase is NodePhase.DONE:
            break
        waits.setdefault(daemons[0].node.phase, set()).add(round(daemons[0].wait_s(), 6))
        network.clock.now += max(min(d.wait_s() for d in daemons), 1e-3)
    assert max(waits[NodePhase.FLY] | waits[NodePhase.MEASURE]) <= fix_wait
    assert max(waits[NodePhase.COMMIT]) > fix_wait


def test_a_drone_that_vanishes_is_dropped_and_the_rest_finish(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    daemons = [make_daemon(planned, network, i, log_dir) for i in range(5)]
    network.buses[DroneId(4)].up = False  # its token is gone and it hears nothing
    done = fly(daemons[:4], network.clock)
    assert {s.code for s in done.values()} == {0}
    for i in range(4):
        assert any(r["alive"] == [0, 1, 2, 3] for r in events(log_dir, i, "membership"))
        assert all(4 not in r["inliers"] for r in events(log_dir, i, "decided"))


def test_start_waits_for_the_roster_then_gives_up_after_start_wait(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    config = DaemonConfig(time_scale=TIME_SCALE, start_wait_s=7.0)
    lonely = make_daemon(planned, network, 0, log_dir, config=config)
    begun = network.clock.now
    while lonely.t0 is None:
        assert lonely.turn() is None
        network.clock.now += lonely.wait_s()
    assert network.clock.now - begun == pytest.approx(7.0, abs=0.1)
    [start] = events(log_dir, 0, "start")
    assert start["alive"] == [0] and start["waited_s"] == pytest.approx(7.0, abs=0.1)


@dataclass
class Equivocator:
    """Reveals two different positions (to everyone: pub/sub has no per-peer send)."""

    seen: list[tuple[str, Message | None]] = field(default_factory=list)

    def outgoing(self, message: Message, node: Node, now_s: float) -> list[HookOutput]:
        if isinstance(message, Reveal):
            other = Reveal(
                message.header, (message.pos_enu_m[0] + 40.0, *message.pos_enu_m[1:]), message.nonce
            )
            return [Post(message), Post(other, delay_s=0.01)]
        return [Post(message)]

    def wake(self, node: Node, now_s: float) -> list[HookOutput]:
        return []

    def observe(self, key: str, payload: bytes, message: Message | None, now_s: float) -> None:
        self.seen.append((key, message))


def test_an_equivocating_hook_is_caught_and_excluded(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    hook = Equivocator()
    daemons = [make_daemon(planned, network, i, log_dir) for i in range(4)]
    daemons.append(make_daemon(planned, network, 4, log_dir, outgoing=hook))
    done = fly(daemons, network.clock)
    assert all(done[i].code == 0 for i in range(4))
    for i in range(4):
        [excluded] = events(log_dir, i, "excluded")
        assert excluded["excluded"] == 4 and excluded["reason"] == "equivocation"
        assert excluded["drone"] == i
        # What `swarm run` reports reads the same line: the peer, not the logger.
        folded = fold_log(log_dir / f"drone-{i}.jsonl")
        assert folded.exclusions == [(excluded["step"], ev.Excluded(DroneId(4), "equivocation"))]
    assert any(m is not None for _, m in hook.seen)


def test_garbage_and_bad_rf_are_counted_by_reason_and_a_forged_jammer_acts_not(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    daemons = [make_daemon(planned, network, i, log_dir) for i in range(5)]
    mission = planned.manifest.mission_id
    outsider = network.join(DroneId(99))
    fly_until_started(daemons, network.clock)
    outsider.publish(keys.raw_message(mission, 0, DroneId(0)), b"\xc1 not msgpack")
    outsider.publish(keys.gnss_emitter(mission, "x"), b"nonsense")
    # Issue 19's jammer, signed with a key of the outsider's own: it covers everyone.
    jam = rf.Emitter("j", "jam", planned.manifest.launch_enu_m, rf.MAX_RANGE_M)
    forged = forged_credential(mission, jam)
    sign = forged.signer.sign
    raw = rf.encode(jam, sent_s=time.time(), authorisation=forged.authorisation_bytes, sign=sign)
    outsider.publish(keys.gnss_emitter(mission, "j"), raw)
    outsider.up = False
    done = fly(daemons, network.clock)
    assert {s.code for s in done.values()} == {0}  # refused: nobody was jammed
    [exit_] = events(log_dir, 0, "exit")
    # Counted with the outsiders' refusals where those are apart (docs/security.md §4).
    assert exit_["rejections"].get("bad_rf", 0) + exit_.get("outsiders", {}).get("bad_rf", 0) == 2
    assert daemons[0].rf.refused == {"malformed": 1, "unauthorised": 1}
    assert not events(log_dir, 0, "withdrew")


def test_frames_for_a_finished_step_are_dropped_by_key_but_evidence_and_its_decides(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    daemons = [make_daemon(planned, network, i, log_dir) for i in range(5)]
    mission = planned.manifest.mission_id
    outsider = network.join(DroneId(99))
    while daemons[0].node.step < 1:  # step 0 decided: its frames are stale now
        for d in daemons:
            d.turn()
        network.clock.now += max(min(d.wait_s() for d in daemons), 1e-3)
    assert daemons[0].node.phase is NodePhase.FLY
    garbage = b"\xc1 not msgpack"
    before, before_out = daemons[0].rejections, daemons[0].outsiders
    for phase in (
        MessageKind.COMMIT,
        MessageKind.DECIDE,
        MessageKind.EVIDENCE,
        MessageKind.ABSTAIN,
    ):
        outsider.publish(keys.message(mission, 0, phase, DroneId(1)), garbage)
    daemons[0].turn()
    outsider.up = False
    new = daemons[0].rejections - before
    # The commitment is not decoded at all (no "malformed"); the evidence is, at once,
    # since a proof excludes whatever the step it was proved in, and so is the
    # abstention, which asks for the Decide the drone holds back. The peer's Decide is
    # held while the drone flies: it can only expose an equivocation now, not move anyone.
    # Garbage is nobody's: it is counted with the outsiders, not the insiders.
    assert new[Reason.STALE_STEP] == 1 and Reason.MALFORMED not in new
    assert (daemons[0].outsiders - before_out)[Reason.MALFORMED] == 2
    while daemons[0].node.phase is NodePhase.FLY:
        for d in daemons:
            d.turn()
        network.clock.now += max(min(d.wait_s() for d in daemons), 1e-3)
    # At its next point it is decoded (and refused) before the drone commits.
    assert (daemons[0].outsiders - before_out)["malformed"] == 3
    assert daemons[0].node.phase is NodePhase.MEASURE
    assert set(fly(daemons, network.clock).values()) == {ExitStatus(0, "finished")}


def test_peers_decides_in_the_drain_that_completes_our_reveals_are_not_decoded_now(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    daemons = [make_daemon(planned, network, i, log_dir) for i in range(5)]
    late, peers = daemons[0], daemons[1:]
    while not late.node.round.revealed:
        for d in daemons:
            d.turn()
        network.clock.now += max(min(d.wait_s() for d in daemons), 1e-3)
    # Drone 0 has revealed, then falls behind (a busy core): its peers reveal, decide and
    # fly on, and their Decides go out as they reach their next points, while its inbox
    # fills up.
    while any(p.node.step == 0 or p.node.phase is NodePhase.FLY for p in peers):
        for p in peers:
            p.turn()
        network.clock.now += max(min(p.wait_s() for p in peers), 1e-3)
    assert isinstance(late.bus, FakeBus)
    inbox = late.bus.inbox
    held = [k for k, _ in inbox if keys.step_and_phase(late.mission, k) == (0, "decide")]
    assert len(held) == 4 and late.node.step == 0
    late.turn()
    # It solved on the reveals and moved on; the Decides wait until it reaches its next
    # point, as Decides that arrive after it moved on do.
    [decided] = events(log_dir, 0, "decided")
    assert late.node.step == 1 and not decided["adopted"]
    assert sorted(late.intake.held_keys()) == sorted(held)
    # And the rest of step 0's Decides no longer wake its loop.
    bus = late.bus
    assert isinstance(bus, FakeBus)
    assert bus.quieted == (keys.phase_prefix(late.mission, 0, MessageKind.DECIDE),)
    assert set(fly(daemons, network.clock).values()) == {ExitStatus(0, "finished")}


def test_a_signed_envelope_needs_its_senders_tag_and_a_bad_quote_is_not_published(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    daemons = [make_daemon(planned, network, i, log_dir) for i in range(5)]
    mission, drone_keys = planned.manifest.mission_id, planned.manifest.drone_keys
    insider = Signer.from_hex(planned.clues[1].private_key)
    outsider = network.join(DroneId(99))
    fly_until_started(daemons, network.clock)
    # An outsider holding drone 1's signed envelope (but not its MAC keys) frames it
    # with tags of its own: every receiver refuses it before the core sees it.
    withdraw = encode(Withdraw(Header(mission, 0, 0, DroneId(1)), "no_fix"), insider)
    forged = frame(withdraw, PairwiseMacs(Signer.generate(), drone_keys, 1, mission))
    outsider.publish(keys.raw_message(mission, 0, DroneId(1)), forged)
    # Drone 0's daemon is asked to quote an envelope whose signature does not verify
    # (one it could only have accepted on a MAC): it must not publish that evidence.
    broken = withdraw[:-1] + bytes([withdraw[-1] ^ 1])
    daemons[0]._publish(Evidence(Header(mission, 0, 0, DroneId(0)), DroneId(1), (broken,)), 0.0)
    outsider.up = False
    done = fly(daemons, network.clock)
    assert set(done.values()) == {ExitStatus(0, "finished")}
    for i in range(5):
        [exit_] = events(log_dir, i, "exit")
        assert exit_["outsiders"].get("bad_mac") == 1, i
        assert "bad_mac" not in exit_["rejections"]
        assert "evidence" not in exit_["rejections"]
    [withheld] = events(log_dir, 0, "evidence_withheld")
    assert withheld["accused"] == 1 and withheld["reason"] == "bad_signature"
    assert not any("/evidence/" in key for key, _ in network.buses[DroneId(0)].sent)


def fly_until_started(daemons: list[Daemon], clock: FakeClock) -> None:
    while any(d.t0 is None for d in daemons):
        for d in daemons:
            d.turn()
        clock.now += 1e-3


def test_run_stops_on_a_signal_logs_exit_and_closes_the_bus(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    daemon = make_daemon(planned, network, 0, log_dir)
    calls = iter([None] * 50 + [15])
    status = daemon.run(lambda: next(calls))
    assert status == ExitStatus(143, "signal SIGTERM")
    assert network.buses[DroneId(0)].closes == 1
    [exit_] = events(log_dir, 0, "exit")
    assert exit_["code"] == 143 and exit_["queue_overflow"] == 0


class BoomError(RuntimeError):
    pass


def test_a_crash_still_closes_the_bus_and_logs_exit(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    daemon = make_daemon(planned, network, 0, log_dir, config=DaemonConfig(start_wait_s=0.0))

    def explode(now_s: float) -> list[Any]:
        raise BoomError("vehicle fell over")

    monkeypatch.setattr(daemon.vehicle, "poll", explode)
    with pytest.raises(BoomError):
        daemon.run()
    assert network.buses[DroneId(0)].closes == 1
    [exit_] = events(log_dir, 0, "exit")
    assert exit_["code"] == EXIT_CRASHED and "vehicle fell over" in exit_["reason"]


def test_vehicle_spec_comes_from_the_manifest(planned: PlannedMission) -> None:
    spec = spec_for(planned.manifest, 3, seed=9)
    assert spec == VehicleSpec(
        drone=3,
        dim=2,
        launch_enu_m=planned.manifest.launch_enu_m,
        cruise_speed_m_s=planned.manifest.timing.cruise_speed_m_s,
        arrival_tolerance_m=planned.manifest.timing.arrival_tolerance_m,
        sigma_m=planned.manifest.sigma_m,
        seed=9,
    )


class TakenOverVehicle(KinematicVehicle):
    """A kinematic vehicle with the autopilot extension, whose pilot takes over at
    mission time `takeover_s` (`swarmd.vehicle.autopilot.AutopilotVehicle`)."""

    ready = True
    autopilot_state = AutopilotState.FLYING
    clock_drift_s = None

    @property
    def autopilot_time_s(self) -> float | None:
        return None  # keeps no time: the daemon runs on the host's clock

    def __init__(self, spec: VehicleSpec, rng: random.Random, takeover_s: float) -> None:
        super().__init__(spec, rng)
        self.takeover_s, self.polled_s = takeover_s, 0.0

    def poll(self, now_s: float) -> list[VehicleEvent]:
        self.polled_s = now_s
        return [] if self.fault is not None else super().poll(now_s)

    @property
    def fault(self) -> VehicleFault | None:
        if self.polled_s < self.takeover_s:
            return None
        return VehicleFault("pilot", "mode LOITER, not ours", final=True)

    def prepare(self, timeout_s: float, should_stop: Callable[[], bool]) -> bool:
        return True

    def finish(self) -> None:
        pass

    def close(self) -> None:
        pass


def test_a_vehicle_taken_over_for_good_takes_the_drone_out_of_the_swarm(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    daemons = [make_daemon(planned, network, i, log_dir) for i in range(4)]
    spec = spec_for(planned.manifest, 4, seed=4)
    pilot = TakenOverVehicle(spec, random.Random(4), takeover_s=3.0)
    assert isinstance(pilot, AutopilotVehicle)
    daemons.append(make_daemon(planned, network, 4, log_dir, vehicle=pilot))
    statuses = fly(daemons, network.clock)
    assert statuses[4] == ExitStatus(1, "vehicle pilot: mode LOITER, not ours")
    assert {statuses[i] for i in range(4)} == {ExitStatus(0, "finished")}
    [exit_record] = events(log_dir, 4, "exit")
    assert exit_record["reason"].startswith("vehicle pilot")


class SlowAutopilot(TakenOverVehicle):
    """An autopilot whose clock runs at half the mission rate (a SITL behind its
    --speedup), read once a mission second."""

    def __init__(self, spec: VehicleSpec, rng: random.Random) -> None:
        super().__init__(spec, rng, takeover_s=math.inf)

    @property
    def autopilot_time_s(self) -> float | None:
        return None if self.polled_s < 1.0 else float(int(self.polled_s)) / 2


def test_mission_time_follows_the_autopilots_clock_and_never_goes_back(
    planned: PlannedMission, network: FakeNetwork, log_dir: Path
) -> None:
    vehicle = SlowAutopilot(spec_for(planned.manifest, 0, seed=0), random.Random(0))
    daemon = make_daemon(planned, network, 0, log_dir, vehicle=vehicle)
    daemon.t0 = network.clock.now
    start = daemon.t0

    def at(wall_s: float) -> float:
        now = daemon.mission_time(start + wall_s / TIME_SCALE)
        vehicle.poll(now)
        return now

    assert at(0.5) == pytest.approx(0.5)  # no reading yet: the host's clock
    assert at(4.0) == pytest.approx(4.0)
    # The autopilot says 2 s (it read 4 s at half rate): mission time follows it.
    assert at(4.0) == pytest.approx(4.0)  # not back to 2 s
    assert at(10.0) == pytest.approx(8.0)  # 2 s + the 6 s since, at the time scale
    assert at(30.0) < 30.0 - 10.0
