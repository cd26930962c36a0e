"""Real swarms on this machine: consensus latency against bare Zenoh fan-in, RSS, start-up.

    python benchmarks/swarm.py [--quick] [--sizes 10,25,50,100] [--rounds 20] [--waypoints 5]

For every N (d = 3, K = 5 waypoints unless `--waypoints` says otherwise, no zombies) it
  1. plans a mission and flies it with `swarm run` (a router and N `swarmd`
     processes), at the time scale `TIME_SCALES` gives for N. The step-consensus
     latency is, per step, from the last honest `revealed` line (the last position
     published, stamped by its publisher as the fan-in's publications are) to the last
     honest `decided` line in the drones' logs;
  2. measures the bare fan-in on the same machine in the same run: N plain Python
     processes on the same bus code (`ZenohBus`, client mode, one router) publish one
     Reveal-sized message each at the same instant, `--rounds` times; the latency is
     from the last publication to every process holding all N - 1 messages;
     A second fan-in sends real Reveal frames (signed envelope + MAC tags) that every
     receiver decodes and authenticates (`Decoder.decode_frame`), as a drone must: the
     floor of one phase;
  3. counts the protocol frames published during the run (a listener on the router,
     subscribed to the mission's protocol keys like any peer), per step and by phase;
  4. samples every drone process's peak RSS (VmHWM), PSS and private dirty memory
     (/proc/<pid>/smaps_rollup) while it runs, and takes the launcher's start-up time
     from summary.json (invocation until every drone has logged `start`). The sampler
     is a thread at the lowest priority that reads smaps_rollup only every
     SMAPS_EVERY-th sweep: at N = 100 a sweep of it took 116 ms of CPU at full priority,
     which the swarm's consensus windows paid for and the fan-in's did not.
It prints one JSON document. `--quick` flies N = 10 only, with 2 waypoints; `--no-fanin`
skips step 2. Each step is one consensus sample, so comparing two versions of the code
wants more waypoints than the issue's five: a p50 of five samples moves by 10-30 %
between runs of the same code. `benchmarks/compare.py` runs this on two revisions.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import zenoh

from launcher import cli
from launcher.results.provenance import code_state, machine
from launcher.runner.local import DRONE_NICE, Supervisor, endpoint, free_ports
from swarmd import codec, eventlog
from swarmd.codec import Decoder
from swarmd.core.messages import DroneId, Header, MessageKind, Reveal
from swarmd.crypto import MAC_BYTES, PairwiseMacs, Signer
from swarmd.transport import keys, tls
from swarmd.transport.session_config import tls_client_config, zenoh_config
from swarmd.transport.zenoh_bus import ZenohBus

# Wall deadlines shrink with the time scale (wall = mission / scale); the scale is
# picked so that the shortest protocol deadline (reveal and decide, 5 mission s)
# stays several times above the measured processing time at that N on 2 cores.
TIME_SCALES = {10: 10.0, 25: 5.0, 50: 4.0, 100: 2.0}
ENVELOPE_BYTES = 137  # a signed 3-D Reveal envelope; its frame adds MAC_BYTES per drone
FANIN_PERIOD_S = {10: 0.5, 25: 0.5, 50: 1.0, 100: 2.0}
# Peak resident set (what the target is about), its file-backed and anonymous parts,
# and the proportional and private shares: the pages of Python, numpy and zenoh are
# shared by every drone process. The file-backed part depends on the kernel's page
# cache as much as on us (docs/figures.md, "Memory"), the anonymous part only on us.
MEMORY = {
    "rss": ("status", "VmHWM:"),
    "rss_file": ("status", "RssFile:"),
    "rss_anon": ("status", "RssAnon:"),
    "pss": ("smaps_rollup", "Pss:"),
    "private": ("smaps_rollup", "Private_Dirty:"),
}
SAMPLE_PERIOD_S = 0.5
# Reading smaps_rollup makes the kernel walk every mapping: 0.76 ms per drone process
# against 35 µs for status. VmHWM, the target, is a peak the kernel keeps itself.
SMAPS_EVERY = 10
RUN_TIMEOUT_S = 900.0


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.fanin_worker:
        return fanin_worker(args)
    try:
        sizes = [10] if args.quick else [int(n) for n in args.sizes.split(",")]
    except ValueError:
        parser.error(f"--sizes wants comma-separated integers, not {args.sizes!r}")
    if min(sizes) < 4 or args.waypoints < 1 or args.rounds < 1:  # 4: d + 1 drones in 3-D
        parser.error("every size must be at least 4, and --waypoints and --rounds at least 1")
    if args.keep is not None and args.keep.exists() and any(args.keep.iterdir()):
        parser.error(f"--keep {args.keep} is not empty: give a new or empty directory")
    waypoints = 2 if args.quick else args.waypoints
    rounds = 0 if args.no_fanin else 5 if args.quick else args.rounds
    with contextlib.ExitStack() as stack:
        if args.keep is None:
            work = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="geoswarm-bench-")))
        else:  # every mission, its results and its drones' logs stay, for a post-mortem
            work = args.keep
            work.mkdir(parents=True, exist_ok=True)
        results = []
        for n in sizes:
            results.append(measure(n, waypoints, rounds, work))
            print(json.dumps(results[-1]), file=sys.stderr)  # progress: one line per N
    document = {"date": _today(), "machine": machine("eclipse-zenoh"), "code": code_state()}
    json.dump(document | {"runs": results}, sys.stdout, indent=1)
    print()
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="N = 10 only, 2 waypoints")
    parser.add_argument("--sizes", default="10,25,50,100", help="comma-separated N")
    parser.add_argument("--rounds", type=int, default=20, help="fan-in rounds per N")
    parser.add_argument(
        "--waypoints", type=int, default=5, help="steps per mission: one sample each"
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--no-fanin", action="store_true", help="skip the bare fan-in baselines")
    parser.add_argument(
        "--keep",
        type=Path,
        metavar="DIR",
        help="plan and fly the missions under DIR and keep them (default: a temporary dir)",
    )
    # Internal: one fan-in process (see fanin_worker).
    parser.add_argument("--fanin-worker", action="store_true", help=argparse.SUPPRESS)
    for flag in ("--me", "--n", "--router", "--mission", "--period"):
        parser.add_argument(flag, help=argparse.SUPPRESS)
    parser.add_argument("--verify", action="store_true", help=argparse.SUPPRESS)
    return parser


def measure(n: int, waypoints: int, rounds: int, work: Path) -> dict[str, Any]:
    mission = work / f"n{n}"
    plan = ["plan", "--out", str(mission), "--drones", str(n), "--dim", "3"]
    plan += ["--waypoints", str(waypoints), "--seed", "1"]
    with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet):
        assert cli.main(plan) == 0
    scale = TIME_SCALES.get(n, 2.0)
    swarm = fly(mission, scale)
    period = FANIN_PERIOD_S.get(n, 2.0)
    figures: dict[str, Any] = {"n": n, "dim": 3, "waypoints": waypoints, "time_scale": scale}
    figures |= swarm
    for name, verify in (("fanin_ms", False), ("fanin_verified_ms", True)):
        if not rounds:
            continue
        fanin = fan_in(n, rounds, period, verify=verify)
        figures[name] = fanin
        suffix = "" if not verify else "_verified"
        if swarm["consensus_ms"]["p50"] and fanin["p50"]:
            figures[f"ratio{suffix}_p50"] = round(swarm["consensus_ms"]["p50"] / fanin["p50"], 2)
            figures[f"ratio{suffix}_p95"] = round(swarm["consensus_ms"]["p95"] / fanin["p95"], 2)
    return figures


# ---- the swarm ---------------------------------------------------------------------------------


def fly(mission: Path, scale: float, flags: Sequence[str] = ()) -> dict[str, Any]:
    """`swarm run` (with `flags`, e.g. --tls) as a subprocess, with an RSS sampler."""
    argv = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--json"]
    argv += ["--time-scale", str(scale), *flags]
    # A file, not a pipe: the summary outgrows a pipe's buffer long before we read it.
    summary_out = mission.parent / f"{mission.name}.summary.json"
    # The last flight's names its router, on a port nobody listens on any more.
    (mission / "results" / "processes.json").unlink(missing_ok=True)
    with summary_out.open("wb") as out:
        launcher = subprocess.Popen(argv, stdout=out, stderr=subprocess.DEVNULL)
    peaks: dict[int, dict[str, int]] = {}
    done = threading.Event()
    sampler = threading.Thread(target=_sample_drones, args=(mission, peaks, done), daemon=True)
    sampler.start()
    frames = FrameCounter(mission, mission / "tls" if "--tls" in flags else None)
    counter = threading.Thread(target=frames.listen, args=(done,), daemon=True)
    counter.start()
    try:
        launcher.wait(timeout=RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pass
    finally:
        if launcher.poll() is None:
            launcher.terminate()
            launcher.wait()
        done.set()
        sampler.join()
        counter.join()
    summary = json.loads(summary_out.read_text())
    steps = max(len(summary["steps"]), 1)
    return {
        "success": summary["success"],
        "outcome": summary["outcome"],
        "honest_finished": summary["honest_finished"],
        "wrong_decisions": summary["wrong_decisions"],
        "max_error_m": _round(max((s["max_error_m"] or 0.0) for s in summary["steps"])),
        "startup_s": round(summary["startup_s"] or 0.0, 2),
        "wall_s": round(summary["wall_time_s"], 1),
        "mission_s": round(summary["mission_time_s"], 1),
        "consensus_ms": _percentiles(consensus_latencies(mission, summary)),
        "messages": frames.figures(steps),
        **{f"{kind}_mib": _spread([p.get(kind, 0) for p in peaks.values()]) for kind in MEMORY},
    }


class FrameCounter:
    """Counts the protocol frames a run publishes, as a listener on its router sees them:
    connected once the launcher has written processes.json (before the first step's
    commitments: the drones still fly to their points), until the run is over. Under
    TLS (`tls_dir`) it dials as the launcher, whom the router's ACL lets listen."""

    def __init__(self, mission: Path, tls_dir: Path | None = None) -> None:
        self.mission, self.tls_dir = mission, tls_dir
        self.mission_id = json.loads((mission / "manifest.json").read_text())["mission_id"]
        self.by_phase: Counter[str] = Counter()
        self.bytes = 0
        self.connected = False

    def listen(self, done: threading.Event) -> None:
        router = None
        while router is None and not done.wait(0.2):
            router = _router_endpoint(self.mission)
        session = None
        while session is None and router is not None and not done.is_set():
            try:  # the router may not listen yet: processes.json comes first
                session = zenoh.open(self._config(router))
            except zenoh.ZError:
                done.wait(0.2)
                router = _router_endpoint(self.mission)
        if session is None:
            return
        with session:
            session.declare_subscriber(keys.all_messages(self.mission_id), self._on)
            self.connected = True
            done.wait()  # closing the session ends the subscription

    def _config(self, router: str) -> zenoh.Config:
        if self.tls_dir is None:
            return zenoh_config("client", connect=[router], multicast=False)
        cert = tls.cert_path(self.tls_dir, tls.LAUNCHER)
        key = tls.key_path(self.tls_dir, tls.LAUNCHER)
        return tls_client_config(self.tls_dir / tls.CA_CERT, cert, key, [router])

    def _on(self, sample: zenoh.Sample) -> None:
        parsed = keys.step_and_phase(self.mission_id, str(sample.key_expr))
        phase = parsed[1] if parsed else "other"
        self.by_phase[phase] += 1
        self.bytes += len(sample.payload.to_bytes())

    def figures(self, steps: int) -> dict[str, Any] | None:
        if not self.connected:
            return None
        total = sum(self.by_phase.values())
        return {
            "total": total,
            "per_step": round(total / steps, 1),
            "bytes_per_step": round(self.bytes / steps),
            "by_phase": dict(sorted(self.by_phase.items())),
        }


