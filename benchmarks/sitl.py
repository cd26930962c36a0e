"""The swarm on real ArduCopter SITL autopilots: what one autopilot per drone costs, as JSON.

    python benchmarks/sitl.py --sitl PATH [--drones 5,10] [--zombies 1] [--speedups 10,5,2]
                              [--waypoints 3] [--sigma 0.5] [--seed 1] [--keep DIR]

For every N it plans a 3-D mission (`swarm plan --faults Z`, or where that does not
certify, as at N = 5, the largest budget that does: the run is then over budget) and
flies a fresh copy of it with `swarm run --vehicle ardupilot --sitl PATH --zombies Z
--time-scale X`, from the highest speedup down until a run completes (every honest drone
finished). Per run:
  - wall time; from launch (our `Popen`) to every honest drone airborne and to the first
    honest decision (the drones' logs, `swarmd.eventlog.read_log`); summary.json's
    start-up; the time scale achieved (mission s per wall s from `start` on: the mission
    clock follows the autopilot's, so this is the SITLs' real speedup);
  - CPU: utime + stime (/proc/<pid>/stat) of the launcher and of each process in
    results/processes.json, sampled every SAMPLE_PERIOD_S by a thread at nice 19, so each
    misses at most its last period; `cpu_total_s` is exact (our children's rusage);
  - decision error against truth, wrong decisions, and how the honest drones decided;
  - GNSS error: GPS fixes against the simulated truth (SIM, SIM_GPS1_LAG_MS earlier) in
    each SITL's dataflash log while hovering; and `report_offset_m`, each honest report
    (the mean of its fixes) against the point its drone flew to: what the protocol saw;
  - the 1-minute load average before, at most during, and after the run.

Why σ = 0.5 m: SITL's GPS is nearly noiseless (SIM_GPS1_NOISE 0), but a drone measures
once its autopilot is within the arrival tolerance (1 m) and slow, which an overshooting
copter first is past its point, so a report sits up to about 1 m off it: τ = 3σ = 1.5 m
keeps every honest one an inlier.
"""

from __future__ import annotations

import argparse
import bisect
import contextlib
import hashlib
import io
import json
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from pymavlink import DFReader

from launcher import cli
from launcher.results.provenance import code_state, machine
from launcher.runner import sitl
from swarmd import eventlog
from swarmd.core.messages import DroneId
from swarmd.errors import ConfigError, SwarmError
from swarmd.geodesy import geodetic_to_enu
from swarmd.mission import Origin

Json = dict[str, Any]
SIGMA_M = 0.5  # see the module docstring
SAMPLE_PERIOD_S = 0.5
RUN_TIMEOUT_S = 1800.0  # beyond swarm run's own deadline: only a hung launcher meets it
PORT_WAIT_S = 300.0  # another SITL user on this machine may hold 5760 + 10·i for a while
HOVER_M_S = 0.5
CLOCK_TICKS_S = os.sysconf("SC_CLK_TCK")
ROLES = ("sitl", "drone", "zombie", "router", "launcher")


def main(argv: Sequence[str] | None = None) -> int:
    """Plan, fly and measure every N (module docstring); print one JSON document."""
    parser = _parser()
    args = parser.parse_args(argv)
    sizes, speedups = _check(parser, args)
    try:
        binary = sitl.check_binary(Path(args.sitl or ""))
        defaults = sitl.find_defaults(binary)
    except ConfigError as err:
        parser.error(str(err))
    document: Json = {
        "benchmark": "sitl",
        "machine": {**machine("pymavlink", "eclipse-zenoh"), "load_average_1m": _load()},
        "code": code_state(),
        "sitl": {"binary": str(binary), "defaults": str(defaults), **_binary_facts(binary)},
        "config": {"drones": sizes, "speedups": speedups, "dim": 3}
        | {name: getattr(args, name) for name in ("zombies", "waypoints", "sigma", "seed")},
    }
    with contextlib.ExitStack() as stack:
        if args.keep is None:
            work = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="geoswarm-sitl-")))
        else:
            work = args.keep.resolve()  # swarm run hands SITL paths relative to its cwd
            work.mkdir(parents=True, exist_ok=True)
        document["sizes"] = [measure_size(n, args, binary, speedups, work) for n in sizes]
    json.dump(document, sys.stdout, indent=1)
    print()
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    env = os.environ.get("GEOSWARM_ARDUCOPTER")
    parser.add_argument("--sitl", default=env, metavar="PATH", help="or $GEOSWARM_ARDUCOPTER")
    parser.add_argument("--drones", default="5,10", help="comma-separated N")
    parser.add_argument("--zombies", type=int, default=1)
    parser.add_argument("--speedups", default="10,5,2", help="time scales to try, per N")
    parser.add_argument("--waypoints", type=int, default=3)
    parser.add_argument("--sigma", type=float, default=SIGMA_M, help="planned GNSS σ, m")
    parser.add_argument("--seed", type=int, default=1, help="plans the missions")
    parser.add_argument("--keep", type=Path, metavar="DIR", help="fly under DIR and keep it")
    return parser


