"""benchmarks/compare.py on a real revision: the same benchmark on two trees, paired.

Compares HEAD with the working tree on the smallest liveness sweep (one mission per
cell, the partition model: no loss draws), so both sides must agree cell by cell, and
the temporary worktree must be gone afterwards. No timed assertions.
"""

from __future__ import annotations

import contextlib
import io
import json
import runpy
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
SCRIPT = ROOT / "benchmarks" / "compare.py"


def git(*args: str) -> str:
    done = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True)
    return done.stdout.strip()


def worktrees() -> list[str]:
    listed = git("worktree", "list", "--porcelain").splitlines()
    return [line for line in listed if line.startswith("worktree ")]


def test_head_and_the_working_tree_side_by_side() -> None:
    before = worktrees()
    sweep = ["benchmarks/sim.py", "--liveness-only", "--quick", "--models", "partition"]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        main = runpy.run_path(str(SCRIPT))["main"]
        assert main(["--before", "HEAD", "--", *sweep]) == 0
    document = json.loads(out.getvalue())
    head = git("rev-parse", "HEAD")
    assert document["before"]["revisions"] == [head]
    assert document["after"]["revisions"][0].startswith(head)
    rows = document["side_by_side"]
    assert {r["level"] for r in rows} == {"none", "budget"} and len(rows) == 3
    for row in rows:
        assert row["loss_model"] == "partition 3 s" and row["before"]["missions"] == 1
    assert worktrees() == before  # the temporary worktree is removed
