"""Real packet loss over Zenoh's UDP transport: what the swarm's recovery does with it.

    python benchmarks/udp_loss.py [--losses 0,2,5,10] [--repeats 1] [--tcp-at 10] [--keep DIR]

The mission of tests/docker/test_udp_loss.py (7 drones, d = 2, 5 waypoints, f = 1,
T = 5, --time-scale 20) flown in containers over udp/ links (`--transport udp
--no-tls`) with netem loss on every drone's outgoing packets from step 0 on (kernel
netem, or its NFQUEUE stand-in: the fault's `detail` says which), once per loss and
repeat; and, for contrast, over tcp/ at the `--tcp-at` loss, where TCP retransmits
and the protocol's recovery has nothing to do. For each run: the outcome, wrong
decisions, the mission's wall time (last drone's start to last exit), the attempts
each step took (the most any honest drone made), and the honest drones' recovery
counts (asks sent, answers sent, copies relayed, commitments vouched for), and the
packets the netem stand-in dropped of those it saw (kernel netem does not say).
It prints one JSON document (progress lines on stderr).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import os
import re
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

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


CONTAINERS = _load_sibling("containers")  # its image, plan, fly and outcome helpers
DRONES = 7
SCALE = "20"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--losses", default="0,2,5,10", help="comma-separated loss, percent")
    parser.add_argument("--repeats", type=int, default=1, help="runs per loss")
    parser.add_argument("--tcp-at", type=float, help="also fly tcp/ at this loss (percent)")
    parser.add_argument("--keep", type=Path, metavar="DIR", help="keep missions and results")
    args = parser.parse_args(argv)
    try:
        losses = [float(x) for x in args.losses.split(",")]
    except ValueError:
        parser.error(f"--losses wants comma-separated numbers, not {args.losses!r}")
    if not all(0 <= x < 100 for x in losses) or args.repeats < 1:
        parser.error("every loss must be in [0, 100), --repeats at least 1")
    if args.tcp_at is not None and not 0 <= args.tcp_at < 100:
        parser.error("--tcp-at must be in [0, 100)")
    with contextlib.ExitStack() as stack:
        work = args.keep or Path(stack.enter_context(tempfile.TemporaryDirectory()))
        work.mkdir(parents=True, exist_ok=True)
        document = figures(work, losses, args.repeats, args.tcp_at)
    json.dump(document, sys.stdout, indent=1)
    print()
    return 0


def figures(work: Path, losses: list[float], repeats: int, tcp_at: float | None) -> dict[str, Any]:
    image = CONTAINERS._image()
    # Every flight runs this very image, even if the code changes meanwhile.
    os.environ["GEOSWARM_IMAGE"] = image["source_tag"]
    source = CONTAINERS.plan(work / "source", drones=DRONES, dim=2, waypoints=5, faults=1)
    document: dict[str, Any] = {"date": CONTAINERS.SWARM._today(), "image": image}
    document |= {"machine": machine("eclipse-zenoh"), "code": code_state(), "runs": []}
    flights = [("udp", loss, i) for loss in losses for i in range(repeats)]
    flights += [] if tcp_at is None else [("tcp", tcp_at, i) for i in range(repeats)]
    for transport, loss, i in flights:
        record = fly(source, work / f"{transport}-{loss:g}-{i}", transport, loss)
        CONTAINERS._progress(record)
        document["runs"].append(record)
    return document


def fly(source: Path, target: Path, transport: str, loss_pct: float) -> dict[str, Any]:
    mission = CONTAINERS._copy(source, target)
    flags = ["--containers", "--no-tls", "--transport", transport, "--time-scale", SCALE]
    if loss_pct > 0:
        schedule = mission / "faults.json"
        fault = {"kind": "netem", "drones": list(range(DRONES)), "at_step": 0}
        schedule.write_text(json.dumps({"faults": [fault | {"loss_pct": loss_pct}]}))
        flags += ["--faults", str(schedule)]
    summary, _ = CONTAINERS.fly(mission, *flags)
    return {
        "transport": transport,
        "loss_pct": loss_pct,
        "success": summary["success"],
        **CONTAINERS._outcome(mission, summary),
        "attempts_per_step": attempts(mission),
        "packets_dropped": dropped(summary),
        "recovery": summary["recovery"],
    }


def dropped(summary: dict[str, Any]) -> list[int] | None:
    """[dropped, seen] outgoing packets, as the netem stand-in counted them (None: kernel
    netem, or no loss)."""
    detail = (summary.get("faults") or [{}])[0].get("detail") or ""
    found = re.search(r"dropped (\d+) of (\d+) packets", detail)
    return None if found is None else [int(found[1]), int(found[2])]


def attempts(mission: Path) -> list[int]:
    """Per step, the most attempts any honest drone made (1: decided at the first)."""
    most: dict[int, int] = {}
    for drone in range(DRONES):
        path = mission / "results" / "logs" / f"drone-{drone}.jsonl"
        for line in path.read_text().splitlines() if path.exists() else []:
            with contextlib.suppress(ValueError):
                entry = json.loads(line)
                if entry.get("event") == "phase":
                    step, attempt = int(entry["step"]), int(entry["attempt"])
                    most[step] = max(most.get(step, 0), attempt + 1)
    return [most[s] for s in sorted(most)]


if __name__ == "__main__":
    sys.exit(main())
