"""Local processes against containers, and what each container fault does to a swarm.

    python benchmarks/containers.py [--sizes 10,25] [--waypoints 3] [--no-faults] [--keep DIR]

1. For each N (d = 3, no zombies), the same mission flown by `swarm run` as local
   processes and by `swarm run --containers`, one after the other in this run:
   start-up (local: invocation until every drone has logged `start`; containers: from
   the moment the image is ready, so `compose up` included), memory per drone (local:
   each process's peak RSS and its anonymous part; containers: each container's
   cgroup, peak anonymous memory and peak usage with the page cache charged to it),
   the step-consensus latency (last honest `revealed` to last honest `decided`, as
   benchmarks/swarm.py measures it) and the mission's wall time after start-up.
2. For each fault of tests/docker (7 drones, d = 2, f = 1, T = 5, --time-scale 20):
   time to detect (fault applied until the first honest peer's roster drops the
   victim), time to recover (until the next honest decision after the fault, or after
   its undo for a router restart; for an isolated drone, until it is back in a
   peer's roster), and what the swarm decided.
It prints one JSON document (progress lines on stderr). The image is built first if
it is missing or older than the code, and that time is reported apart.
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
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from launcher import cli
from launcher.results.provenance import code_state, machine
from swarmd import eventlog


def _load_sibling(name: str) -> Any:
    """benchmarks/<name>.py as a module (benchmarks/ is a folder of scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(
        f"geoswarm_bench_{name}", Path(__file__).with_name(f"{name}.py")
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# The local run's memory sampler and the consensus latency, exactly as swarm.py has them.
SWARM = _load_sibling("swarm")
TIME_SCALES = {10: 10.0, 25: 5.0}
RUN_TIMEOUT_S = 1200.0
CGROUP_ROOTS = (Path("/sys/fs/cgroup/memory/docker"), Path("/sys/fs/cgroup/system.slice"))
SAMPLE_PERIOD_S = 0.5
FAULT_SCALE = "20"
# As tests/docker flies it: a restarted router container takes seconds to be back.
FAULT_SCALES = {"router restart": "10"}
GROUPS = [{"name": "big", "drones": [0, 1, 2, 3, 4]}, {"name": "small", "drones": [5, 6]}]
FAULTS: dict[str, dict[str, Any]] = {
    "kill": {"kind": "kill", "drones": [6], "at_step": 1, "at_phase": "commit"},
    "pause": {"kind": "freeze", "drones": [0], "at_step": 1},
    "router restart": {"kind": "restart", "at_step": 1, "duration_s": 0},
    "router down 2 s": {"kind": "restart", "at_step": 1, "at_phase": "measure", "duration_s": 2},
    "isolate": {"kind": "isolate", "drones": [3], "at_step": 1, "duration_s": 4},
    "partition": {"kind": "partition", "groups": GROUPS, "at_step": 1, "duration_s": 60},
    "netem": {"kind": "netem", "drones": list(range(7)), "at_s": 0, "delay_ms": 100,
              "jitter_ms": 20, "loss_pct": 5},
}  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default="10,25", help="comma-separated N")
    parser.add_argument("--waypoints", type=int, default=3, help="steps per mission")
    parser.add_argument("--no-faults", action="store_true", help="skip the fault figures")
    parser.add_argument("--keep", type=Path, metavar="DIR", help="keep missions and results")
    args = parser.parse_args(argv)
    try:
        sizes = [int(n) for n in args.sizes.split(",")]
    except ValueError:
        parser.error(f"--sizes wants comma-separated integers, not {args.sizes!r}")
    if min(sizes) < 4 or args.waypoints < 1:
        parser.error("every size must be at least 4 (d + 1 in 3-D), --waypoints at least 1")
    with contextlib.ExitStack() as stack:
        work = args.keep or Path(stack.enter_context(tempfile.TemporaryDirectory()))
        work.mkdir(parents=True, exist_ok=True)
        image = _image()
        # Every flight runs this very image, even if the code changes meanwhile.
        os.environ["GEOSWARM_IMAGE"] = image["source_tag"]
        document: dict[str, Any] = {"date": SWARM._today(), "machine": machine("eclipse-zenoh")}
        document |= {"code": code_state(), "image": image, "sizes": []}
        for n in sizes:
            document["sizes"].append(compare(n, args.waypoints, work))
            _progress(document["sizes"][-1])
        if not args.no_faults:
            document["faults"] = fault_figures(work)
    json.dump(document, sys.stdout, indent=1)
    print()
    return 0


def _image() -> dict[str, Any]:
    built = subprocess.run([sys.executable, "-m", "launcher.cli", "deploy", "build", "--json"],
                           capture_output=True, text=True, check=True)  # fmt: skip
    report: dict[str, Any] = json.loads(built.stdout)
    return report


def _progress(line: object) -> None:
    print(json.dumps(line), file=sys.stderr, flush=True)


def plan(directory: Path, *, drones: int, dim: int, waypoints: int, faults: int | None) -> Path:
    argv = ["plan", "--out", str(directory), "--drones", str(drones), "--dim", str(dim)]
    argv += ["--waypoints", str(waypoints), "--seed", "1", "--force"]
    argv += [] if faults is None else ["--faults", str(faults)]
    with open("/dev/null", "w") as quiet, contextlib.redirect_stdout(quiet):
        assert cli.main(argv) == 0
    return directory


def fly(mission: Path, *flags: str) -> tuple[dict[str, Any], dict[int, dict[str, int]]]:
    """`swarm run MISSION --json FLAGS`, sampling memory; the summary and the peaks (KiB)."""
    argv = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--json", *flags]
    out = mission.parent / f"{mission.name}.summary.json"
    with out.open("wb") as stdout:
        launcher = subprocess.Popen(argv, stdout=stdout, stderr=subprocess.DEVNULL)
    peaks: dict[int, dict[str, int]] = {}
    done = threading.Event()
    containers = "--containers" in flags
    sampler = threading.Thread(
        target=_sample_containers if containers else SWARM._sample_drones,
        args=(mission, peaks, done),
        daemon=True,
    )
    sampler.start()
    try:
        launcher.wait(timeout=RUN_TIMEOUT_S)
    finally:
        if launcher.poll() is None:
            launcher.terminate()
            launcher.wait()
        done.set()
        sampler.join()
    return json.loads(out.read_text()), peaks


def compare(n: int, waypoints: int, work: Path) -> dict[str, Any]:
    """The same mission, local processes then containers."""
    source = plan(work / f"n{n}", drones=n, dim=3, waypoints=waypoints, faults=None)
    scale = str(TIME_SCALES.get(n, 5.0))
    figures: dict[str, Any] = {"n": n, "dim": 3, "waypoints": waypoints, "time_scale": scale}
    for runner, flags in (("local", ()), ("containers", ("--containers",))):
        summary, peaks = fly(source, "--time-scale", scale, *flags)
        figures[runner] = _run_figures(source, summary, peaks, containers=bool(flags))
    return figures


def _run_figures(
    mission: Path, summary: dict[str, Any], peaks: dict[int, dict[str, int]], *, containers: bool
) -> dict[str, Any]:
    startup = summary["startup_s"] or 0.0
    kinds = ("anon", "usage") if containers else ("rss", "rss_anon")
    return {
        "success": summary["success"],
        "wrong_decisions": summary["wrong_decisions"],
        "honest_finished": summary["honest_finished"],
        "startup_s": round(startup, 2),
        "mission_wall_s": flight_s(mission, summary["drones"]),
        "consensus_ms": _percentiles(SWARM.consensus_latencies(mission, summary)),
        **{f"{k}_mib": SWARM._spread([p.get(k, 0) for p in peaks.values()]) for k in kinds},
    }


def _percentiles(samples_ms: list[float]) -> dict[str, Any]:
    if not samples_ms:
        return {"p50": None, "p95": None, "samples": 0}
    ordered = sorted(samples_ms)
    p95 = ordered[min(len(ordered) - 1, round(0.95 * (len(ordered) - 1)))]
    return {"p50": round(statistics.median(ordered), 1), "p95": round(p95, 1),
            "samples": len(ordered)}  # fmt: skip


def _sample_containers(
    mission: Path, peaks: dict[int, dict[str, int]], done: threading.Event
) -> None:
    """Every SAMPLE_PERIOD_S: each drone container's cgroup memory (KiB) into `peaks`."""
    while not done.wait(SAMPLE_PERIOD_S):
        for entry in _listed(mission):
            if entry.get("drone") is None or "id" not in entry:
                continue  # a router, or the previous (local) run's processes.json
            stats = _cgroup_memory(str(entry["id"]))
            peak = peaks.setdefault(int(entry["drone"]), {})
            for kind, value in stats.items():
                peak[kind] = max(peak.get(kind, 0), value)


def _listed(mission: Path) -> list[dict[str, Any]]:
    with contextlib.suppress(OSError, ValueError):
        return list(json.loads((mission / "results" / "processes.json").read_text()))
    return []


def _cgroup_memory(container_id: str) -> dict[str, int]:
    """anon (rss) and usage of a container's memory cgroup, KiB (cgroup v1 or v2)."""
    for root in CGROUP_ROOTS:
        # processes.json has docker's short ids; the cgroup is named by the full one.
        for folder in [*root.glob(f"{container_id}*"), *root.glob(f"docker-{container_id}*")]:
            with contextlib.suppress(OSError, ValueError):
                stat = dict(
                    line.split() for line in (folder / "memory.stat").read_text().splitlines()
                )
                usage_file = folder / "memory.max_usage_in_bytes"
                if not usage_file.exists():
                    usage_file = folder / "memory.current"
                anon = int(stat.get("total_rss", stat.get("anon", "0")))
                return {"anon": anon // 1024, "usage": int(usage_file.read_text()) // 1024}
    return {}


# ---- the faults ------------------------------------------------------------------------------


def fault_figures(work: Path) -> dict[str, Any]:
    source = plan(work / "faults", drones=7, dim=2, waypoints=3, faults=1)
    results: dict[str, Any] = {}
    clean, _ = fly(_copy(source, work / "fault-none"), "--containers", "--time-scale", FAULT_SCALE)
    results["none"] = _outcome(work / "fault-none", clean)
    for name, fault in FAULTS.items():
        mission = _copy(source, work / f"fault-{name.replace(' ', '-')}")
        schedule = mission / "faults.json"
        schedule.write_text(json.dumps({"faults": [fault]}))
        scale = FAULT_SCALES.get(name, FAULT_SCALE)
        summary, _ = fly(mission, "--containers", "--time-scale", scale,
                         "--faults", str(schedule))  # fmt: skip
        results[name] = {"time_scale": scale, **_outcome(mission, summary)}
        results[name] |= _timings(mission, summary, fault)
        if name == "netem":
            results[name]["slowdown"] = round(
                results[name]["mission_wall_s"] / results["none"]["mission_wall_s"], 2
            )
        _progress({name: results[name]})
    return results


def _copy(source: Path, target: Path) -> Path:
    target.mkdir(parents=True, exist_ok=True)
    for name in ("manifest.json", "truth.json"):
        (target / name).write_bytes((source / name).read_bytes())
    (target / "clues").mkdir(exist_ok=True)
    for clue in (source / "clues").iterdir():
        (target / "clues" / clue.name).write_bytes(clue.read_bytes())
    return target


def flight_s(mission: Path, drones: int) -> float | None:
    """Wall seconds from the last drone's `start` to the last drone's `exit` (the
    mission itself: neither the launch nor the teardown of either runner)."""
    starts, exits = [], []
    for drone in range(drones):
        for entry in eventlog.read_log(mission / "results" / "logs" / f"drone-{drone}.jsonl"):
            if isinstance(entry.record, eventlog.Start):
                starts.append(entry.t_wall_s)
            elif isinstance(entry.record, eventlog.Exit):
                exits.append(entry.t_wall_s)
    return round(max(exits) - max(starts), 1) if starts and exits else None


def _outcome(mission: Path, summary: dict[str, Any]) -> dict[str, Any]:
    decided = [sum(d is not None for d in step["decisions"].values()) for step in summary["steps"]]
    return {
        "outcome": summary["outcome"],
        "wrong_decisions": summary["wrong_decisions"],
        "honest_finished": f"{summary['honest_finished']}/{summary['honest_total']}",
        "lost": summary["lost"],
        "aborted_at_steps": summary["aborted_at_steps"],
        "decided_per_step": decided,
        "mission_wall_s": flight_s(mission, summary["drones"]),
        "fault": (summary.get("faults") or [{}])[0].get("detail"),
    }


def _timings(mission: Path, summary: dict[str, Any], fault: dict[str, Any]) -> dict[str, Any]:
    record = summary["faults"][0]
    applied, undone = record["applied_wall_s"], record["undone_wall_s"]
    logs = {
        d: list(eventlog.read_log(mission / "results" / "logs" / f"drone-{d}.jsonl"))
        for d in range(7)
    }
    victims = fault.get("drones", []) if fault["kind"] != "netem" else []
    watchers = [d for d in range(7) if d not in victims]
    if fault["kind"] == "partition":
        watchers, victims = [0], [5]  # the big side's view of the small one
    detect = _first(logs, watchers, applied, lambda r: isinstance(r, eventlog.Membership)
                    and any(v not in r.alive for v in victims)) if victims else None  # fmt: skip
    # Recovered: the first honest decision of the step the fault hit (or a later one),
    # counted from the fault (from its undo for a restart: the router must be back).
    hit = record["applied_step"] or 0
    after = undone if fault["kind"] == "restart" else applied
    recover = _first(logs, watchers, after, lambda r: isinstance(r, eventlog.Decided)
                     and r.step >= hit)  # fmt: skip
    timings = {"detect_s": detect, "recover_s": None if fault["kind"] == "netem" else recover}
    if fault["kind"] == "isolate" and undone is not None:
        timings["rejoined_s"] = _first(logs, watchers, undone, lambda r: isinstance(
            r, eventlog.Membership) and victims[0] in r.alive)  # fmt: skip
    return timings


def _first(logs: dict[int, list[Any]], drones: list[int], since: float, match: Any) -> float | None:
    """Seconds from `since` to the first log entry of `drones` that `match`es."""
    times = [e.t_wall_s for d in drones for e in logs[d] if e.t_wall_s >= since and match(e.record)]
    return round(min(times) - since, 2) if times else None


if __name__ == "__main__":
    sys.exit(main())
