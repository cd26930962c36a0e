"""Run one fuzz target (or all) for a bounded time and print its figures as JSON.

    python -m fuzz.run --target codec --runs 1000000
    python -m fuzz.run --target all --seconds 60

Each target runs in a child process (libFuzzer owns its process and ends it), whose
imports of `swarmd`, `launcher` and `adversary` are instrumented by atheris, seeded
with its harness's real valid inputs. The parent reads libFuzzer's log and prints one
JSON object per target: executions, coverage (`edges`: libFuzzer's `cov:`, the
instrumented branches reached; `features`: its `ft:`), corpus size, time, peak RSS,
and the findings (crash, timeout or out-of-memory, each with its input and, for a
crash, the exception). Exit code: 0 if no target found anything, 1 if one did, 2 for
bad usage. The work directory (seeds, corpus, log, artifacts) is removed unless it
was given or holds a finding.
"""

from __future__ import annotations

import argparse
import importlib
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from fuzz.targets import EXTRA, MODULES, TARGETS

INSTRUMENTED = ["swarmd", "launcher", "adversary"]
ROOT = Path(__file__).resolve().parent.parent  # where `python -m fuzz.run` finds fuzz/
MAX_LEN = 9000  # past codec.MAX_ENVELOPE_BYTES (8704), so the size cap is reached too
TIMEOUT_S = 10  # one input taking longer is a finding
RSS_LIMIT_MB = 2048
ARTIFACT_KINDS = ("crash", "timeout", "oom", "leak", "slow-unit")
_STATUS = re.compile(r"^#(\d+)\s+(\w+)\s+cov: (\d+) ft: (\d+) corp: (\d+)/")
_STAT = re.compile(r"^stat::(\w+):\s+(\d+)")


@dataclass
class Finding:
    kind: str  # crash, timeout, oom, ...
    artifact: str  # the input, as libFuzzer wrote it
    input_hex: str  # its first 1024 bytes
    exception: str = ""  # a crash's exception line
    traceback: str = ""


@dataclass
class Result:
    target: str
    executions: int = 0
    edges: int = 0
    features: int = 0
    corpus: int = 0
    seconds: float = 0.0
    exec_per_s: int = 0
    peak_rss_mb: int = 0
    returncode: int = 0
    findings: list[Finding] = field(default_factory=list)
    workdir: str = ""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def run(
    target: str,
    *,
    runs: int | None = None,
    seconds: int | None = None,
    workdir: Path | None = None,
    python: str = sys.executable,
) -> Result:
    """Fuzz `target` until `runs` executions or `seconds` have passed (the first)."""
    keep = workdir is not None
    work = Path(workdir or tempfile.mkdtemp(prefix=f"geoswarm-fuzz-{target}-"))
    work.mkdir(parents=True, exist_ok=True)
    flags = [f"-max_len={MAX_LEN}", f"-timeout={TIMEOUT_S}", f"-rss_limit_mb={RSS_LIMIT_MB}"]
    flags += ["-print_final_stats=1", f"-artifact_prefix={work}/"]
    if runs is not None:
        flags.append(f"-runs={runs}")
    if seconds is not None:
        flags.append(f"-max_total_time={seconds}")
    log = work / "log.txt"
    started = time.monotonic()
    with log.open("wb") as out:
        child = [python, "-m", "fuzz.run", "--child", target, "--workdir", str(work), "--", *flags]
        code = subprocess.run(
            child, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT, check=False
        ).returncode
    result = parse_log(target, log.read_text(encoding="utf-8", errors="replace"), work)
    result.seconds, result.returncode = round(time.monotonic() - started, 1), code
    if code != 0 and not result.findings:
        tail = log.read_text(encoding="utf-8", errors="replace")[-2000:]
        result.findings.append(Finding("harness-error", str(log), "", f"exit {code}", tail))
    if result.findings or keep:
        result.workdir = str(work)
    else:
        shutil.rmtree(work, ignore_errors=True)
    return result


