"""Mutual TLS and the router's ACL, against a real `swarm router --tls` on 127.0.0.1.

One router process serves a planned 4-drone mission with its PKI (`swarm plan --tls`,
emitter jam-1 and observer ground added by `swarm deploy certs`). Clients are zenoh
sessions in this process built with `tls_client_config`, which outsiders use too.
"Never arrives" is shown against a control: the same client's allowed put, sent
after the forbidden one, is awaited first (zenoh keeps one link's order). The last
test flies a 6-drone mission with `swarm run --tls`, a zombie and a jammer included.
"""

from __future__ import annotations

import datetime
import json
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from launcher import cli
from launcher.deploy import pki
from swarmd.core.messages import DroneId, MessageKind
from swarmd.transport import keys, tls
from swarmd.transport.session_config import tls_client_config, zenoh_config
from tests.integration.conftest import free_port, wait_until

pytestmark = [pytest.mark.integration, pytest.mark.timeout(300)]

READY_S = 60.0
ARRIVE_S = 20.0


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("tls") / "m"
    argv = ["plan", "--out", str(folder), "--drones", "4", "--dim", "2", "--waypoints", "1"]
    assert cli.main([*argv, "--seed", "3", "--tls"]) == 0
    emitters = folder / "emitters.json"
    jam = {"emitter_id": "jam-1", "kind": "jam", "pos_enu_m": [5000.0, 5000.0], "range_m": 1.0}
    emitters.write_text(json.dumps({"emitters": [jam]}))
    assert (
        cli.main(
            ["deploy", "certs", str(folder), "--emitters", str(emitters), "--observer", "ground"]
        )
        == 0
    )
    return folder


