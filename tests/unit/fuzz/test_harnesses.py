"""The fuzz harnesses (fuzz/): every seed parses, and a short run of each finds nothing.

The short runs are real atheris runs, bounded by executions: a crash or a broken
promise that a harness reaches within them fails the test with the exception and the
input. The campaign's long runs and their figures are in docs/fuzzing.md.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from fuzz import run
from fuzz.common import PARSED, Harness
from fuzz.targets import MODULES, TARGETS

pytest.importorskip("atheris", reason="atheris is in the test extras (pyproject)")

SHORT_RUNS = 3000


def _build(target: str, tmp_path: Path) -> Harness:
    import importlib

    return importlib.import_module(MODULES[target]).build(tmp_path, target)  # type: ignore[no-any-return]


@pytest.mark.parametrize("target", TARGETS)
def test_every_seed_is_a_valid_input(target: str, tmp_path: Path) -> None:
    harness = _build(target, tmp_path)
    assert harness.seeds
    assert [harness.one_input(seed) for seed in harness.seeds] == [PARSED] * len(harness.seeds)


@pytest.mark.parametrize("target", TARGETS)
def test_a_short_run_finds_nothing(target: str) -> None:
    result = run.run(target, runs=SHORT_RUNS)
    found = [(f.kind, f.exception, f.input_hex[:200], f.traceback) for f in result.findings]
    assert found == []
    assert result.executions == SHORT_RUNS
    assert result.edges > 0


def test_the_runner_reports_a_crash_as_a_finding() -> None:
    result = run.run("canary", runs=1000)
    assert [(f.kind, f.exception) for f in result.findings] == [
        ("crash", "RuntimeError: the canary sang")
    ]
    assert Path(result.findings[0].artifact).read_bytes().startswith(b"boom")
    assert result.returncode != 0


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["--target", "nope", "--runs", "10"],
        ["--target", "codec"],
        ["--target", "rf", "--runs", "0"],
    ],
)
def test_bad_usage_exits_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert run.main(argv) == 2
    assert capsys.readouterr().err.startswith("fuzz.run: error: ")


LOG = """INFO: Seed: 1
#2\tINITED cov: 12 ft: 14 corp: 1/1b exec/s: 0 rss: 37Mb
#1000\tNEW    cov: 40 ft: 52 corp: 7/90b lim: 4 exec/s: 500 rss: 40Mb
#5000\tDONE   cov: 45 ft: 60 corp: 9/120b lim: 4 exec/s: 2500 rss: 41Mb
stat::number_of_executed_units: 5000
stat::average_exec_per_sec:     2500
stat::peak_rss_mb:              41
"""


def test_the_log_gives_the_last_figures(tmp_path: Path) -> None:
    result = run.parse_log("x", LOG, tmp_path)
    figures = (result.executions, result.edges, result.features, result.corpus)
    assert figures == (5000, 45, 60, 9)
    assert (result.exec_per_s, result.peak_rss_mb, result.findings) == (2500, 41, [])