def parse_log(target: str, text: str, work: Path) -> Result:
    """The figures and findings in a libFuzzer log (the last status line wins)."""
    result = Result(target)
    for line in text.splitlines():
        status = _STATUS.match(line)
        if status:
            result.executions = int(status[1])
            result.edges, result.features = int(status[3]), int(status[4])
            result.corpus = int(status[5])
        stat = _STAT.match(line)
        if stat and stat[1] == "number_of_executed_units":
            result.executions = int(stat[2])
        elif stat and stat[1] == "average_exec_per_sec":
            result.exec_per_s = int(stat[2])
        elif stat and stat[1] == "peak_rss_mb":
            result.peak_rss_mb = int(stat[2])
    result.findings = _findings(text, work)
    return result


def _findings(text: str, work: Path) -> list[Finding]:
    found: list[Finding] = []
    trace = _python_traceback(text)
    for path in sorted(work.iterdir()):
        kind = next((k for k in ARTIFACT_KINDS if path.name.startswith(f"{k}-")), None)
        if kind is None:
            continue
        data = path.read_bytes()
        # atheris prints the exception's line first, then its traceback.
        exception = trace.strip().splitlines()[0] if kind == "crash" and trace else ""
        found.append(Finding(kind, str(path), data[:1024].hex(), exception, trace))
    if trace and not any(f.kind == "crash" for f in found):
        # The child can die (SIGALRM, under load) before libFuzzer writes the input out:
        # the exception is still a finding, and the corpus holds its parents.
        found.append(Finding("crash", "", "", trace.strip().splitlines()[0], trace))
    return found


def _python_traceback(text: str) -> str:
    start = text.find("=== Uncaught Python exception: ===")
    if start < 0:
        return ""
    body = text[start:].split("\n", 1)[-1]
    end = body.find("==")  # libFuzzer's "==pid== ERROR" line follows the traceback
    return body[:end] if end >= 0 else body


# ---- the child: one libFuzzer run --------------------------------------------------------


def child(target: str, work: Path, flags: Sequence[str]) -> None:
    """Build `target`'s harness with instrumented imports, write its seeds, fuzz."""
    import atheris

    with atheris.instrument_imports(include=INSTRUMENTED):
        module = importlib.import_module(MODULES[target])
    harness = module.build(work, target)
    seeds, corpus = work / "seeds", work / "corpus"
    seeds.mkdir(exist_ok=True)
    corpus.mkdir(exist_ok=True)
    for i, seed in enumerate(harness.seeds):
        (seeds / f"seed-{i:03d}").write_bytes(seed)

    def test_one_input(data: bytes) -> None:
        harness.one_input(data)

    atheris.Setup([sys.argv[0], *flags, str(corpus), str(seeds)], test_one_input)
    atheris.Fuzz()


# ---- the command line ----------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m fuzz.run", description=__doc__.split("\n")[0])
    parser.add_argument("--target", help=f"one of {', '.join(TARGETS)}, or all")
    parser.add_argument("--runs", type=int, help="stop after this many executions")
    parser.add_argument("--seconds", type=int, help="stop after this many seconds")
    parser.add_argument("--workdir", type=Path, help="keep seeds, corpus and log here")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("flags", nargs="*", help=argparse.SUPPRESS)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.child:
        child(args.child, args.workdir, args.flags)
        return 0  # not reached: libFuzzer exits
    names = list(TARGETS) if args.target == "all" else [args.target]
    problem = _usage_problem(names, args.runs, args.seconds)
    if problem:
        print(f"fuzz.run: error: {problem}", file=sys.stderr)
        return 2
    found = False
    for name in names:
        workdir = None if args.workdir is None else args.workdir / name
        result = run(name, runs=args.runs, seconds=args.seconds, workdir=workdir)
        print(json.dumps(result.to_json()), flush=True)
        found = found or bool(result.findings)
    return 1 if found else 0


def _usage_problem(names: list[str], runs: int | None, seconds: int | None) -> str:
    unknown = [n for n in names if n not in TARGETS and n not in EXTRA]
    if not names or names == [None] or unknown:
        return f"--target must be one of {', '.join(TARGETS)} or all"
    if runs is None and seconds is None:
        return "give --runs or --seconds (a run must be bounded)"
    if (runs is not None and runs <= 0) or (seconds is not None and seconds <= 0):
        return "--runs and --seconds must be positive"
    return ""


if __name__ == "__main__":
    sys.exit(main())