@pytest.fixture(scope="module")
def router(mission: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """`swarm router --tls` for the mission; yields the tls/ endpoint clients dial."""
    port = free_port()
    out = tmp_path_factory.mktemp("router") / "router.out"
    argv = [sys.executable, "-m", "launcher.cli", "router", "--no-multicast"]
    argv += ["--listen", f"tcp/127.0.0.1:{port}", "--tls", str(mission / "tls")]
    argv += ["--manifest", str(mission / "manifest.json")]
    with out.open("wb") as sink:
        child = subprocess.Popen(argv, stdout=sink, stderr=subprocess.STDOUT)
    try:
        wait_until(lambda: "router listening on tls/" in out.read_text(), READY_S, "the router")
        yield f"tls/127.0.0.1:{port}"
    finally:
        child.kill()
        child.wait()


class Client:
    """A zenoh session with one identity's certificate, recording what it receives."""

    def __init__(self, mission: Path, router: str, name: str) -> None:
        folder = mission / "tls"
        files = tls.identity(folder, name)
        self.session = zenoh.open(tls_client_config(files.ca, files.cert, files.key, [router]))
        self.got: list[tuple[str, bytes]] = []
        self._lock = threading.Lock()
        self._subs: list[object] = []

    def listen(self, key: str) -> None:
        self._subs.append(self.session.declare_subscriber(key, self._on))

    def _on(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.got.append((str(sample.key_expr), sample.payload.to_bytes()))

    def received(self, payload: bytes) -> bool:
        with self._lock:
            return any(p == payload for _, p in self.got)

    def close(self) -> None:
        self.session.close()  # type: ignore[no-untyped-call]


@pytest.fixture
def clients(mission: Path, router: str) -> Iterator[dict[str, Client]]:
    opened: dict[str, Client] = {}

    class Opener(dict[str, Client]):
        def __missing__(self, name: str) -> Client:
            opened[name] = self[name] = Client(mission, router, name)
            return opened[name]

    yield Opener()
    for client in opened.values():
        client.close()


def mission_id(mission: Path) -> str:
    return str(json.loads((mission / "manifest.json").read_text())["mission_id"])


def open_fails(config: zenoh.Config) -> bool:
    try:
        session = zenoh.open(config)
    except zenoh.ZError:
        return True
    session.close()  # type: ignore[no-untyped-call]
    return False


def test_no_certificate_no_connection(mission: Path, router: str) -> None:
    ca = mission / "tls" / "ca.pem"
    assert open_fails(tls_client_config(ca, None, None, [router]))
    plain = router.replace("tls/", "tcp/")
    assert open_fails(zenoh_config("client", connect=[plain], multicast=False))


def test_another_missions_certificates_are_refused(
    mission: Path, router: str, tmp_path: Path
) -> None:
    other = tmp_path / "tls"
    pki.issue(other, "ffffffffffffffff", pki.identities(4))
    ours = mission / "tls" / "ca.pem"
    # A drone certificate of another mission's CA, trusting our CA or its own.
    for ca in (ours, other / "ca.pem"):
        config = tls_client_config(
            ca, other / "drone-1.pem", other / "drone-1.key", [router], check=False
        )
        assert open_fails(config)


def test_an_expired_certificate_is_refused_by_the_router(
    mission: Path, router: str, tmp_path: Path
) -> None:
    # Issued by the mission's own CA, a year ago, for 30 days: only its dates are wrong.
    copy = tmp_path / "tls"
    copy.mkdir()
    for name in ("ca.pem", "ca.key"):
        (copy / name).write_bytes((mission / "tls" / name).read_bytes())
        (copy / name).chmod(0o600)
    year_ago = datetime.datetime.now(datetime.UTC) - datetime.timedelta(days=365)
    pki.issue(copy, mission_id(mission), ["drone-1"], validity_days=30, now=year_ago)
    cert, key = copy / "drone-1.pem", copy / "drone-1.key"
    with pytest.raises(Exception, match="expired"):
        tls_client_config(copy / "ca.pem", cert, key, [router])  # our own check, first
    assert open_fails(tls_client_config(copy / "ca.pem", cert, key, [router], check=False))


def test_a_drone_cannot_put_under_another_drones_key(
    mission: Path, clients: dict[str, Client]
) -> None:
    m = mission_id(mission)
    listener = clients["drone-0"]
    listener.listen(keys.all_messages(m))
    listener.listen(keys.telemetry(m, DroneId(2)))
    liar = clients["drone-1"]
    wait_until(
        lambda: _delivered(liar, listener, keys.message(m, 0, MessageKind.COMMIT, DroneId(1))),
        ARRIVE_S,
        "a first put",
    )
    for phase in MessageKind:
        liar.session.put(keys.message(m, 5, phase, DroneId(2)), b"forged-" + phase.name.encode())
    liar.session.put(keys.raw_message(m, 5, DroneId(2)), b"forged-raw")
    liar.session.put(keys.telemetry(m, DroneId(2)), b"forged-telemetry")
    for wild in ("s/5/commit/*", "s/5/*/*", "s/**", "telemetry/*", "**"):
        liar.session.put(f"geoswarm/{m}/{wild}", b"forged-" + wild.encode())
    liar.session.put(keys.message(m, 5, MessageKind.REVEAL, DroneId(1)), b"own")
    wait_until(lambda: listener.received(b"own"), ARRIVE_S, "drone 1's own put")
    assert not [p for _, p in listener.got if p.startswith(b"forged")]


def test_a_drone_cannot_declare_another_drones_token(
    mission: Path, clients: dict[str, Client]
) -> None:
    m = mission_id(mission)
    seen: set[str] = set()
    watcher = (
        clients["observer-ground"]
        .session.liveliness()
        .declare_subscriber(keys.all_alive(m), lambda s: seen.add(str(s.key_expr)), history=True)
    )
    liar = clients["drone-1"].session.liveliness()
    forged = liar.declare_token(keys.alive(m, DroneId(3)))
    own = liar.declare_token(keys.alive(m, DroneId(1)))
    wait_until(lambda: keys.alive(m, DroneId(1)) in seen, ARRIVE_S, "drone 1's own token")
    assert keys.alive(m, DroneId(3)) not in seen
    for declared in (own, forged, watcher):
        declared.undeclare()  # type: ignore[no-untyped-call]


def test_an_emitter_puts_on_its_own_rf_key_alone(mission: Path, clients: dict[str, Client]) -> None:
    m = mission_id(mission)
    listener = clients["drone-0"]
    listener.listen(f"geoswarm/{m}/**")
    emitter = clients["emitter-jam-1"]
    wait_until(
        lambda: _delivered(emitter, listener, keys.gnss_emitter(m, "jam-1")), ARRIVE_S, "the jammer"
    )
    emitter.session.put(keys.message(m, 0, MessageKind.REVEAL, DroneId(2)), b"forged-protocol")
    emitter.session.put(keys.alive(m, DroneId(2)), b"forged-alive")
    emitter.session.put(keys.gnss_emitter(m, "jam-9"), b"forged-other-emitter")
    emitter.session.put(keys.control(m, "go"), b"forged-control")
    emitter.session.put(keys.gnss_emitter(m, "jam-1"), b"rf")
    wait_until(lambda: listener.received(b"rf"), ARRIVE_S, "the jammer's own put")
    assert not [p for _, p in listener.got if p.startswith(b"forged")]


def test_an_observer_hears_everything_and_says_nothing(
    mission: Path, clients: dict[str, Client]
) -> None:
    m = mission_id(mission)
    observer, drone = clients["observer-ground"], clients["drone-2"]
    observer.listen(f"geoswarm/{m}/**")
    drone.listen(f"geoswarm/{m}/**")
    wait_until(
        lambda: _delivered(drone, observer, keys.telemetry(m, DroneId(2))), ARRIVE_S, "telemetry"
    )
    observer.session.put(keys.message(m, 0, MessageKind.COMMIT, DroneId(2)), b"forged-observer")
    observer.session.put(keys.control(m, "go"), b"forged-control")
    clients["launcher"].session.put(keys.control(m, "go"), b"go")
    wait_until(lambda: drone.received(b"go"), ARRIVE_S, "the launcher's control signal")
    assert not [p for _, p in drone.got if p.startswith(b"forged")]


def test_a_mission_flies_under_tls_with_a_zombie_and_a_jammer(tmp_path: Path) -> None:
    folder = tmp_path / "m"
    argv = ["plan", "--out", str(folder), "--drones", "6", "--dim", "2", "--waypoints", "2"]
    assert cli.main([*argv, "--faults", "1", "--seed", "5"]) == 0
    emitters = tmp_path / "emitters.json"
    jam = {"emitter_id": "jam-1", "kind": "jam", "pos_enu_m": [9000.0, 9000.0], "range_m": 1.0}
    emitters.write_text(json.dumps({"emitters": [jam]}))
    run = [sys.executable, "-m", "launcher.cli", "run", str(folder), "--tls", "--json"]
    run += ["--zombies", "1", "--strategy", "random", "--time-scale", "20"]
    run += ["--emitters", str(emitters)]
    done = subprocess.run(run, capture_output=True, timeout=240, check=False)
    assert done.returncode == 0, done.stderr.decode()[-2000:]
    summary = json.loads(done.stdout)
    assert summary["success"] and summary["wrong_decisions"] == 0
    assert (folder / "tls" / "emitter-jam-1.pem").is_file()  # issued for the run
    router_argv = json.loads((folder / "results" / "processes.json").read_text())[0]["argv"]
    assert "--tls" in router_argv
    assert "router listening on tls/" in (folder / "results" / "logs" / "router.out").read_text()


def _delivered(sender: Client, listener: Client, key: str) -> bool:
    """Put a probe on `key` and say whether `listener` got it (called until it has:
    the first puts can go before the subscription has reached the router)."""
    probe = f"probe-{key}".encode()
    if not listener.received(probe):
        sender.session.put(key, probe)
    return listener.received(probe)


def test_a_drones_certificate_cannot_pose_as_the_router(mission: Path) -> None:
    # A zombie holding drone 0's certificate listens as a router: drone 1 refuses it
    # (the router's certificate alone may serve TLS, and names the router's host).
    folder = mission / "tls"
    fake = tls.TLSFiles(folder / "ca.pem", folder / "drone-0.pem", folder / "drone-0.key")
    port = free_port()
    listen = [f"tcp/127.0.0.1:{port}"]
    router = zenoh.open(zenoh_config("router", listen=listen, multicast=False, tls_files=fake))
    try:
        victim = tls.identity(folder, "drone-1")
        dial = [f"tls/127.0.0.1:{port}"]
        assert open_fails(tls_client_config(victim.ca, victim.cert, victim.key, dial))
    finally:
        router.close()  # type: ignore[no-untyped-call]