def _router_endpoint(mission: Path) -> str | None:
    """The router's `--listen` endpoint, from the run's processes.json."""
    for proc in _processes(mission):
        argv = proc.get("argv") or []
        if proc.get("role") == "router" and "--listen" in argv[:-1]:
            return str(argv[argv.index("--listen") + 1])
    return None


def consensus_latencies(mission: Path, summary: dict[str, Any]) -> list[float]:
    """Per step and attempt: last honest `revealed` -> last honest `decided`, in ms."""
    last: dict[str, dict[tuple[int, int], float]] = {"revealed": {}, "decided": {}}
    honest = [p["drone"] for p in summary["processes"] if p["role"] == "drone"]
    for drone in honest:
        for entry in eventlog.read_log(mission / "results" / "logs" / f"drone-{drone}.jsonl"):
            record = entry.record
            if isinstance(record, eventlog.Revealed | eventlog.Decided):
                slot = (record.step, record.attempt)
                seen = last[record.kind]
                seen[slot] = max(seen.get(slot, 0.0), entry.t_wall_s)
    revealed, decided = last["revealed"], last["decided"]
    return [1000 * (decided[s] - revealed[s]) for s in sorted(decided) if s in revealed]


def _processes(mission: Path) -> list[dict[str, Any]]:
    path = mission / "results" / "processes.json"
    try:
        return list(json.loads(path.read_text()))
    except (OSError, ValueError):
        return []


