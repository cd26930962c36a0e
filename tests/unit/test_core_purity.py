"""swarmd.core stays pure: stdlib and numpy only, and no clocks, sockets or global randomness."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

CORE = Path(__file__).resolve().parents[2] / "swarmd" / "core"
FORBIDDEN = {
    "zenoh",
    "pymavlink",
    "socket",
    "asyncio",
    "time",
    "random",
    "threading",
    "os",
    "select",
}
ALLOWED_PROJECT = {"swarmd.core", "swarmd.errors"}


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_core_imports_only_stdlib_and_numpy() -> None:
    files = sorted(CORE.glob("*.py"))
    assert files, "swarmd/core has no modules"
    for path in files:
        for name in imported_modules(path):
            top = name.split(".")[0]
            if top == "swarmd":
                assert any(name == p or name.startswith(p + ".") for p in ALLOWED_PROJECT), (
                    path,
                    name,
                )
                continue
            assert top not in FORBIDDEN, f"{path.name} imports {name}"
            assert top == "numpy" or top in sys.stdlib_module_names or top == "__future__", (
                f"{path.name} imports non-stdlib {name}"
            )


def test_the_check_itself_catches_a_forbidden_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import zenoh\nfrom time import monotonic\n")
    assert imported_modules(bad) == {"zenoh", "time"}
