"""benchmarks/sitl.py refuses bad flags with exit 2 before it plans or starts anything.

It needs a real ArduCopter SITL to measure, so only its command line is tested here.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

# By name, as test_benchmark_flags does: `benchmarks/` is scripts, not a typed package.
sitl = importlib.import_module("benchmarks.sitl")
NOT_EMPTY = str(Path(__file__).parent)


def test_help_names_every_flag(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        sitl.main(["--help"])
    assert exit_.value.code == 0
    usage = capsys.readouterr().out
    for flag in ("--sitl", "--drones", "--zombies", "--speedups", "--waypoints", "--keep"):
        assert flag in usage


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--drones", "5,x"], "comma-separated numbers"),
        (["--speedups", "10,fast"], "comma-separated numbers"),
        (["--drones", "3,10"], "at least 4"),
        (["--zombies", "5", "--drones", "5,10"], "below every --drones size"),
        (["--zombies", "-1"], "--zombies must be at least 0"),
        (["--speedups", "10,0"], "positive number"),
        (["--speedups", "nan"], "positive number"),
        (["--waypoints", "0"], "--waypoints must be at least 1"),
        (["--sigma", "0"], "--sigma positive"),
        (["--keep", NOT_EMPTY], "is not empty"),
        (["--sitl", "/nonexistent/arducopter"], "no such file"),
        ([], "--sitl PATH (or $GEOSWARM_ARDUCOPTER) is required"),
    ],
)
def test_a_bad_flag_is_refused_with_exit_2(
    flags: list[str],
    needle: str,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("GEOSWARM_ARDUCOPTER", raising=False)
    with pytest.raises(SystemExit) as exit_:
        sitl.main(flags)
    assert exit_.value.code == 2
    assert needle in capsys.readouterr().err


def test_a_binary_that_is_not_executable_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    binary = tmp_path / "arducopter"
    binary.write_bytes(b"")
    with pytest.raises(SystemExit) as exit_:
        sitl.main(["--sitl", str(binary)])
    assert exit_.value.code == 2
    assert "not executable" in capsys.readouterr().err