def _sample_drones(mission: Path, peaks: dict[int, dict[str, int]], done: threading.Event) -> None:
    """Every SAMPLE_PERIOD_S until `done`: each drone's MEMORY figures into `peaks`."""
    # Niceness is per thread on Linux: only this thread yields, to everything else.
    os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
    sweep = 0
    while not done.wait(SAMPLE_PERIOD_S if sweep else 0.0):
        files = ("status", "smaps_rollup") if sweep % SMAPS_EVERY == 0 else ("status",)
        for proc in _processes(mission):
            if proc["role"] != "router":
                _sample_memory(proc["pid"], peaks.setdefault(proc["pid"], {}), files)
        sweep += 1


def _sample_memory(pid: int, peak: dict[str, int], files: Sequence[str]) -> None:
    """Keep the peak (KiB) of each MEMORY figure of `pid` read from `files`."""
    for name in files:
        try:
            text = Path(f"/proc/{pid}/{name}").read_text()
        except OSError:
            return  # it has exited: its peaks so far stand
        for line in text.splitlines():
            for kind, (path, field) in MEMORY.items():
                if path == name and line.startswith(field):
                    peak[kind] = max(peak.get(kind, 0), int(line.split()[1]))


def _spread(kib: list[int]) -> dict[str, float] | None:
    values = sorted(v / 1024 for v in kib if v)
    if not values:
        return None
    return {"median": _round(statistics.median(values)), "max": _round(values[-1])}


