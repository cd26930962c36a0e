"""The Zenoh bus, the router and `swarmd` as real processes on 127.0.0.1.

Measured figures are printed (run with `-s` to see them); the assertions only use
generous bounds, so a loaded machine does not make them flaky.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swarmd.core.messages import DroneId, MessageKind
from swarmd.eventlog import Decided, Exit, entries_of, read_log
from swarmd.mission import load_manifest
from swarmd.replay import replay
from swarmd.transport import keys
from swarmd.transport.session_config import zenoh_config
from swarmd.transport.zenoh_bus import ZenohBus
from tests.integration.conftest import (
    STARTUP_S,
    Observers,
    Processes,
    free_port,
    wait_until,
)

EXIT_BOUND_S = 10.0  # a signalled drone must be gone (process and token) within this
LEASE_BOUND_S = 5.0  # a frozen drone's token must go within this (lease is 1 s)
OUTAGE_S = 1.0  # how long the router stays down mid-mission: longer than the 1 s lease


def mission_id(mission: Path) -> str:
    return str(json.loads((mission / "manifest.json").read_text())["mission_id"])


# ---- config precedence (no sockets) --------------------------------------------------------


def test_our_flags_fill_only_what_the_config_file_leaves_unset(tmp_path: Path) -> None:
    user = tmp_path / "zenoh.json5"
    user.write_text("{ mode: 'peer', transport: { link: { tx: { lease: 3000 } } } }")
    config = zenoh_config("client", connect=["tcp/127.0.0.1:1"], config_file=user, lease_s=1.0)
    assert json.loads(config.get_json("mode")) == "peer"
    assert json.loads(config.get_json("transport/link/tx/lease")) == 3000
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:1"]
    plain = zenoh_config("client", lease_s=0.8, multicast=False)
    assert json.loads(plain.get_json("transport/link/tx/lease")) == 800
    assert json.loads(plain.get_json("scouting/multicast/enabled")) is False


# The threads are listed once the session has carried a sample to itself and the
# threads the test expects (argv[1]) are up: the runtime is then serving I/O.
THREADS_OF_A_SESSION = """
import json, os, sys, time
from swarmd.transport.session_config import zenoh_config
import zenoh
def names():
    tasks = os.listdir("/proc/self/task")
    return sorted(open(f"/proc/self/task/{t}/comm").read().strip() for t in tasks)
expected = set(json.loads(sys.argv[1]))
session = zenoh.open(zenoh_config("peer", multicast=False))
got = []
subscriber = session.declare_subscriber("geoswarm/threads/probe", got.append)
deadline = time.monotonic() + 30.0
while not (got and expected <= set(names())):
    if time.monotonic() > deadline:
        sys.exit(f"after 30 s: samples {len(got)}, threads {names()}")
    session.put("geoswarm/threads/probe", b"probe")
    time.sleep(0.01)
