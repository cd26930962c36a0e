"""Every bad file and flag of `swarm`, `swarmd` and `swarm-adversary`, in one table.

Each row damages a fresh copy of one planned mission (or writes a bad side file),
calls the program's `main([...])` and asserts three things:
- the documented exit code (2: bad usage or input, before anything starts);
- exactly one error line on stderr, `<program>[ <command>]: error: ...`, saying what
  the row expects, and no traceback (argparse's own usage lines may precede it);
- nothing half-written: the whole directory tree is byte for byte as before.

Every row must be refused before any socket is opened or process started, which is
what lets this table live in tests/unit. Rows that need a real disk (full, read-only)
or a real exit are in tests/integration/test_bad_disks.py.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

from adversary.cli import main as adversary_main
from launcher.cli.swarm import main as swarm_main
from launcher.planning.output import write_mission
from launcher.planning.plan import PlanRequest, plan_mission
from swarmd.cli import main as swarmd_main
from tests.unit.bad_input.cases_agents import AGENT_CASES
from tests.unit.bad_input.cases_files import FILE_CASES
from tests.unit.bad_input.cases_launcher import LAUNCHER_CASES
from tests.unit.bad_input.damage import DRONES, OTHER, Case

MAINS: dict[str, Callable[[Sequence[str]], int]] = {
    "swarm": swarm_main,
    "swarmd": swarmd_main,
    "swarm-adversary": adversary_main,
}
CASES = [*FILE_CASES, *LAUNCHER_CASES, *AGENT_CASES]


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from launcher.deploy import pki

    def plan(seed: int) -> Path:
        out = tmp_path_factory.mktemp(f"mission-{seed}")
        mission = plan_mission(PlanRequest(drones=DRONES, dim=2, seed=seed, waypoints=2))
        write_mission(out, mission)
        pki.issue(out / "tls", mission.manifest.mission_id, pki.identities(DRONES))
        return out

    OTHER[:] = [plan(11)]
    return plan(10)


def _tree(root: Path) -> dict[str, tuple[int, bytes | None]]:
    """Every path below `root`: its mode and, for a file, its bytes."""
    out: dict[str, tuple[int, bytes | None]] = {}
    for path in sorted(root.rglob("*")):
        data = path.read_bytes() if path.is_file() else None
        out[str(path.relative_to(root))] = (path.stat().st_mode, data)
    return out


def _error_lines(stderr: str, program: str) -> list[str]:
    """stderr's lines, less argparse's usage block (which precedes its error line)."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    if lines and lines[0].startswith("usage:"):
        lines = [line for line in lines if not line.startswith(("usage:", " "))]
    return lines


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_is_one_line_and_an_exit_code_and_writes_nothing(
    case: Case, planned: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mission = Path(shutil.copytree(planned, tmp_path / "m", symlinks=True))
    scratch = tmp_path / "t"
    scratch.mkdir()
    if case.damage is not None:
        case.damage(mission, scratch)
    before = _tree(tmp_path)
    argv = [a.replace("{m}", str(mission)).replace("{t}", str(scratch)) for a in case.argv]
    capsys.readouterr()
    code = MAINS[case.program](argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in err + out
    lines = _error_lines(err, case.program)
    assert len(lines) == 1, f"expected one error line, got {lines!r}"
    [line] = lines
    assert re.match(rf"{re.escape(case.program)}( [a-z]+)?: error: ", line), line
    assert re.search(case.says, line), f"{line!r} does not say {case.says!r}"
    assert code == case.code, line
    assert _tree(tmp_path) == before, "something was written"
