"""What a keyless flood costs one drone's intake, apart from the rest of the swarm.

    python benchmarks/flood_capacity.py [--listeners 7] [--rate 20000] [--seconds 10]
                                        [--probe-hz 50]

benchmarks/flood.py flies a whole swarm under a flood on one host, where every drone,
the router and the flooder share the same cores; when the mission fails there it does
not say whether the bus lost honest frames or the drones ran out of CPU. This script
takes the protocol out: it plans a mission of `--listeners` + 1 drones and starts a
router and `--listeners` listener processes, each one drone's real intake (its
`ZenohBus` with the drone's own screen, `swarmd.cli.drone_screen`, on the drone's own
subscriptions) and nothing else. The last drone of the roster is an honest probe: it
publishes `--probe-hz` frames a second tagged with its real MACs, which pass every
listener's screen. `swarm-adversary outsider flood` then floods at `--rate` for
`--seconds` (protocol, liveliness and RF keys, as `benchmarks/outsiders.py`).

Per listener it reports the probe frames that reached its inbox (of those sent while
the flood ran) and their delay, what its screen refused, and its CPU time per sample
screened; for the host, each role's CPU. A listener's `cpu_per_sample_us` times a
rate is the share of one core a drone with a core of its own spends on that flood;
times the number of drones on a shared host, what the flood costs that host. Prints
one JSON document on stdout. Nothing here is a test: it reports, it does not assert.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from launcher import cli
from launcher.results.provenance import code_state, machine
from launcher.runner.links import free_ports
from swarmd.cli import drone_screen
from swarmd.core.messages import DroneId, MessageKind
from swarmd.crypto import PairwiseMacs, Signer
from swarmd.mission import load_clue, load_manifest
from swarmd.transport import keys
from swarmd.transport.session_config import zenoh_config
from swarmd.transport.zenoh_bus import ZenohBus, publisher_session

PROBE_MAGIC = b"probe"
MAX_LISTENERS = 255  # the roster's last drone is the probe
SETTLE_S = 2.0  # wall: listeners and probe connected before the flood starts


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.listener is not None:
        return listener(args)
    if not 1 <= args.listeners <= MAX_LISTENERS:
        parser.error(f"--listeners must be 1 to {MAX_LISTENERS}")
    if not (args.rate > 0 and args.seconds > 0 and args.probe_hz > 0):
        parser.error("--rate, --seconds and --probe-hz must be positive")
    with tempfile.TemporaryDirectory(prefix="geoswarm-capacity-") as tmp:
        document = measure(Path(tmp), args)
    json.dump(document, sys.stdout, indent=1)
    print()
    return 0


def measure(work: Path, args: argparse.Namespace) -> dict[str, Any]:
    mission = work / "mission"
    drones = max(args.listeners + 1, 3)  # the smallest mission swarm plan draws
    plan = ["plan", "--out", str(mission), "--drones", str(drones), "--dim", "2"]
    plan += ["--waypoints", "1", "--faults", "0", "--seed", "5"]
    with contextlib.redirect_stdout(sys.stderr):
        if cli.main(plan) != 0:
            raise SystemExit("flood_capacity: the plan failed")
    manifest = load_manifest(mission / "manifest.json")
    endpoint = f"tcp/127.0.0.1:{free_ports(1)[0]}"
    load_before = os.getloadavg()
    py = sys.executable
    router = subprocess.Popen(
        [py, "-m", "launcher.cli", "router", "--no-multicast", "--listen", endpoint],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    processes: list[subprocess.Popen[bytes]] = [router]
    try:
        assert router.stdout is not None
        router.stdout.readline()  # its banner: listening
        listeners = []
        for i in range(args.listeners):
            argv = [py, __file__, "--listener", str(mission / "clues" / f"drone-{i}.json")]
            argv += ["--router", endpoint, "--seconds", str(args.seconds + 3 * SETTLE_S)]
            listeners.append(subprocess.Popen(argv, stdout=subprocess.PIPE))
        processes += listeners
        time.sleep(SETTLE_S)
        stats = work / "flood.json"
        flood = [py, "-m", "adversary.cli", "outsider", "flood"]
        flood += ["--manifest", str(mission / "manifest.json"), "--zenoh-connect", endpoint]
        flood += ["--rate", str(args.rate), "--for", str(args.seconds), "--stats", str(stats)]
        flood += ["--keys", "protocol,liveliness,rf"]
        flooder = subprocess.Popen(flood, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        processes.append(flooder)
        sent = probe(manifest, mission, endpoint, args.probe_hz, flooder)
        if flooder.wait() != 0:
            assert flooder.stderr is not None
            error = flooder.stderr.read().decode(errors="replace").strip()
            raise SystemExit(f"flood_capacity: the flooder failed: {error}")
        results = [json.loads(p.communicate()[0] or b"null") for p in listeners]
        router_cpu_s = _cpu_s(router.pid)
    finally:
        for proc in processes:
            if proc.poll() is None:
                proc.terminate()
        for proc in processes:
            proc.wait()
    flood_stats = json.loads(stats.read_text()) if stats.exists() else {}
    return {
        "machine": machine("eclipse-zenoh"),
        "code": code_state(),
        "config": {k: v for k, v in vars(args).items() if k not in ("listener", "router")},
        "load_average": {"before": load_before, "after": os.getloadavg()},
        "flood": {k: flood_stats.get(k) for k in ("target_hz", "achieved_hz", "sent", "active_s")},
        "probes_sent": sent,
        "listeners": results,
        "summary": _summary(results, sent, flood_stats, args),
        "router_cpu_s": router_cpu_s,
    }


def probe(
    manifest: Any,
    mission: Path,
    endpoint: str,
    rate_hz: float,
    flooder: subprocess.Popen[bytes],
) -> int:
    """As the roster's last drone, publish honest frames while the flooder runs; how
    many were sent."""
    me = DroneId(len(manifest.drone_keys) - 1)
    clue = load_clue(mission / "clues" / f"drone-{me}.json", manifest)
    signer = Signer.from_hex(clue.private_key)
    macs = PairwiseMacs(signer, manifest.drone_keys, me, manifest.mission_id)
    key = keys.message(manifest.mission_id, 0, MessageKind.REVEAL, me)
    config = zenoh_config("client", connect=[endpoint], multicast=False)
    sent = 0
    with publisher_session(config) as put:
        time.sleep(0.5)  # the flood has started: it was launched first
        period = 1.0 / rate_hz
        while flooder.poll() is None:
            data = PROBE_MAGIC + json.dumps([sent, time.time()]).encode()
            put(key, data + macs.tags(data))
            sent += 1
            time.sleep(period)
    return sent


def listener(args: argparse.Namespace) -> int:
    """One drone's intake: count what passes its screen, the probe's frames apart."""
    manifest = load_manifest(args.listener.parent.parent / "manifest.json")
    clue = load_clue(args.listener, manifest)
    me, mission = DroneId(clue.drone_id), manifest.mission_id
    config = zenoh_config("client", connect=[args.router], multicast=False)
    subscriptions = [keys.all_messages(mission), keys.all_gnss_emitters(mission)]
    bus = ZenohBus.open(config, mission, me, subscriptions, screen=drone_screen(manifest, clue))
    probes: set[int] = set()
    delays: list[float] = []
    passed = 0
    started_cpu, started = time.process_time(), time.monotonic()
    try:
        while time.monotonic() - started < args.seconds:
            bus.wait(0.05)
            for _key, payload in bus.drain():
                passed += 1
                if payload.startswith(PROBE_MAGIC):
                    end = payload.index(b"]") + 1
                    seq, sent_at = json.loads(payload[len(PROBE_MAGIC) : end])
                    probes.add(seq)
                    delays.append(time.time() - sent_at)
    finally:
        cpu_s = time.process_time() - started_cpu
        refused = bus.outsiders
        dropped = bus.dropped
        bus.close()
    screened = passed + sum(refused.values()) + sum(dropped.values())
    delays.sort()
    print(
        json.dumps(
            {
                "drone": int(me),
                "probes_received": len(probes),
                "probe_delay_ms": {
                    "p50": _ms(statistics.median(delays)) if delays else None,
                    "p99": _ms(delays[int(0.99 * (len(delays) - 1))]) if delays else None,
                },
                "passed": passed,
                "refused": dict(refused),
                "dropped": dict(dropped),
                "screened": screened,
                "cpu_s": round(cpu_s, 2),
                "cpu_per_sample_us": round(1e6 * cpu_s / screened, 1) if screened else None,
            }
        )
    )
    return 0


def _summary(
    results: list[dict[str, Any] | None],
    sent: int,
    flood: dict[str, Any],
    args: argparse.Namespace,
) -> dict[str, Any]:
    done = [r for r in results if r]
    if not done or not sent:
        return {"listeners_reporting": len(done)}
    per_sample = [r["cpu_per_sample_us"] for r in done if r["cpu_per_sample_us"]]
    us = statistics.median(per_sample) if per_sample else 0.0
    achieved = flood.get("achieved_hz") or 0.0
    screened = statistics.median(r["screened"] for r in done)
    return {
        "listeners_reporting": len(done),
        "probe_delivery_min": round(min(r["probes_received"] for r in done) / sent, 4),
        "screened_per_s_median": round(screened / args.seconds),
        "cpu_per_sample_us_median": us,
        # What the achieved flood costs one drone on a core of its own, and this host.
        "core_share_per_drone": round(us * achieved / 1e6, 3),
        "cores_for_all_listeners": round(us * achieved * len(done) / 1e6, 2),
    }


def _cpu_s(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return round((int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK"), 2)


def _ms(seconds: float) -> float:
    return round(seconds * 1000, 1)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--listeners", type=int, default=7, help="drones' intakes")
    parser.add_argument("--rate", type=float, default=20000.0, help="flood, messages/s")
    parser.add_argument("--seconds", type=float, default=10.0, help="flood duration")
    parser.add_argument("--probe-hz", type=float, default=50.0, help="honest frames/s")
    parser.add_argument("--listener", type=Path, help=argparse.SUPPRESS)  # a clue: be one
    parser.add_argument("--router", help=argparse.SUPPRESS)
    return parser


if __name__ == "__main__":
    sys.exit(main())
