"""One benchmark on the code of two revisions, in one run, side by side, as JSON.

    python benchmarks/compare.py --before REV [--after REV] [--rounds K] -- SCRIPT [ARGS...]

e.g. the loss sweep before and after recovery, or the real swarm's cost at N = 50:

    python benchmarks/compare.py --before ddae856 -- benchmarks/sim.py --liveness-only
    python benchmarks/compare.py --before ddae856 --rounds 2 -- \\
        benchmarks/swarm.py --sizes 50 --waypoints 8 --no-fanin

Each revision is checked out into a temporary git worktree (the working tree as it is
stands for `--after` by default), with the solver's C kernels built there. The
benchmark script is always this checkout's, so both revisions are measured by the
same code; only the measured packages (swarmd, launcher, adversary) come from the
revision: the script runs in the revision's tree with it first on PYTHONPATH, and every
process the script starts inherits both.
The runs alternate (before, after, before, ...), so a drift in the machine's load
falls on both. Prints {"before": ..., "after": ..., "side_by_side": ...}, where
`side_by_side` pairs the headline figures of the documents it knows (the liveness
sweep of benchmarks/sim.py, the swarms of benchmarks/swarm.py).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import sysconfig
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

Json = dict[str, Any]
ROOT = Path(__file__).resolve().parents[1]


class CompareError(Exception):
    """A revision that cannot be checked out or built, or a benchmark that failed."""


def _git(*args: str) -> str:
    done = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise CompareError(f"git {' '.join(args)}: {done.stderr.strip() or done.returncode}")
    return done.stdout.strip()


@contextlib.contextmanager
def checkout(revision: str | None) -> Iterator[Path]:
    """The source tree of `revision`, in a temporary worktree; None: this one."""
    if revision is None:
        yield ROOT
        return
    commit = _git("rev-parse", "--verify", f"{revision}^{{commit}}")
    with tempfile.TemporaryDirectory(prefix="geoswarm-compare-") as tmp:
        tree = Path(tmp) / "tree"
        _git("worktree", "add", "--detach", str(tree), commit)
        try:
            _build_kernels(tree, commit)
            yield tree
        finally:
            _git("worktree", "remove", "--force", str(tree))


def revision_of(tree: Path) -> str:
    """The commit checked out in `tree`, and whether the measured packages differ from it
    (this checkout's working tree may change between runs)."""
    commit = _git("-C", str(tree), "rev-parse", "HEAD")
    packages = ("swarmd", "launcher", "adversary")
    dirty = _git("-C", str(tree), "status", "--porcelain", "--", *packages)
    return commit + (" (uncommitted changes)" if dirty else "")


def _build_kernels(tree: Path, commit: str) -> None:
    """The solver's C kernels, compiled in `tree` as setup.py would (the numpy fallback
    must not be what gets measured). Compiled directly: an old revision's pyproject may
    not suit the setuptools installed now."""
    source = tree / "swarmd" / "core" / "_kernels.c"
    if not source.exists():
        return  # a revision from before the kernels
    target = source.with_name("_kernels" + (sysconfig.get_config_var("EXT_SUFFIX") or ".so"))
    include = sysconfig.get_paths()["include"]
    argv = ["cc", "-O2", "-std=c11", "-shared", "-fPIC", f"-I{include}", str(source)]
    built = subprocess.run([*argv, "-o", str(target)], capture_output=True, text=True, check=False)
    if built.returncode != 0:
        raise CompareError(f"building the kernels at {commit[:12]}: {built.stderr[-500:]}")


def run_once(tree: Path, script: Path, args: Sequence[str]) -> Json:
    """The benchmark's JSON document, with `tree`'s packages first on PYTHONPATH."""
    inherited = os.environ.get("PYTHONPATH", "")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(tree), inherited]))}
    revision, started = revision_of(tree), time.perf_counter()
    # In the tree: a process it starts with `python -m` puts its working directory first
    # on sys.path, ahead of PYTHONPATH, and must import the tree's packages, not ours.
    argv = [sys.executable, str(script), *args]
    done = subprocess.run(argv, cwd=tree, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise CompareError(f"{script.name} on {tree}: exit {done.returncode}: {done.stderr[-800:]}")
    document: Json = json.loads(done.stdout)
    document["compare_wall_s"] = round(time.perf_counter() - started, 1)
    document["compare_revision"] = revision
    return document


def side_by_side(before: list[Json], after: list[Json]) -> list[Json]:
    """Headline figures of both revisions, cell by cell (documents we know), else []."""
    if all("liveness_vs_loss" in d for d in before + after):
        return _liveness(before[0], after[0])  # seeded and on a virtual clock: one run says it
    if all("runs" in d for d in before + after):
        return _swarms(before, after)
    return []


def _liveness(before: Json, after: Json) -> list[Json]:
    def cells(doc: Json) -> dict[tuple[Any, ...], Json]:
        return {
            (c["level"], c["strategy"], c["loss"], c["loss_model"]): c
            for c in doc["liveness_vs_loss"]
        }

    old, new = cells(before), cells(after)
    rows = []
    for key in sorted(set(old) | set(new), key=str):
        level, strategy, loss, model = key
        row: Json = {"level": level, "strategy": strategy, "loss": loss, "loss_model": model}
        for name, table in (("before", old), ("after", new)):
            cell = table.get(key)
            row[name] = None if cell is None else {**cell["counts"], "missions": cell["missions"]}
        rows.append(row)
    return rows


def _swarms(before: list[Json], after: list[Json]) -> list[Json]:
    sizes = sorted({r["n"] for d in before + after for r in d["runs"]})
    rows = []
    for n in sizes:
        row: Json = {"n": n}
        for name, docs in (("before", before), ("after", after)):
            runs = [r for d in docs for r in d["runs"] if r["n"] == n]
            messages = [r.get("messages") or {} for r in runs]
            row[name] = {
                "success": [r["success"] for r in runs],
                "consensus_p50_ms": _median(r["consensus_ms"]["p50"] for r in runs),
                "consensus_p95_ms": _median(r["consensus_ms"]["p95"] for r in runs),
                "messages_per_step": _median(m.get("per_step") for m in messages),
                "bytes_per_step": _median(m.get("bytes_per_step") for m in messages),
            }
        for figure in ("consensus_p50_ms", "consensus_p95_ms", "messages_per_step"):
            old, new = row["before"][figure], row["after"][figure]
            if old and new is not None:
                row[f"{figure}_change"] = round(new / old - 1, 3)
        rows.append(row)
    return rows


def _revisions(docs: list[Json]) -> list[str]:
    return sorted({d["compare_revision"] for d in docs})


def _median(values: Any) -> float | None:
    present = [v for v in values if v is not None]
    return round(statistics.median(present), 1) if present else None


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--before", required=True, metavar="REV", help="the revision to compare")
    parser.add_argument("--after", metavar="REV", help="default: this working tree as it is")
    parser.add_argument("--rounds", type=int, default=1, help="runs of each, alternating")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="-- SCRIPT [ARGS...]")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("give the benchmark after --, e.g. -- benchmarks/sim.py --liveness-only")
    script = Path(command[0]).resolve()
    if not script.is_file():
        parser.error(f"{command[0]}: no such benchmark script")
    if args.rounds < 1:
        parser.error(f"--rounds must be at least 1, not {args.rounds}")
    for flag, revision in (("--before", args.before), ("--after", args.after)):
        try:
            if revision is not None:
                _git("rev-parse", "--verify", f"{revision}^{{commit}}")
        except CompareError:
            parser.error(f"{flag} {revision}: not a revision of this repository")
    try:
        with checkout(args.before) as old_tree, checkout(args.after) as new_tree:
            runs: dict[str, list[Json]] = {"before": [], "after": []}
            for _ in range(args.rounds):
                runs["before"].append(run_once(old_tree, script, command[1:]))
                runs["after"].append(run_once(new_tree, script, command[1:]))
    except CompareError as err:
        print(f"compare: {err}", file=sys.stderr)
        return 1
    document = {
        "benchmark": "compare",
        "command": command,
        **{side: {"revisions": _revisions(docs), "runs": docs} for side, docs in runs.items()},
        "side_by_side": side_by_side(runs["before"], runs["after"]),
    }
    json.dump(document, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