# ---- the bare fan-in baseline -----------------------------------------------------------------


def fan_in(n: int, rounds: int, period_s: float, *, verify: bool) -> dict[str, Any]:
    """N plain bus processes, all-to-all, `rounds` simultaneous bursts. With `verify`,
    every message is a signed Reveal that every receiver decodes and verifies."""
    mission = f"bench-fanin-{n}-{os.getpid()}"
    port = free_ports(1)[0]
    with tempfile.TemporaryDirectory() as work, Supervisor() as supervisor:
        out = Path(work)
        router = [sys.executable, "-m", "launcher.cli", "router", "--no-multicast"]
        supervisor.spawn("router", "router", [*router, "--listen", endpoint(port)], out / "r.out")
        _wait_for_text(out / "r.out", "router listening on")
        workers = []
        for i in range(n):
            argv = [sys.executable, __file__, "--fanin-worker", "--me", str(i), "--n", str(n)]
            argv += ["--router", endpoint(port), "--mission", mission, "--period", str(period_s)]
            argv += ["--rounds", str(rounds), *(["--verify"] if verify else [])]
            # At the drones' priority, as `swarm run` starts them: the router outranks both.
            worker = supervisor.spawn(f"w{i}", "worker", argv, out / f"w{i}.out", nice=DRONE_NICE)
            workers.append(worker)
        _go(mission, port, n, period_s)
        deadline = time.monotonic() + 120 + rounds * period_s
        while any(w.returncode is None for w in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        reports = [_last_json(out / f"w{i}.out") for i in range(n)]
    latencies = []
    for r in range(rounds):
        pubs = [rep["pub"][r] for rep in reports if rep and rep["pub"][r] is not None]
        done = [rep["done"][r] for rep in reports if rep]
        if len(pubs) == n and all(d is not None for d in done):
            latencies.append(1000 * (max(done) - max(pubs)))
    return _percentiles(latencies) | {"rounds_complete": len(latencies), "rounds": rounds}


def _go(mission: str, port: int, n: int, period_s: float) -> None:
    """Once every worker's liveliness token is up, tell them all when round 0 is."""
    session = zenoh.open(zenoh_config("client", connect=[endpoint(port)], multicast=False))
    try:
        present: set[str] = set()
        lock = threading.Lock()

        def on_token(sample: zenoh.Sample) -> None:
            with lock:
                present.add(str(sample.key_expr))

        watcher = session.liveliness().declare_subscriber(
            keys.all_alive(mission), on_token, history=True
        )
        deadline = time.monotonic() + 120
        while len(present) < n and time.monotonic() < deadline:
            time.sleep(0.1)
        session.put(keys.control(mission, "go"), json.dumps(time.time() + 1.0).encode())
        time.sleep(0.5)
        watcher.undeclare()  # type: ignore[no-untyped-call]
    finally:
        session.close()  # type: ignore[no-untyped-call]


def fanin_worker(args: argparse.Namespace) -> int:
    """One fan-in process: publish at each round's instant, note when all N - 1 arrived."""
    me, n, rounds, period = int(args.me), int(args.n), int(args.rounds), float(args.period)
    config = zenoh_config("client", connect=[args.router], multicast=False)
    subs = [keys.all_messages(args.mission), keys.control(args.mission, "go")]
    bus = ZenohBus.open(config, args.mission, DroneId(me), subs, open_timeout_s=60)
    signers = [Signer.from_hex(hashlib.sha256(b"%d" % i).hexdigest()) for i in range(n)]
    public = [s.public_hex for s in signers]
    decoder = Decoder(args.mission, 3, public, commit_reveal=True)
    macs = PairwiseMacs(signers[me], public, me, args.mission)
    bare = bytes(ENVELOPE_BYTES + MAC_BYTES * n)  # as many bytes as a drone's Reveal frame
    pub: list[float | None] = [None] * rounds
    done: list[float | None] = [None] * rounds
    seen: list[set[str]] = [set() for _ in range(rounds)]
    t0 = None
    deadline = time.time() + 180
    try:
        while time.time() < deadline:
            # Sleep until a sample arrives or our next publication is due, not in a spin.
            due = t0 + (sum(p is not None for p in pub)) * period if t0 is not None else None
            bus.wait(0.05 if due is None else min(0.05, max(0.0, due - time.time())))
            for key, payload in bus.drain():
                if key.endswith("/ctl/go"):
                    t0 = float(json.loads(payload))
                    continue
                if args.verify:
                    decoder.decode_frame(payload, macs)  # as a drone must, to count it
                r = int(key.split("/")[3])
                seen[r].add(key)
                if len(seen[r]) == n - 1 and done[r] is None:
                    done[r] = time.time()
            if t0 is None:
                continue
            r = int((time.time() - t0) // period)
            if 0 <= r < rounds and pub[r] is None:
                key = keys.message(args.mission, r, MessageKind.REVEAL, DroneId(me))
                payload = _reveal(args.mission, r, me, signers[me], macs) if args.verify else bare
                pub[r] = time.time()
                bus.publish(key, payload)
            if r >= rounds + 1 or all(d is not None for d in done):
                break
    finally:
        bus.close()
    print(json.dumps({"pub": pub, "done": done}), flush=True)
    return 0


def _reveal(mission: str, step: int, me: int, signer: Signer, macs: PairwiseMacs) -> bytes:
    header = Header(mission, step, 0, DroneId(me))
    reveal = Reveal(header, (1234.5, -678.25, 90.125), bytes(16))
    return codec.frame(codec.encode(reveal, signer), macs)


def _wait_for_text(path: Path, text: str, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        time.sleep(0.05)
    raise RuntimeError(f"{path}: no {text!r} within {timeout_s} s")


def _last_json(path: Path) -> dict[str, Any] | None:
    for line in reversed(path.read_text(errors="replace").splitlines()):
        if line.startswith("{"):
            data = json.loads(line)
            return data if isinstance(data, dict) else None
    return None


# ---- helpers -------------------------------------------------------------------------------------


def _percentiles(samples_ms: list[float]) -> dict[str, Any]:
    if not samples_ms:
        return {"p50": None, "p95": None, "samples": 0}
    ordered = sorted(samples_ms)
    p95 = ordered[min(len(ordered) - 1, round(0.95 * (len(ordered) - 1)))]
    return {"p50": _round(statistics.median(ordered)), "p95": _round(p95), "samples": len(ordered)}


def _round(value: float) -> float:
    return round(value, 1)


def _today() -> str:
    return datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")


if __name__ == "__main__":
    sys.exit(main())
