"""The fuzz targets, one module each; `TARGETS` names them in the runner's order.

Each module has `build(workdir: Path) -> fuzz.common.Harness`. `canary` is not a
real target: it crashes on purpose, so that the tests can see the runner report it.
"""

TARGETS = (
    "codec",
    "manifest",
    "clue",
    "truth",
    "rf",
    "zenoh_config",
    "tls_files",
    "emitters",
    "faults",
    "outsiders",
)
EXTRA = ("canary",)

MODULES = {
    "codec": "fuzz.targets.codec",
    "manifest": "fuzz.targets.mission",
    "clue": "fuzz.targets.mission",
    "truth": "fuzz.targets.mission",
    "rf": "fuzz.targets.rf",
    "zenoh_config": "fuzz.targets.zenoh_config",
    "tls_files": "fuzz.targets.tls_files",
    "emitters": "fuzz.targets.schedules",
    "faults": "fuzz.targets.schedules",
    "outsiders": "fuzz.targets.outsiders",
    "canary": "fuzz.targets.canary",
}