def _check(
    parser: argparse.ArgumentParser, args: argparse.Namespace
) -> tuple[list[int], list[float]]:
    """The sizes and speedups (highest first); parser.error (exit 2) on any bad flag."""
    try:
        sizes = [int(n) for n in args.drones.split(",")]
        speedups = sorted({float(x) for x in args.speedups.split(",")}, reverse=True)
    except ValueError:
        parser.error("--drones and --speedups want comma-separated numbers")
    if min(sizes) < 4:  # d + 1 drones in 3-D
        parser.error("every --drones size must be at least 4")
    if not 0 <= args.zombies < min(sizes):
        parser.error("--zombies must be at least 0 and below every --drones size")
    if not all(math.isfinite(x) and x > 0 for x in speedups):
        parser.error("every --speedups value must be a positive number")
    if args.waypoints < 1 or not (math.isfinite(args.sigma) and args.sigma > 0):
        parser.error("--waypoints must be at least 1 and --sigma positive")
    if args.keep is not None and args.keep.exists() and any(args.keep.iterdir()):
        parser.error(f"--keep {args.keep} is not empty: give a new or empty directory")
    if not args.sitl:
        parser.error("--sitl PATH (or $GEOSWARM_ARDUCOPTER) is required")
    return sizes, speedups


def _binary_facts(binary: Path) -> Json:
    data = binary.read_bytes()
    return {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


# ---- one N: plan, then fly from the highest speedup down -----------------------------------------


def measure_size(
    n: int, args: argparse.Namespace, binary: Path, speedups: list[float], work: Path
) -> Json:
    plan_dir = work / f"n{n}" / "plan"
    planned = plan(plan_dir, n, args)
    runs = []
    for speedup in speedups:
        mission = plan_dir.parent / f"x{speedup:g}"
        shutil.copytree(plan_dir, mission)  # copy2 keeps the clues' 0600
        runs.append(fly(mission, binary, args.zombies, speedup))
        print(json.dumps(runs[-1]), file=sys.stderr)  # progress: one line per run
        if runs[-1]["completed"]:
            break
    held = [r["speedup"] for r in runs if r["completed"]]
    return {"n": n, "plan": planned, "held_speedup": held[0] if held else None, "runs": runs}


def plan(out: Path, n: int, args: argparse.Namespace) -> Json:
    """`swarm plan` with a budget of --zombies, or the largest that certifies."""
    argv = ["plan", "--out", str(out), "--drones", str(n), "--dim", "3", "--sigma", str(args.sigma)]
    argv += ["--waypoints", str(args.waypoints), "--seed", str(args.seed)]
    refusal = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(refusal):
        code = cli.main([*argv, "--faults", str(args.zombies)])
        if code != 0:
            code = cli.main([*argv, "--faults", "auto", "--force"])
    if code != 0:
        raise SystemExit(f"benchmarks/sitl.py: cannot plan N = {n}: {refusal.getvalue().strip()}")
    manifest = json.loads((out / "manifest.json").read_text())
    keys = ("fault_budget", "threshold", "m_star", "sigma_m", "tolerance_m", "error_bound_m")
    return {k: manifest[k] for k in keys} | {"over_budget": manifest["fault_budget"] < args.zombies}


def fly(mission: Path, binary: Path, zombies: int, speedup: float) -> Json:
    """One `swarm run` on SITL, with its CPU sampled; its figures (module docstring)."""
    n = json.loads((mission / "manifest.json").read_text())["drones"]
    held = _wait_for_ports(n)
    if held is not None:
        return {"speedup": speedup, "completed": False, "error": held}
    argv = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--json"]
    argv += ["--vehicle", "ardupilot", "--sitl", str(binary), "--zombies", str(zombies)]
    argv += ["--time-scale", f"{speedup:g}"]
    summary_out, err_out = mission / "summary.stdout.json", mission / "run.stderr"
    sampler = CPUSampler(mission)
    children_before, load_before = _children_cpu_s(), _load()
    launched = time.time()
    with summary_out.open("wb") as out, err_out.open("wb") as err:
        launcher = subprocess.Popen(argv, stdout=out, stderr=err)
    sampler.start(launcher.pid)
    try:
        launcher.wait(timeout=RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        launcher.terminate()  # the launcher stops every SITL and drone on SIGTERM
        launcher.wait()
    finally:
        sampler.stop()
    figures: Json = {"speedup": speedup, "exit_code": launcher.returncode}
    figures["load_average_1m"] = {"before": load_before, "max": sampler.load_max, "after": _load()}
    figures["cpu_total_s"] = round(_children_cpu_s() - children_before, 1)
    try:
        summary = json.loads(summary_out.read_text())
    except ValueError:
        tail = err_out.read_text(errors="replace").strip().splitlines()[-1:]
        return figures | {"completed": False, "error": tail[0] if tail else "no summary"}
    return figures | run_figures(mission, summary, launched, sampler)


def _wait_for_ports(n: int) -> str | None:
    """None once every port of N instances is free, else what still holds one."""
    deadline = time.monotonic() + PORT_WAIT_S
    while True:
        try:
            sitl.check_ports(n)
            return None
        except ConfigError as err:
            if time.monotonic() >= deadline:
                return str(err)
        time.sleep(2.0)


# ---- what one run measured -----------------------------------------------------------------------


def run_figures(mission: Path, summary: Json, launched: float, sampler: CPUSampler) -> Json:
    honest = [p["drone"] for p in summary["processes"] if p["role"] == "drone"]
    logs = _honest_logs(mission, honest)
    errors = [s["max_error_m"] for s in summary["steps"] if s["max_error_m"] is not None]
    cpu = sampler.by_role(summary["processes"])
    flash = dataflash(mission / "results" / "sitl")
    sim_s = sum(flash["sim_s"])
    return {
        "completed": summary["ended"] == "exited"
        and summary["honest_finished"] == summary["honest_total"] > 0,
        "outcome": summary["outcome"],
        "ended": summary["ended"],
        "honest_finished": summary["honest_finished"],
        "honest_total": summary["honest_total"],
        "wrong_decisions": summary["wrong_decisions"],
        "aborted_at_steps": summary["aborted_at_steps"],
        "honest_decisions": _decisions(summary["steps"], logs),
        "wall_s": _round(summary["wall_time_s"]),
        "startup_s": _round(summary["startup_s"]),
        "airborne_s": _round(_last_first(logs, _is_flying, launched)),
        "first_decision_s": _round(_first(logs, eventlog.Decided, launched)),
        "mission_s": _round(summary["mission_time_s"]),
        "time_scale_achieved": _spread([_achieved(entries) for entries in logs.values()], 2),
        "decision_error_m": {
            "max": _round(max(errors), 3) if errors else None,
            "median_per_step": [_round(s["median_error_m"], 3) for s in summary["steps"]],
            "error_bound_m": _round(summary["error_bound_m"]),
        },
        "cpu_s": cpu,
        "sitl_sim_s": _spread(flash["sim_s"], 1),
        "sitl_cpu_s_per_sim_s": _round(cpu["sitl"]["sum"] / sim_s, 4) if sim_s else None,
        "firmware": flash["firmware"],
        "gnss_error_m": flash["gnss_error_m"],
        "report_offset_m": _axes(report_offsets(logs)),
    }


def _decisions(steps: list[Json], logs: dict[int, list[eventlog.Entry]]) -> Json:
    """How the honest drones decided: solved themselves, or adopted peers' decisions (which
    a drone whose own solve was ambiguous does); and their abstentions by reason."""
    made = [d for s in steps for d in s["decisions"].values() if d is not None]
    abstained = [
        e.record.reason for entries in logs.values() for e in entries
        if isinstance(e.record, eventlog.Abstained)
    ]  # fmt: skip
    return {
        "solved": sum(not d["adopted"] for d in made),
        "adopted": sum(d["adopted"] for d in made),
        "abstained": dict(Counter(abstained)),
    }


def _honest_logs(mission: Path, honest: Iterable[int]) -> dict[int, list[eventlog.Entry]]:
    logs = {}
    for drone in honest:
        try:
            logs[drone] = eventlog.read_log(mission / "results" / "logs" / f"drone-{drone}.jsonl")
        except SwarmError:
            continue  # a drone that never logged: the summary counts it unfinished
    return logs


def _is_flying(entry: eventlog.Entry) -> bool:
    return isinstance(entry.record, eventlog.VehicleState) and entry.record.state == "flying"


def _last_first(logs: dict[int, list[eventlog.Entry]], match: Any, since: float) -> float | None:
    """Wall s from `since` until every log has an entry that `match`es (None: one never)."""
    firsts = [next((e.t_wall_s for e in entries if match(e)), None) for entries in logs.values()]
    if not firsts or None in firsts:
        return None
    return max(t for t in firsts if t is not None) - since


def _first(logs: dict[int, list[eventlog.Entry]], kind: type, since: float) -> float | None:
    times = [e.t_wall_s for entries in logs.values() for e in entries if isinstance(e.record, kind)]
    return min(times) - since if times else None


def _achieved(entries: list[eventlog.Entry]) -> float | None:
    """Mission s per wall s from the `start` record to the last one."""
    start = next((e for e in entries if isinstance(e.record, eventlog.Start)), None)
    last = entries[-1]
    if start is None or last.t_wall_s - start.t_wall_s < 1.0:
        return None
    return (last.t_mission_s - start.t_mission_s) / (last.t_wall_s - start.t_wall_s)


def report_offsets(logs: dict[int, list[eventlog.Entry]]) -> list[tuple[float, ...]]:
    """Each honest drone's own report in a solve, minus the point it flew to for that step."""
    offsets = []
    for drone, entries in logs.items():
        targets: dict[int, tuple[float, ...]] = {}
        for e in entries:
            if isinstance(e.record, eventlog.Fly):
                targets[e.record.step] = e.record.target_enu_m
            elif isinstance(e.record, eventlog.Decided | eventlog.Abstained):
                own = dict(e.record.reports).get(DroneId(drone))
                target = targets.get(e.record.step)
                if own is not None and target is not None:
                    offsets.append(tuple(r - t for r, t in zip(own, target, strict=True)))
    return offsets


# ---- GNSS error from the SITLs' dataflash logs ---------------------------------------------------


def dataflash(sitl_dir: Path) -> Json:
    """What the SITLs' dataflash logs say: each one's simulated seconds (its last SIM
    record), its firmware, and the GNSS error while hovering, over every instance."""
    errors: list[tuple[float, ...]] = []
    sim_s: list[float] = []
    version = None
    for directory in sorted(sitl_dir.glob("drone-*")):
        seconds = []  # one boot per instance: all its logs count from it
        for log in sorted(directory.glob("logs/*.BIN")):
            found, said, last_s = _read_dataflash(log)
            errors, version = errors + found, version or said
            seconds.append(last_s)
        sim_s += [max(seconds)] if seconds else []
    return {"firmware": version, "sim_s": sim_s, "gnss_error_m": _axes(errors)}


def _read_dataflash(path: Path) -> tuple[list[tuple[float, ...]], str | None, float]:
    """(e, n, u) of each hovering 3-D fix minus the truth SIM_GPS1_LAG_MS earlier; the
    firmware's name; the last simulated second logged."""
    reader = DFReader.DFReader_binary(str(path))
    truth: list[tuple[float, float, float, float]] = []
    fixes: list[tuple[float, float, float, float]] = []
    lag_s, version = 0.0, None
    while (m := reader.recv_match(type=["GPS", "SIM", "PARM", "MSG"])) is not None:
        kind = m.get_type()
        if kind == "SIM":
            truth.append((m.TimeUS * 1e-6, m.Lat, m.Lng, m.Alt))
        elif kind == "GPS" and m.Status >= 3 and m.Spd < HOVER_M_S and abs(m.VZ) < HOVER_M_S:
            fixes.append((m.TimeUS * 1e-6, m.Lat, m.Lng, m.Alt))
        elif kind == "PARM" and m.Name == "SIM_GPS1_LAG_MS":
            lag_s = m.Value / 1000.0
        elif kind == "MSG" and version is None and m.Message.startswith("ArduCopter"):
            version = m.Message
    times = [t for t, *_ in truth]
    errors: list[tuple[float, ...]] = []
    for t, lat, lon, alt in fixes:
        k = bisect.bisect_left(times, t - lag_s)
        if 0 < k < len(truth):
            (t0, *a), (t1, *b) = truth[k - 1], truth[k]
            w = (t - lag_s - t0) / (t1 - t0) if t1 > t0 else 0.0
            true = Origin(*(x + w * (y - x) for x, y in zip(a, b, strict=True)))
            errors.append(geodetic_to_enu(lat, lon, alt, true))
    return errors, version, times[-1] if times else 0.0


# ---- CPU -----------------------------------------------------------------------------------------


class CPUSampler:
    """utime + stime of the launcher and of every process in results/processes.json."""

    def __init__(self, mission: Path) -> None:
        self.processes_json = mission / "results" / "processes.json"
        self.cpu_s: dict[int, float] = {}  # pid -> the last reading
        self.load_max = 0.0
        self._pids: list[int] = []
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self, launcher_pid: int) -> None:
        self._launcher, self._pids = launcher_pid, [launcher_pid]
        self._thread.start()

    def stop(self) -> None:
        self._done.set()
        self._thread.join()

    def _run(self) -> None:
        # Niceness is per thread on Linux: only this thread yields, to everything else.
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
        while not self._done.wait(SAMPLE_PERIOD_S):
            if len(self._pids) == 1 and self.processes_json.exists():
                with contextlib.suppress(OSError, ValueError):
                    listed = json.loads(self.processes_json.read_text())
                    self._pids += [int(p["pid"]) for p in listed]
            for pid in self._pids:
                with contextlib.suppress(OSError, IndexError, ValueError):
                    self.cpu_s[pid] = _cpu_s(pid)
            self.load_max = max(self.load_max, _load())

    def by_role(self, processes: list[Json]) -> Json:
        """Per role: the median and largest CPU seconds, and the sum."""
        roles = {p["pid"]: p["role"] for p in processes} | {self._launcher: "launcher"}
        out: Json = {}
        for role in ROLES:
            seconds = [s for pid, s in self.cpu_s.items() if roles.get(pid) == role]
            out[role] = _spread(seconds, 1) | {"sum": _round(sum(seconds)), "count": len(seconds)}
        return out


def _cpu_s(pid: int) -> float:
    # utime and stime are fields 14 and 15 of man 5 proc; the name before them has spaces.
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS_S


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _load() -> float:
    return round(os.getloadavg()[0], 2)


# ---- helpers -------------------------------------------------------------------------------------


def _axes(vectors: list[tuple[float, ...]]) -> Json:
    """Per-axis (e, n, u) σ and mean, and the largest 3-D norm, in metres."""
    if not vectors:
        return {"samples": 0}
    columns = list(zip(*vectors, strict=True))
    return {
        "samples": len(vectors),
        "sigma_enu": [_round(statistics.pstdev(c), 4) for c in columns],
        "mean_enu": [_round(statistics.fmean(c), 4) for c in columns],
        "max_norm": _round(max(math.hypot(*v) for v in vectors), 4),
    }


def _spread(values: Iterable[float | None], digits: int) -> Json:
    present = sorted(v for v in values if v is not None)
    if not present:
        return {"median": None, "min": None, "max": None}
    figures = {"median": statistics.median(present), "min": present[0], "max": present[-1]}
    return {name: round(value, digits) for name, value in figures.items()}


def _round(value: float | None, digits: int = 1) -> float | None:
    return None if value is None else round(value, digits)


if __name__ == "__main__":
    sys.exit(main())
