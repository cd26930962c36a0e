"""The import layering of the three packages, read from their source with `ast`.

- `swarmd.core` stays pure: stdlib and numpy only (and `swarmd.errors`), no clocks,
  sockets, threads or global randomness.
- `swarmd` never imports `launcher` or `adversary`; `adversary` never imports `launcher`.
- Nothing outside `launcher.cli` imports `launcher.cli`: no engine depends on a command.
- `launcher`'s sub-packages import only the layers below them (`LAUNCHER_LAYERS`, as
  documented in `launcher/__init__.py`), never one beside or above.

Tests and benchmarks may import anything, and are not checked.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator
from pathlib import Path

import launcher

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("swarmd", "launcher", "adversary")
CORE_FORBIDDEN = {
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
CORE_ALLOWED_PROJECT = ("swarmd.core", "swarmd.errors")
# launcher sub-package -> layer: a module may import a sub-package of a lower layer only.
LAUNCHER_LAYERS = {
    "cli": 3,
    "study": 2,
    "runner": 2,
    "results": 1,
    "deploy": 1,
    "simulation": 0,
    "planning": 0,
    "mission_dir": -1,
}


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, module: str) -> set[str]:
    """Every module `path` (the module `module`) imports, relative imports resolved.
    `from swarmd import codec` counts as `swarmd.codec`: below the top level, the module
    imported from is precise enough for every rule."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package.rsplit(".", node.level - 1)[0] if node.level else ""
            source = ".".join(p for p in (base, node.module or "") if p)
            if "." in source:
                names.add(source)
            else:
                names.update(f"{source}.{alias.name}" for alias in node.names)
    return names


def within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def core_violations(module: str, name: str) -> Iterator[str]:
    top = name.split(".", maxsplit=1)[0]
    if top == "swarmd":
        if not any(within(name, p) for p in CORE_ALLOWED_PROJECT):
            yield f"{module} (swarmd.core) imports {name}"
    elif top in CORE_FORBIDDEN:
        yield f"{module} (swarmd.core) imports {name}: no I/O, clocks or randomness"
    elif top not in {"numpy", "__future__"} and top not in sys.stdlib_module_names:
        yield f"{module} (swarmd.core) imports non-stdlib {name}"


def launcher_violations(module: str, name: str) -> Iterator[str]:
    if within(name, "launcher.cli") and not within(module, "launcher.cli"):
        yield f"{module} imports the command line {name}"
        return
    mine, theirs = module.split(".")[1:2], name.split(".")[1:2]
    if not mine or not theirs or mine == theirs or not within(name, "launcher"):
        return
    if mine[0] not in LAUNCHER_LAYERS or theirs[0] not in LAUNCHER_LAYERS:
        unknown = mine[0] if mine[0] not in LAUNCHER_LAYERS else theirs[0]
        yield f"launcher.{unknown} has no layer: add it to LAUNCHER_LAYERS and launcher/__init__"
    elif LAUNCHER_LAYERS[theirs[0]] >= LAUNCHER_LAYERS[mine[0]]:
        yield f"{module} imports {name}, which is not in a layer below launcher.{mine[0]}"


def violations(root: Path) -> list[str]:
    """Every broken layering rule in the packages under `root`."""
    found: list[str] = []
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            module = module_name(path, root)
            for name in sorted(imported_modules(path, module)):
                if within(module, "swarmd.core"):
                    found.extend(core_violations(module, name))
                if within(module, "swarmd") and (
                    within(name, "launcher") or within(name, "adversary")
                ):
                    found.append(f"{module} (swarmd) imports {name}")
                if within(module, "adversary") and within(name, "launcher"):
                    found.append(f"{module} (adversary) imports {name}")
                if within(module, "launcher"):
                    found.extend(launcher_violations(module, name))
    return found


def test_the_packages_keep_their_layers() -> None:
    assert (ROOT / "swarmd" / "core" / "node.py").is_file()
    assert violations(ROOT) == []


def test_every_launcher_sub_package_has_a_documented_layer() -> None:
    packages = {p.parent.name for p in (ROOT / "launcher").glob("*/__init__.py")}
    modules = {p.stem for p in (ROOT / "launcher").glob("*.py") if p.stem != "__init__"}
    assert packages | modules == set(LAUNCHER_LAYERS)
    doc = launcher.__doc__ or ""
    assert all(name in doc for name in LAUNCHER_LAYERS)


def write(root: Path, module: str, source: str) -> None:
    path = root.joinpath(*module.split(".")).with_suffix(".py")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(source, encoding="utf-8")


def test_each_rule_catches_its_forbidden_import(tmp_path: Path) -> None:
    write(tmp_path, "swarmd.core.node", "import zenoh\nfrom time import monotonic\n")
    write(tmp_path, "swarmd.core.round", "from swarmd.mission import Manifest\nimport msgpack\n")
    write(tmp_path, "swarmd.daemon", "from launcher.results import logs\nimport adversary\n")
    write(tmp_path, "adversary.zombie", "from launcher.planning.plan import plan_mission\n")
    write(tmp_path, "launcher.study.campaign_sim", "from launcher.cli.sim import sim_summary\n")
    write(tmp_path, "launcher.results.logs", "from ..runner import local\n")
    write(tmp_path, "launcher.runner.view", "from launcher.study import campaign\n")
    write(tmp_path, "launcher.extra.thing", "from launcher.planning import plan\n")
    # Allowed: a layer above importing one below, and a package importing itself.
    write(tmp_path, "launcher.cli.run", "from launcher import results\nfrom . import swarm\n")
    write(
        tmp_path, "launcher.results.plot", "from launcher.simulation.simulator import SimOutcome\n"
    )
    write(tmp_path, "swarmd.core.spheres", "import numpy\nfrom .geometry import solve\n")
    assert violations(tmp_path) == [
        "swarmd.core.node (swarmd.core) imports time.monotonic: no I/O, clocks or randomness",
        "swarmd.core.node (swarmd.core) imports zenoh: no I/O, clocks or randomness",
        "swarmd.core.round (swarmd.core) imports non-stdlib msgpack",
        "swarmd.core.round (swarmd.core) imports swarmd.mission",
        "swarmd.daemon (swarmd) imports adversary",
        "swarmd.daemon (swarmd) imports launcher.results",
        "launcher.extra has no layer: add it to LAUNCHER_LAYERS and launcher/__init__",
        "launcher.results.logs imports launcher.runner, which is not in a layer below"
        " launcher.results",
        "launcher.runner.view imports launcher.study, which is not in a layer below"
        " launcher.runner",
        "launcher.study.campaign_sim imports the command line launcher.cli.sim",
        "adversary.zombie (adversary) imports launcher.planning.plan",
    ]