print(json.dumps(names()))
subscriber.undeclare()
session.close()
"""


def _zenoh_threads(runtime: str | None, expected: set[str]) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    if runtime is not None:
        env["ZENOH_RUNTIME"] = runtime
    out = subprocess.run(
        [sys.executable, "-c", THREADS_OF_A_SESSION, json.dumps(sorted(expected))],
        check=False,
        env=env,
        capture_output=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr.decode()
    names = json.loads(out.stdout.decode().strip().splitlines()[-1])
    return [n for n in names if n != "python"]


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_a_session_runs_zenoh_on_one_thread_unless_the_environment_says_otherwise() -> None:
    # rx, tx, net and acc handed over to app:
    assert _zenoh_threads(None, {"app-0"}) == ["app-0"]
    own = _zenoh_threads("(app: (worker_threads: 2))", {"app-0", "app-1", "net-0"})
    assert {"app-0", "app-1", "net-0"} <= set(own)  # net: not handed over this time


# ---- liveliness ----------------------------------------------------------------------------


@pytest.mark.integration
def test_a_killed_drone_drops_out_at_once_and_a_frozen_one_by_lease(
    procs: Processes, observers: Observers, mission: Path
) -> None:
    port = free_port()
    procs.router("router", port)
    watcher = observers.open(mission_id(mission), 4, port)
    killed = procs.swarmd(mission, 1, port, "--start-wait", "600")
    frozen = procs.swarmd(mission, 2, port, "--start-wait", "600")
    wait_until(lambda: {1, 2} <= watcher.alive(), STARTUP_S, "both tokens")

    killed.send_signal(signal.SIGKILL)
    kill_s = wait_until(lambda: 1 not in watcher.alive(), LEASE_BOUND_S, "kill -9 drop")
    os.kill(frozen.pid, signal.SIGSTOP)
    stop_s = wait_until(lambda: 2 not in watcher.alive(), LEASE_BOUND_S, "SIGSTOP drop")
    print(f"\nliveliness drop: kill -9 {kill_s:.3f} s, SIGSTOP {stop_s:.3f} s")
    assert kill_s < 1.0 < LEASE_BOUND_S
    assert stop_s > 0.3  # it really waited for the lease, not for a closed socket

    os.kill(frozen.pid, signal.SIGCONT)  # thawed, it reconnects and re-declares
    back_s = wait_until(lambda: 2 in watcher.alive(), 30.0, "thawed drone back")
    print(f"thawed drone back after {back_s:.3f} s")


@pytest.mark.integration
@pytest.mark.parametrize("signo", [signal.SIGTERM, signal.SIGINT])
def test_a_signalled_drone_closes_its_session_and_exits_promptly(
    procs: Processes, observers: Observers, mission: Path, signo: signal.Signals
) -> None:
    port = free_port()
    procs.router("router", port)
    watcher = observers.open(mission_id(mission), 4, port)
    drone = procs.swarmd(mission, 3, port, "--start-wait", "600")
    wait_until(lambda: 3 in watcher.alive(), STARTUP_S, "the drone's token")

    sent = time.monotonic()
    drone.send_signal(signo)
    try:
        code = drone.wait(timeout=EXIT_BOUND_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"swarmd hung for {EXIT_BOUND_S} s after {signo.name}")
    exit_s = time.monotonic() - sent
    gone_s = wait_until(lambda: 3 not in watcher.alive(), EXIT_BOUND_S, "token gone")
    print(f"\n{signo.name}: exit {exit_s:.3f} s, token gone {gone_s:.3f} s after exit")
    assert code == 128 + signo, procs.output("drone-3")
    [exit_record] = entries_of(read_log(procs.workdir / "drone-3.jsonl"), Exit)
    assert exit_record.reason == f"signal {signo.name}"
    assert gone_s < 1.0  # closed, not left to a lease: the token went with the session


# ---- the router ----------------------------------------------------------------------------


@pytest.mark.integration
def test_a_restarted_router_is_rejoined_by_every_client(
    procs: Processes, observers: Observers, mission: Path
) -> None:
    port, mid = free_port(), mission_id(mission)
    router = procs.router("router", port)
    sender, receiver = observers.open(mid, 0, port), observers.open(mid, 1, port)
    procs.swarmd(mission, 2, port, "--start-wait", "600")
    wait_until(lambda: {0, 1, 2} <= sender.alive(), STARTUP_S, "three tokens")
    assert_flows(sender, receiver, mid, b"before")

    router.kill()
    router.wait(timeout=30)
    wait_until(lambda: not sender.connected, 10.0, "the clients to notice")
    assert {0, 1, 2} <= sender.alive()  # no router: the last view is kept, not emptied
    restarted = time.monotonic()
    procs.router("router-2", port)
    assert_flows(sender, receiver, mid, b"after")
    rejoined_s = time.monotonic() - restarted
    fresh = observers.open(mid, 3, port)  # sees, through the new router, who re-declared
    wait_until(lambda: {0, 1, 2} <= fresh.alive(), 30.0, "every token on the new router")
    print(f"\nrouter restart: pub/sub flows again {rejoined_s:.3f} s after the restart")


def test_quiet_samples_are_queued_without_waking_the_loop(
    procs: Processes, observers: Observers, mission: Path
) -> None:
    port, mid = free_port(), mission_id(mission)
    procs.router("router", port)
    sender, receiver = observers.open(mid, 0, port), observers.open(mid, 1, port)
    wait_until(lambda: {0, 1} <= receiver.alive(), STARTUP_S, "both tokens")
    assert_flows(sender, receiver, mid, b"warm-up")
    fence(sender, receiver, mid)  # the warm-up's last copies are in
    receiver.wait(0.0)  # and no longer signalled
    receiver.drain()
    left = keys.message(mid, 0, MessageKind.DECIDE, DroneId(0))
    receiver.quiet((keys.phase_prefix(mid, 0, MessageKind.DECIDE),))
    sender.publish(left, b"held")
    wait_until(lambda: (left, b"held") in receiver.pending(), 30.0, "the held sample")
    started = time.monotonic()
    receiver.wait(2.0)  # not woken by it: the full timeout passes
    assert time.monotonic() - started >= 1.9
    assert (left, b"held") in receiver.drain()  # but it is queued for the next drain
    assert_flows(sender, receiver, mid, b"any other key still wakes")


def assert_flows(sender: ZenohBus, receiver: ZenohBus, mid: str, payload: bytes) -> None:
    """Publish until the receiver gets it (samples sent while reconnecting are lost)."""
    key = keys.message(mid, 0, MessageKind.COMMIT, DroneId(0))

    def arrived() -> bool:
        sender.publish(key, payload)
        receiver.wait(0.1)
        return (key, payload) in receiver.drain()

    wait_until(arrived, 30.0, f"{payload!r} to arrive")


def fence(sender: ZenohBus, receiver: ZenohBus, mid: str) -> None:
    """Return once everything `sender` published before is in `receiver`'s queue: a
    sample on the same key arrives after those (one session, one route, in order)."""
    key = keys.message(mid, 0, MessageKind.COMMIT, DroneId(0))
    sender.publish(key, b"fence")
    wait_until(lambda: (key, b"fence") in receiver.pending(), 30.0, "the fence")


# ---- a real mission ------------------------------------------------------------------------


@pytest.mark.integration
def test_five_swarmd_processes_fly_a_mission_through_one_router(
    procs: Processes, mission: Path
) -> None:
    port = free_port()
    procs.router("router", port)
    started = time.monotonic()
    drones = [procs.swarmd(mission, i, port, "--time-scale", "20") for i in range(5)]
    for i, proc in enumerate(drones):
        try:
            code = proc.wait(timeout=240)
        except subprocess.TimeoutExpired:
            pytest.fail(f"drone {i} still running after 240 s")
        assert code == 0, procs.output(f"drone-{i}")
    wall_s = time.monotonic() - started
    manifest = load_manifest(mission / "manifest.json")
    truth = json.loads((mission / "truth.json").read_text())["waypoints_enu_m"]
    for i in range(5):
        log = procs.workdir / f"drone-{i}.jsonl"
        decided = entries_of(read_log(log), Decided)
        assert sorted(r.step for r in decided) == [0, 1]
        for r in decided:
            assert math.dist(r.waypoint_enu_m, truth[r.step]) < manifest.error_bound_m
        assert replay(log, manifest) == []
    print(f"\n5-process mission (K=2, time scale 20): {wall_s:.2f} s wall")


IMPORTS_ZENOH = re.compile(r"^\s*(import zenoh|from zenoh\b)", re.MULTILINE)


def test_zenoh_is_imported_only_by_the_transport() -> None:
    root = Path(__file__).resolve().parents[2]
    users = sorted(
        str(p.relative_to(root))
        for package in ("swarmd", "launcher", "adversary")
        for p in (root / package).rglob("*.py")
        if IMPORTS_ZENOH.search(p.read_text(encoding="utf-8"))
    )
    # The outsider attacker talks to Zenoh directly on purpose (raw sessions, publishers
    # at flood rates, tokens with any id): it is not a geoswarm process behind the bus.
    outsider = ["adversary/outsider.py", "adversary/outsider_attack.py"]
    assert users == [
        *outsider,
        "swarmd/transport/session_config.py",
        "swarmd/transport/zenoh_bus.py",
    ]


@pytest.mark.integration
def test_a_router_restart_mid_mission_loses_nothing(
    procs: Processes, observers: Observers, mission: Path
) -> None:
    port = free_port()
    router = procs.router("router", port)
    # A client of the same router on a mission of its own: the drones never see it.
    probe = observers.open("outage-probe", 0, port)
    drones = [procs.swarmd(mission, i, port, "--time-scale", "5") for i in range(5)]
    log0 = procs.workdir / "drone-0.jsonl"

    def measuring() -> bool:  # the outage then hits the commit and reveal exchange
        return log0.exists() and '"phase": "measure"' in log0.read_text()

    wait_until(measuring, 240.0, "drone 0 to reach its first point")
    router.kill()
    router.wait(timeout=30)
    wait_until(lambda: not probe.connected, 10.0, "the clients to lose their link")
    # The outage itself, not a wait: the swarm flies for longer than a lease unlinked.
    time.sleep(OUTAGE_S)
    procs.router("router-2", port)
    for i, proc in enumerate(drones):
        try:
            assert proc.wait(timeout=300) == 0, procs.output(f"drone-{i}")
        except subprocess.TimeoutExpired:
            pytest.fail(f"drone {i} still running 300 s after the router restart")
    for i in range(5):
        decided = entries_of(read_log(procs.workdir / f"drone-{i}.jsonl"), Decided)
        assert sorted(r.step for r in decided) == [0, 1]
