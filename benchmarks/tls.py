"""The price of mutual TLS and the router's ACL: consensus latency and start-up.

    python benchmarks/tls.py [--sizes 10,50] [--waypoints 3] [--repeats 1]

For every N (d = 3, no zombies) it plans one mission, issues its PKI (`swarm deploy
certs`, so that issuing is not counted as start-up), and flies it with `swarm run`
over plain TCP and with `swarm run --tls`, alternating (plain first, then TLS, then
plain again with `--repeats 2`...), at the time scale benchmarks/swarm.py uses for N.
Each flight is measured by benchmarks/swarm.py's own `fly`: the step-consensus latency
(last honest `revealed` to last honest `decided`, per step), the launcher's start-up
(invocation until every drone has logged `start`) and the drones' peak RSS. The load
average is read before and after each flight: on a shared machine it moves the
figures as much as TLS does. Prints one JSON document on stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from launcher import cli
from launcher.results.provenance import code_state, machine


def _load_sibling(name: str) -> Any:
    """benchmarks/<name>.py as a module (benchmarks/ is a folder of scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(
        f"geoswarm_bench_{name}", Path(__file__).with_name(f"{name}.py")
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# benchmarks/swarm.py's `fly` (consensus latency, start-up, RSS) and its time scales.
swarm_bench = _load_sibling("swarm")

MODES = {"tcp": (), "tls": ("--tls",)}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default="10,50", help="comma-separated N")
    parser.add_argument("--waypoints", type=int, default=3, help="steps per mission")
    parser.add_argument("--repeats", type=int, default=1, help="flights per mode and N")
    args = parser.parse_args(argv)
    try:
        sizes = [int(n) for n in args.sizes.split(",")]
    except ValueError:
        parser.error(f"--sizes wants comma-separated integers, not {args.sizes!r}")
    if min(sizes) < 4 or args.waypoints < 1 or args.repeats < 1:
        parser.error("every size must be at least 4, --waypoints and --repeats at least 1")
    runs = []
    with tempfile.TemporaryDirectory(prefix="geoswarm-tls-") as work:
        for n in sizes:
            mission = _plan(Path(work) / f"n{n}", n, args.waypoints)
            for repeat in range(args.repeats):
                for mode, flags in MODES.items():
                    runs.append(_flight(mission, n, mode, flags, repeat))
                    print(json.dumps(runs[-1]), file=sys.stderr)  # progress
    document = {
        "date": swarm_bench._today(),
        "machine": machine("eclipse-zenoh"),
        "code": code_state(),
        "runs": runs,
        "comparison": _compare(runs),
    }
    json.dump(document, sys.stdout, indent=1)
    print()
    return 0


def _plan(mission: Path, n: int, waypoints: int) -> Path:
    plan = ["plan", "--out", str(mission), "--drones", str(n), "--dim", "3"]
    plan += ["--waypoints", str(waypoints), "--seed", "1"]
    with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet):
        assert cli.main(plan) == 0
        assert cli.main(["deploy", "certs", str(mission)]) == 0
    return mission


def _flight(mission: Path, n: int, mode: str, flags: Sequence[str], repeat: int) -> dict[str, Any]:
    scale = swarm_bench.TIME_SCALES.get(n, 2.0)
    before = os.getloadavg()
    figures = swarm_bench.fly(mission, scale, flags)
    after = os.getloadavg()
    return {
        "n": n,
        "mode": mode,
        "repeat": repeat,
        "time_scale": scale,
        "loadavg_1m_before": round(before[0], 2),
        "loadavg_1m_after": round(after[0], 2),
        **figures,
    }


def _compare(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per N: TLS over TCP for the consensus p50/p95 and the start-up (medians of the
    repeats' figures)."""
    out = []
    for n in sorted({r["n"] for r in runs}):
        row: dict[str, Any] = {"n": n}
        picks: list[tuple[str, Callable[[dict[str, Any]], float]]] = [
            ("consensus_p50_ms", lambda r: float(r["consensus_ms"]["p50"] or 0.0)),
            ("consensus_p95_ms", lambda r: float(r["consensus_ms"]["p95"] or 0.0)),
            ("startup_s", lambda r: float(r["startup_s"])),
        ]
        for name, pick in picks:
            for mode in MODES:
                values = sorted(pick(r) for r in runs if r["n"] == n and r["mode"] == mode)
                row[f"{mode}_{name}"] = values[len(values) // 2] if values else None
            tcp, tls = row[f"tcp_{name}"], row[f"tls_{name}"]
            row[f"ratio_{name}"] = round(tls / tcp, 2) if tcp and tls else None
        out.append(row)
    return out


if __name__ == "__main__":
    sys.exit(main())
