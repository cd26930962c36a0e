"""A keyless flood against a live swarm: what it costs, and whom it fools.

    python benchmarks/flood.py [--drones 7] [--waypoints 3] [--rate 20000] [--repeats 1]
                               [--keys protocol] [--time-scale 4]

It plans one 2-D mission (f = 1) and flies it with `swarm run`, alternating an
undisturbed flight and one with `swarm run --outsiders` starting
`swarm-adversary outsider flood` at --rate messages per second for the whole flight,
on --keys (default: protocol keys only, every one a valid-looking key naming a roster
member and the current step, so that filtering by key alone saves nothing; half the
payloads are well-formed frames signed with the outsider's own key). Each flight is
read from its summary and logs:

- `wall_s` (the launcher's), and the drones' peak RSS (VmHWM from /proc, drones only:
  not the router, not the outsider);

- `taken_for_dead`: membership lines, in any honest drone's log, that leave out a drone
  still running at the time (before the first drone finished or aborted): a live drone
  looked dead;
- `wrong_decisions`, `honest_finished`, and the outsider counts (`outsiders`, what the
  drones refused from outsiders) apart from the insiders' `rejections`;
- `attempts`: decisions taken on a retry (attempt > 0), summed over drones and steps;
- the flood's own report: the rate it achieved.

Targets (issue 19): wall time within 1.2x and peak RSS within 1.5x of the undisturbed
flight, nobody taken for dead, no wrong decision. Prints one JSON document on stdout.

    python benchmarks/flood.py --start-wait [--drones 7] [--rate 10000] [--size 2048]

measures instead what a flood does to drones waiting for the mission to start (the
issue found 30 -> 140 MB with 2 KB messages at 10^4/s): it starts a router and every
drone but the last (so the others wait, `--start-wait` 120 s), floods `--size`-byte
payloads at --rate for --seconds from benchmarks/flooder.py, then stops the drones and
reports each one's RSS before the flood, its peak (VmHWM) after it, and what its exit
line counted from the outsiders.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from launcher import cli
from launcher.results.provenance import code_state, machine
from launcher.runner.links import free_ports
from swarmd import eventlog


def _load_sibling(name: str) -> Any:
    """benchmarks/<name>.py as a module (benchmarks/ is a folder of scripts)."""
    spec = importlib.util.spec_from_file_location(
        f"geoswarm_bench_{name}", Path(__file__).with_name(f"{name}.py")
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


swarm_bench = _load_sibling("swarm")  # `_processes`: the run's processes.json
SAMPLE_S = 0.5


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--drones", type=int, default=7)
    parser.add_argument("--waypoints", type=int, default=3)
    parser.add_argument("--rate", type=float, default=20_000.0, help="flood messages/s")
    parser.add_argument("--keys", default="protocol", help="the flood's key families")
    parser.add_argument("--repeats", type=int, default=1, help="flights of each kind")
    parser.add_argument("--time-scale", type=float, default=4.0)
    parser.add_argument("--start-wait", action="store_true", help="flood the start wait")
    parser.add_argument("--size", type=int, default=2048, help="--start-wait: payload bytes")
    parser.add_argument("--seconds", type=float, default=10.0, help="--start-wait: flood s")
    args = parser.parse_args(argv)
    if args.start_wait:
        return _print(start_wait(args.drones, args.rate, args.size, args.seconds))
    if args.drones < 5 or args.waypoints < 1 or args.repeats < 1 or not args.rate > 0:
        parser.error("--drones at least 5, --waypoints and --repeats at least 1, --rate > 0")
    runs = []
    with tempfile.TemporaryDirectory(prefix="geoswarm-flood-") as work:
        mission = _plan(Path(work) / "m", args.drones, args.waypoints)
        schedule = Path(work) / "flood.json"
        attack = {"mode": "flood", "rate_hz": args.rate, "keys": args.keys.split(","), "seed": 1}
        schedule.write_text(json.dumps({"outsiders": [attack]}))
        for repeat in range(args.repeats):
            for flooded in (False, True):
                flags = ["--outsiders", str(schedule)] if flooded else []
                runs.append(_flight(mission, args.time_scale, flags, flooded, repeat))
                print(json.dumps(runs[-1]), file=sys.stderr)  # progress
    document = {
        "date": swarm_bench._today(),
        "machine": machine("eclipse-zenoh"),
        "code": code_state(),
        "drones": args.drones,
        "waypoints": args.waypoints,
        "rate_hz": args.rate,
        "keys": args.keys,
        "time_scale": args.time_scale,
        "runs": runs,
        "comparison": _compare(runs),
    }
    return _print(document)


def _print(document: dict[str, Any]) -> int:
    json.dump(document, sys.stdout, indent=1)
    print()
    return 0


def start_wait(n: int, rate: float, size: int, seconds: float) -> dict[str, Any]:
    """Drones 0 .. n-2 waiting for the last, flooded (see the module docstring)."""
    with tempfile.TemporaryDirectory(prefix="geoswarm-flood-wait-") as work:
        mission = _plan(Path(work) / "m", n, 1)
        manifest = json.loads((mission / "manifest.json").read_text())
        port = free_ports(1)[0]
        endpoint = f"tcp/127.0.0.1:{port}"
        children: list[subprocess.Popen[bytes]] = []
        try:
            router = [sys.executable, "-m", "launcher.cli", "router", "--listen", endpoint]
            children.append(_spawn([*router, "--no-multicast"], Path(work) / "router.out"))
            time.sleep(2.0)  # the router binds; the drones retry their connect anyway
            drones = [_drone(mission, d, endpoint, Path(work)) for d in range(n - 1)]
            children += drones
            _wait_for_logs(Path(work), n - 1)
            time.sleep(2.0)  # settled in the start wait
            before = [_status(p.pid, "VmRSS:") for p in drones]
            flooder = [sys.executable, str(Path(__file__).with_name("flooder.py"))]
            flooder += [manifest["mission_id"], str(n), endpoint, str(rate), str(seconds)]
            flood = subprocess.run([*flooder, str(size)], capture_output=True, check=True)
            peak = [_status(p.pid, "VmHWM:") for p in drones]
            for p in drones:
                p.terminate()
            for p in drones:
                p.wait(timeout=30)
            exits = [_exit_line(Path(work) / f"drone-{d}.jsonl") for d in range(n - 1)]
        finally:
            for child in children:
                if child.poll() is None:
                    child.kill()
                    child.wait()
    return {
        "date": swarm_bench._today(),
        "machine": machine("eclipse-zenoh"),
        "code": code_state(),
        "measure": "start wait",
        "drones_waiting": n - 1,
        "payload_bytes": size,
        "flood": json.loads(flood.stdout),
        "rss_before_mib": [round(k / 1024, 1) for k in before],
        "peak_rss_mib": [round(k / 1024, 1) for k in peak],
        "outsiders": [e.get("outsiders") for e in exits],
        "queue_overflow": [e.get("queue_overflow") for e in exits],
    }


def _drone(mission: Path, d: int, endpoint: str, work: Path) -> subprocess.Popen[bytes]:
    argv = [sys.executable, "-m", "swarmd.cli", "--manifest", str(mission / "manifest.json")]
    argv += ["--clue", str(mission / "clues" / f"drone-{d}.json"), "--zenoh-connect", endpoint]
    argv += ["--no-multicast", "--start-wait", "120", "--log", str(work / f"drone-{d}.jsonl")]
    return _spawn(argv, work / f"drone-{d}.out")


def _spawn(argv: list[str], out: Path) -> subprocess.Popen[bytes]:
    with out.open("wb") as sink:
        return subprocess.Popen(argv, stdout=sink, stderr=subprocess.STDOUT)


def _wait_for_logs(work: Path, count: int) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        logs = [work / f"drone-{d}.jsonl" for d in range(count)]
        if all(p.exists() and p.stat().st_size for p in logs):
            return
        time.sleep(0.2)
    raise RuntimeError("the drones did not start within 60 s")


def _status(pid: int, field: str) -> int:
    text = Path(f"/proc/{pid}/status").read_text()
    return int(next(x for x in text.splitlines() if x.startswith(field)).split()[1])


def _exit_line(log: Path) -> dict[str, Any]:
    for line in reversed(log.read_text().splitlines()):
        record: dict[str, Any] = json.loads(line)
        if record.get("event") == "exit":
            return record
    return {}


def _plan(mission: Path, n: int, waypoints: int) -> Path:
    plan = ["plan", "--out", str(mission), "--drones", str(n), "--dim", "2"]
    plan += ["--waypoints", str(waypoints), "--seed", "1"]
    with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet):
        assert cli.main(plan) == 0
    return mission


def _flight(
    mission: Path, scale: float, flags: Sequence[str], flooded: bool, repeat: int
) -> dict[str, Any]:
    before = os.getloadavg()
    summary, peaks_kib = fly(mission, scale, flags)
    logs = Path(summary["logs"])
    rss = sorted(peaks_kib.values())
    return {
        "flooded": flooded,
        "repeat": repeat,
        "loadavg_1m_before": round(before[0], 2),
        "success": summary["success"],
        "honest_finished": summary["honest_finished"],
        "wrong_decisions": summary["wrong_decisions"],
        "wall_s": round(summary["wall_time_s"], 1),
        "mission_s": round(summary["mission_time_s"], 1),
        "drone_rss_mib": {
            "median": round(statistics.median(rss) / 1024, 1) if rss else None,
            "max": round(rss[-1] / 1024, 1) if rss else None,
        },
        "taken_for_dead": taken_for_dead(logs, summary),
        "attempts": retries(logs, summary),
        "rejections": summary["rejections"],
        "outsiders": summary.get("outsiders", {}),
        "flood": [_flood_report(r) for r in summary.get("outsider_attacks", [])],
    }


def fly(mission: Path, scale: float, flags: Sequence[str]) -> tuple[dict[str, Any], dict[int, int]]:
    """`swarm run --json` as a subprocess; its summary, and each drone process's peak
    RSS (VmHWM, KiB), sampled from /proc every SAMPLE_S (the kernel keeps the peak)."""
    argv = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--json"]
    argv += ["--time-scale", str(scale), *flags]
    out_path = mission.parent / f"{mission.name}.summary.json"
    peaks: dict[int, int] = {}
    with out_path.open("wb") as out:
        launcher = subprocess.Popen(argv, stdout=out, stderr=subprocess.DEVNULL)
        while launcher.poll() is None:
            _sample(mission, peaks)
            time.sleep(SAMPLE_S)
    return json.loads(out_path.read_text()), peaks


def _sample(mission: Path, peaks: dict[int, int]) -> None:
    for proc in swarm_bench._processes(mission):
        if proc["role"] != "drone":
            continue
        with contextlib.suppress(OSError, ValueError, IndexError, StopIteration):
            status = Path(f"/proc/{proc['pid']}/status").read_text()
            line = next(x for x in status.splitlines() if x.startswith("VmHWM:"))
            peaks[proc["pid"]] = max(peaks.get(proc["pid"], 0), int(line.split()[1]))


def _honest(summary: dict[str, Any]) -> list[int]:
    liars = set(summary["liars"])
    drones = [p["drone"] for p in summary["processes"] if p["role"] == "drone"]
    return [d for d in drones if d not in liars]


def taken_for_dead(logs: Path, summary: dict[str, Any]) -> int:
    """Membership lines in honest drones' logs that leave out a roster member before
    any drone has finished (every drone was alive then)."""
    honest = _honest(summary)
    entries = {d: eventlog.read_log(logs / f"drone-{d}.jsonl") for d in honest}
    ending = ("finished", "aborted", "exit")  # a drone that ends may rightly look gone
    ends = [e.t_wall_s for log in entries.values() for e in log if e.record.kind in ending]
    first_end = min(ends, default=float("inf"))
    roster = set(range(summary["drones"]))
    count = 0
    for log in entries.values():
        started = False
        for entry in log:
            record = entry.record
            started = started or isinstance(record, eventlog.Start)
            if isinstance(record, eventlog.Membership) and started and entry.t_wall_s < first_end:
                count += not roster <= set(record.alive)
    return count


def retries(logs: Path, summary: dict[str, Any]) -> int:
    """Decisions (solved or adopted) that took more than one attempt."""
    total = 0
    for drone in _honest(summary):
        for record in eventlog.entries_of(
            eventlog.read_log(logs / f"drone-{drone}.jsonl"), eventlog.Decided
        ):
            total += record.attempt > 0
    return total


def _flood_report(report: dict[str, Any]) -> dict[str, Any]:
    stats = report.get("stats") or {}
    wanted = ("name", "mode", "sent", "achieved_hz", "active_s", "connected", "put_errors")
    return {k: stats[k] for k in wanted if k in stats}


def _compare(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Flooded over undisturbed: the medians' ratios, and the worst of the rest."""

    def median(flooded: bool, pick: Any) -> float:
        return statistics.median(float(pick(r)) for r in runs if r["flooded"] is flooded)

    def peak_rss(r: dict[str, Any]) -> float:
        return float(r["drone_rss_mib"]["max"] or 0.0)

    wall = median(True, lambda r: r["wall_s"]) / median(False, lambda r: r["wall_s"])
    rss = median(True, peak_rss) / max(median(False, peak_rss), 1e-9)
    flooded = [r for r in runs if r["flooded"]]
    return {
        "wall_ratio": round(wall, 3),
        "peak_rss_ratio": round(rss, 3),
        "taken_for_dead": sum(r["taken_for_dead"] for r in flooded),
        "wrong_decisions": sum(r["wrong_decisions"] for r in runs),
        "all_succeeded": all(r["success"] for r in runs),
        "targets_met": wall <= 1.2
        and rss <= 1.5
        and all(r["taken_for_dead"] == 0 and r["wrong_decisions"] == 0 for r in runs),
    }


if __name__ == "__main__":
    sys.exit(main())
