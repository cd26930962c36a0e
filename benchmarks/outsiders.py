"""Outsiders against a real swarm: the issue's targets, measured in one run.

    python benchmarks/outsiders.py [--drones 7] [--waypoints 3] [--rate 20000]
                                   [--time-scale 20] [--no-tls] [--keep DIR]

It plans one mission (2-D, f = 1) and flies it with `swarm run` three times:
  1. undisturbed: the baseline wall time and each drone's peak RSS (VmHWM);
  2. under a flood of `--rate` messages per second for the whole mission (one
     `swarm-adversary outsider flood` on the protocol, liveliness and RF keys), and
     the rate the flood really achieved, from its own stats;
  3. under `--tls` with every outsider mode at once: each must be refused at connect.
and prints one JSON document: each run's figures, the targets (0 wrong decisions, the
mission completes, wall time within 1.2x and peak RSS within 1.5x of the undisturbed
run under the flood, every outsider refused under TLS) each with `met`, and the load
average before and after: on a shared 2-core machine it says how much the figures
can be trusted. The ratios are null unless both missions completed. Nothing here is
a test: it reports, it does not assert.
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
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from launcher import cli
from launcher.results.provenance import code_state, machine

MODES = ("sniff", "replay", "forge", "garbage", "flood", "impersonate", "rf")
WALL_RATIO_MAX = 1.2
RSS_RATIO_MAX = 1.5
SAMPLE_PERIOD_S = 0.25
RUN_TIMEOUT_S = 900.0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    with contextlib.ExitStack() as stack:
        if args.keep is None:
            work = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="geoswarm-out-")))
        else:
            work = args.keep
            work.mkdir(parents=True, exist_ok=True)
        mission = work / "mission"
        plan = ["plan", "--out", str(mission), "--drones", str(args.drones), "--dim", "2"]
        plan += ["--waypoints", str(args.waypoints), "--faults", "1", "--seed", "3", "--force"]
        with contextlib.redirect_stdout(sys.stderr):  # stdout is for the JSON alone
            planned = cli.main(plan)
        if planned != 0:
            print("outsiders benchmark: the plan failed", file=sys.stderr)
            return 1
        load_before = os.getloadavg()
        runs = {"undisturbed": fly(mission, args.time_scale, [], work)}
        flood = [{"mode": "flood", "rate_hz": args.rate, "name": "flood"}]
        runs["flood"] = fly(mission, args.time_scale, flood, work)
        if not args.no_tls:
            everyone = [{"mode": m} for m in MODES]
            runs["tls"] = fly(mission, args.time_scale, everyone, work, "--tls")
        document = {
            "machine": machine("eclipse-zenoh"),
            "code": code_state(),
            "config": vars(args) | {"keep": str(args.keep) if args.keep else None},
            "load_average": {"before": load_before, "after": os.getloadavg()},
            "runs": runs,
            "targets": targets(runs),
        }
    json.dump(document, sys.stdout, indent=1)
    print()
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--drones", type=int, default=7)
    parser.add_argument("--waypoints", type=int, default=3)
    parser.add_argument("--rate", type=float, default=20000.0, help="flood, messages/s")
    parser.add_argument("--time-scale", type=float, default=20.0)
    parser.add_argument("--no-tls", action="store_true", help="skip the TLS run")
    parser.add_argument("--keep", type=Path, help="keep the mission and its logs here")
    return parser


def fly(
    mission: Path, scale: float, outsiders: list[dict[str, Any]], work: Path, *flags: str
) -> dict[str, Any]:
    """One `swarm run` (with `outsiders` and `flags`) as a subprocess, drones' RSS sampled."""
    schedule = work / "outsiders.json"
    schedule.write_text(json.dumps({"outsiders": outsiders}))
    argv = [sys.executable, "-m", "launcher.cli", "run", str(mission), "--json"]
    argv += ["--time-scale", repr(scale), *flags]
    if outsiders:
        argv += ["--outsiders", str(schedule)]
    summary_out = work / "summary.out"
    summary_path = mission / "results" / "summary.json"
    summary_path.unlink(missing_ok=True)  # the last run's must not pass for this one's
    with summary_out.open("wb") as out:
        launcher = subprocess.Popen(argv, stdout=out, stderr=subprocess.DEVNULL)
    peaks: dict[int, int] = {}
    done = threading.Event()
    sampler = threading.Thread(target=_sample, args=(mission, peaks, done), daemon=True)
    sampler.start()
    try:
        code = launcher.wait(timeout=RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        launcher.terminate()
        code = launcher.wait()
    finally:
        done.set()
        sampler.join()
    try:
        summary = json.loads(summary_path.read_text())
    except (OSError, ValueError):
        summary = {"success": False, "outcome": f"no summary (exit {code})"}
        summary |= {"wrong_decisions": None, "honest_finished": 0, "rejections": {}}
        summary |= {"wall_time_s": 0.0, "mission_time_s": 0.0}
    rss = sorted(kib / 1024 for kib in peaks.values())
    return {
        "exit_code": code,
        "success": summary["success"],
        "outcome": summary["outcome"],
        "wrong_decisions": summary["wrong_decisions"],
        "honest_finished": summary["honest_finished"],
        "wall_s": round(summary["wall_time_s"], 2),
        "mission_s": round(summary["mission_time_s"], 1),
        "drone_peak_rss_mib": {
            "median": round(statistics.median(rss), 1) if rss else None,
            "max": round(rss[-1], 1) if rss else None,
            "processes_sampled": len(rss),
        },
        "rejections": summary["rejections"],
        "refused_from_outsiders": summary.get("outsiders"),
        "outsiders": [_brief(o["stats"]) for o in summary.get("outsider_attacks", [])],
    }


def _brief(stats: dict[str, Any] | None) -> dict[str, Any] | None:
    if stats is None:
        return None
    keep = ("name", "connected", "refused", "target_hz", "achieved_hz", "sent", "active_s")
    return {k: stats.get(k) for k in keep}


def _sample(mission: Path, peaks: dict[int, int], done: threading.Event) -> None:
    """Each drone's VmHWM (KiB, a peak the kernel keeps) until `done`."""
    os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
    while not done.wait(SAMPLE_PERIOD_S):
        try:
            processes = json.loads((mission / "results" / "processes.json").read_text())
        except (OSError, ValueError):
            continue  # not written yet, or the previous run's being replaced
        for proc in processes:
            if proc["role"] in ("drone", "zombie"):
                with contextlib.suppress(OSError, ValueError, IndexError, StopIteration):
                    status = Path(f"/proc/{proc['pid']}/status").read_text()
                    line = next(x for x in status.splitlines() if x.startswith("VmHWM:"))
                    peaks[proc["pid"]] = max(peaks.get(proc["pid"], 0), int(line.split()[1]))


def targets(runs: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Each of the issue's targets: the figure and whether it was met."""
    base, flood = runs["undisturbed"], runs["flood"]
    # A ratio means something only when both missions completed: an aborted mission
    # can end as soon as an undisturbed one, having done nothing.
    both = base["success"] and flood["success"]
    wall = flood["wall_s"] / base["wall_s"] if base["wall_s"] and both else None
    base_rss, flood_rss = base["drone_peak_rss_mib"]["max"], flood["drone_peak_rss_mib"]["max"]
    rss = flood_rss / base_rss if base_rss and flood_rss and both else None
    (flooder,) = flood["outsiders"] or [None]
    out: dict[str, dict[str, Any]] = {
        "flood_rate_achieved_hz": {
            "value": None if flooder is None else flooder["achieved_hz"],
            "met": flooder is not None and flooder["achieved_hz"] >= 2e4,
        },
        "zero_wrong_decisions": {
            "value": [r["wrong_decisions"] for r in runs.values()],
            "met": all(r["wrong_decisions"] == 0 for r in runs.values()),
        },
        "mission_completes": {
            "value": [r["outcome"] for r in runs.values()],
            "met": all(r["success"] for r in runs.values()),
        },
        "flood_wall_ratio": {
            "value": _r(wall),
            "met": wall is not None and wall <= WALL_RATIO_MAX,
        },
        "flood_rss_ratio": {"value": _r(rss), "met": rss is not None and rss <= RSS_RATIO_MAX},
    }
    if "tls" in runs:
        refused = [o is not None and not o["connected"] for o in runs["tls"]["outsiders"]]
        out["tls_refused_at_connect"] = {"value": refused, "met": bool(refused) and all(refused)}
    return out


def _r(value: float | None) -> float | None:
    return None if value is None else round(value, 3)


if __name__ == "__main__":
    sys.exit(main())
