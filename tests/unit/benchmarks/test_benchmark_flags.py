"""Every benchmark script refuses a bad flag with exit 2 before it measures anything."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

NOT_EMPTY = str(Path(__file__).parent)  # --keep must not mix with an earlier run's files


@pytest.mark.parametrize(
    ("script", "flags", "needle"),
    [
        ("solver", ["--workers", "0"], "--workers must be at least 1"),
        ("sim", ["--missions", "0"], "--missions must be at least 1"),
        ("sim", ["--workers", "-2"], "--workers must be at least 1"),
        ("sim", ["--losses", "0.05,1.5"], "each loss must be in [0, 1)"),
        ("sim", ["--losses", "0.05,nan"], "each loss must be in [0, 1)"),
        ("sim", ["--losses", "a"], "not a list of numbers"),
        ("sim", ["--models", "burst,bogus"], "unknown loss model"),
        ("compare", ["--before", "nosuchrev", "--", "benchmarks/sim.py"], "not a revision"),
        ("compare", ["--before", "HEAD"], "give the benchmark after --"),
        ("compare", ["--before", "HEAD", "--", "benchmarks/nosuch.py"], "no such benchmark"),
        ("compare", ["--before", "HEAD", "--rounds", "0", "--", "benchmarks/sim.py"], "--rounds"),
        ("codec", ["--drones", "0"], "--drones must be 1 to 256"),
        ("codec", ["--repeat", "0"], "--repeat at least 1"),
        ("campaign", ["--bogus"], "unrecognized arguments: --bogus"),
        ("swarm", ["--sizes", "10,x"], "comma-separated integers"),
        ("swarm", ["--sizes", "3"], "at least 4"),
        ("swarm", ["--waypoints", "0"], "--waypoints"),
        ("swarm", ["--rounds", "0"], "--rounds"),
        ("swarm", ["--keep", NOT_EMPTY], "is not empty"),
        ("containers", ["--sizes", "10,x"], "comma-separated integers"),
        ("containers", ["--sizes", "3"], "at least 4"),
        ("tls", ["--sizes", "10,x"], "comma-separated integers"),
        ("tls", ["--repeats", "0"], "--repeats at least 1"),
        ("flood_capacity", ["--listeners", "0"], "--listeners must be 1 to 255"),
        ("flood_capacity", ["--rate", "nan"], "must be positive"),
        ("flood_capacity", ["--seconds", "-1"], "must be positive"),
    ],
)
def test_a_bad_flag_is_refused_with_exit_2(
    script: str, flags: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    module = importlib.import_module(f"benchmarks.{script}")
    with pytest.raises(SystemExit) as exit_:
        module.main(flags)
    assert exit_.value.code == 2
    assert needle in capsys.readouterr().err
