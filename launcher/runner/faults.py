"""Fault schedules (`swarm run --faults FILE`): the file, its checks, and when each fault fires.

A schedule is a JSON (or TOML) object with one key, `faults`, a list of entries:

    {"faults": [
      {"kind": "kill",      "drones": [3],  "at_step": 1, "at_phase": "commit"},
      {"kind": "freeze",    "drones": [4],  "at_s": 20, "duration_s": 10},
      {"kind": "restart",   "at_step": 1, "duration_s": 2},
      {"kind": "isolate",   "drones": [5],  "at_step": 1, "duration_s": 15},
      {"kind": "partition", "groups": [{"name": "big", "drones": [0, 1, 2, 3, 4]},
                                       {"name": "small", "drones": [5, 6]}],
                            "at_step": 1, "duration_s": 30},
      {"kind": "netem",     "drones": [0, 1], "at_s": 0,
                            "delay_ms": 100, "jitter_ms": 20, "loss_pct": 5}
    ]}

Each fault fires once: at a wall time `at_s` (seconds after every process of the run
was started) or when the swarm reaches `at_step` (and `at_phase`, default "fly": the
first honest drone to enter that phase of that step). It is undone `duration_s`
later; without a duration it lasts until the run ends. A kill has no duration (a
crashed drone stays down); a restart's duration is how long the router stays down.

The local runner can kill, freeze and restart; containers can do all six. A fault
the chosen runner cannot do, an unknown key, a drone the mission does not have or a
partition that leaves a drone out is a ConfigError naming the entry, raised before
anything starts (`swarm` exits 2). `Scheduler` is pure: it is given a clock and the
swarm's progress, and calls the runner's `FaultActions` to apply and undo.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

from swarmd.config import load_file, to_mapping
from swarmd.errors import ConfigError, SwarmError
from swarmd.mission import Manifest

KINDS = ("kill", "freeze", "restart", "isolate", "partition", "netem")
RUNNER_KINDS = {"local": frozenset({"kill", "freeze", "restart"}), "containers": frozenset(KINDS)}
NEEDS_CONTAINERS = {
    "isolate": "isolate a drone (docker network disconnect)",
    "partition": "partition the swarm (one router per group on its own network)",
    "netem": "degrade links (netem inside each container)",
}
# Phase order within a step: a fault "at" a phase fires once any honest drone is there.
PHASE_RANK = {"launch": -1, "fly": 0, "measure": 1, "commit": 2, "reveal": 3, "decide": 4}
PHASE_RANK |= {"hold": 5, "done": 6, "aborted": 6}
Phase = Literal["fly", "measure", "commit", "reveal", "decide", "hold"]


@dataclass(frozen=True)
class Group:
    """One side of a partition: a name and its drones."""

    name: str
    drones: tuple[int, ...]


@dataclass(frozen=True)
class Fault:
    """One entry of the schedule, as written (the fields a kind does not use stay unset)."""

    kind: Literal["kill", "freeze", "restart", "isolate", "partition", "netem"]
    at_step: int | None = None
    at_phase: Phase = "fly"
    at_s: float | None = None
    duration_s: float | None = None
    drones: tuple[int, ...] = ()
    groups: tuple[Group, ...] = ()
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss_pct: float = 0.0


@dataclass(frozen=True)
class ScheduleFile:
    faults: tuple[Fault, ...]


@dataclass(frozen=True)
class Schedule:
    """A checked schedule for one mission and one runner."""

    faults: tuple[Fault, ...]
    runner: str

    @property
    def partition(self) -> tuple[Group, ...]:
        """The groups of the schedule's partition (empty if it has none)."""
        return next((f.groups for f in self.faults if f.kind == "partition"), ())

    @property
    def netem_drones(self) -> frozenset[int]:
        return frozenset(d for f in self.faults if f.kind == "netem" for d in f.drones)


def load_schedule(path: Path, manifest: Manifest, *, runner: str) -> Schedule:
    """Read and check a schedule for `manifest` and `runner` ("local" or "containers")."""
    if not path.is_file():
        raise ConfigError(f"--faults {path}: no such file")
    loaded = load_file(ScheduleFile, path)
    try:
        return check_schedule(loaded.faults, manifest, runner=runner)
    except ConfigError as err:
        raise ConfigError(f"--faults {path}: {err}") from None


def check_schedule(faults: tuple[Fault, ...], manifest: Manifest, *, runner: str) -> Schedule:
    """`faults` checked against the mission and what `runner` can do (ConfigError if not)."""
    if not faults:
        raise ConfigError("faults: the schedule is empty")
    for index, fault in enumerate(faults):
        where = f"faults[{index}] ({fault.kind})"
        if fault.kind not in RUNNER_KINDS[runner]:
            raise ConfigError(
                f"{where}: the {runner} runner cannot {NEEDS_CONTAINERS[fault.kind]};"
                " run it with --containers"
            )
        try:
            _check_timing(fault, manifest)
            _check_targets(fault, manifest)
            _check_netem(fault)
        except ConfigError as err:
            raise ConfigError(f"{where}: {err}") from None
    if sum(f.kind == "partition" for f in faults) > 1:
        raise ConfigError("faults: at most one partition per schedule (its groups lay out sites)")
    return Schedule(faults, runner)


def _check_timing(fault: Fault, manifest: Manifest) -> None:
    if (fault.at_step is None) == (fault.at_s is None):
        raise ConfigError("give exactly one of at_step and at_s")
    if fault.at_step is not None and not 0 <= fault.at_step < manifest.waypoints:
        raise ConfigError(f"at_step must be in [0, {manifest.waypoints - 1}]")
    if fault.at_s is not None and fault.at_s < 0:
        raise ConfigError("at_s must be >= 0")
    if fault.kind == "kill" and fault.duration_s is not None:
        raise ConfigError("a kill has no duration_s: a crashed drone stays down")
    if fault.duration_s is not None and not fault.duration_s >= 0:
        raise ConfigError("duration_s must be >= 0")


def _check_targets(fault: Fault, manifest: Manifest) -> None:
    n = manifest.drones
    wants_drones = fault.kind in ("kill", "freeze", "isolate", "netem")
    if wants_drones != bool(fault.drones):
        raise ConfigError("needs a list of drones" if wants_drones else "takes no drones")
    bad = [d for d in fault.drones if not 0 <= d < n]
    if bad:
        raise ConfigError(f"no such drone(s) {bad}: the mission has drones 0..{n - 1}")
    if len(set(fault.drones)) != len(fault.drones):
        raise ConfigError("a drone is listed twice")
    if (fault.kind == "partition") != bool(fault.groups):
        raise ConfigError("needs groups" if fault.kind == "partition" else "takes no groups")
    if fault.groups:
        _check_groups(fault.groups, n)


def _check_groups(groups: tuple[Group, ...], n: int) -> None:
    names = [g.name for g in groups]
    if len(groups) < 2 or len(set(names)) != len(names):
        raise ConfigError("a partition needs two or more groups with distinct names")
    if not all(g.name.isascii() and g.name.replace("-", "").isalnum() for g in groups):
        raise ConfigError(f"group names must be letters, digits and '-': {names}")
    members = sorted(d for g in groups for d in g.drones)
    if members != list(range(n)) or any(not g.drones for g in groups):
        raise ConfigError(f"the groups must split drones 0..{n - 1}, each in exactly one group")


def _check_netem(fault: Fault) -> None:
    shaped = (fault.delay_ms, fault.jitter_ms, fault.loss_pct)
    if fault.kind != "netem":
        if any(shaped):
            raise ConfigError("delay_ms, jitter_ms and loss_pct belong to netem only")
        return
    if not all(v >= 0 for v in shaped) or not fault.loss_pct < 100:
        raise ConfigError("delay_ms and jitter_ms must be >= 0, loss_pct in [0, 100)")
    if fault.jitter_ms > fault.delay_ms:
        raise ConfigError("jitter_ms must not exceed delay_ms")
    if not any(shaped):
        raise ConfigError("a netem fault needs a delay or a loss")


class FaultActions(Protocol):
    """What a runner does to apply and undo a fault; each returns a short detail."""

    def apply(self, fault: Fault) -> str: ...
    def undo(self, fault: Fault) -> str: ...


@dataclass
class FaultRecord:
    """One fault's history, as summary.json reports it (`_at_s`: seconds from the
    run's start; `_wall_s`: epoch seconds, the clock of the drones' logs)."""

    index: int
    fault: Fault
    applied_at_s: float | None = None
    applied_step: int | None = None
    undone_at_s: float | None = None
    applied_wall_s: float | None = None  # epoch seconds, to line up with the drones' logs
    undone_wall_s: float | None = None
    detail: str = ""
    error: str | None = None

    def report(self) -> dict[str, Any]:
        spec = {k: v for k, v in to_mapping(self.fault).items() if v not in (None, [], 0.0)}
        return {
            "index": self.index,
            **spec,
            "applied_at_s": self.applied_at_s,
            "applied_step": self.applied_step,
            "undone_at_s": self.undone_at_s,
            "applied_wall_s": self.applied_wall_s,
            "undone_wall_s": self.undone_wall_s,
            "detail": self.detail,
            "error": self.error,
        }


@dataclass
class Scheduler:
    """Fires each fault when it is due and undoes it when its duration has passed."""

    schedule: Schedule
    actions: FaultActions
    clock: Callable[[], float] = time.monotonic
    wall_clock: Callable[[], float] = time.time
    started_at: float | None = None
    records: list[FaultRecord] = field(default_factory=list)

    def start(self) -> None:
        """Every process is up: wall times count from now."""
        self.started_at = self.clock()
        self.records = [FaultRecord(i, f) for i, f in enumerate(self.schedule.faults)]

    def tick(self, progress: tuple[int, int]) -> None:
        """Apply what is due and undo what has run its course; `progress` is the
        swarm's furthest (step, phase rank) (`swarm_progress`)."""
        if self.started_at is None:
            return
        now_s = self.clock() - self.started_at
        for record in self.records:
            if record.applied_at_s is None and record.error is None:
                if _due(record.fault, now_s, progress):
                    self._act(record, now_s, progress, undo=False)
            elif self._expired(record, now_s):
                self._act(record, now_s, progress, undo=True)

    def finish(self) -> None:
        """Undo every fault still in force (so the teardown meets running containers)."""
        if self.started_at is None:
            return
        now_s = self.clock() - self.started_at
        for record in self.records:
            if self._active(record) and record.fault.kind != "kill":
                self._act(record, now_s, None, undo=True)

    def report(self) -> list[dict[str, Any]]:
        return [r.report() for r in self.records]

    def revives(self) -> bool:
        """Whether a frozen drone is still to be thawed (so the run is not over yet)."""
        return any(
            r.fault.kind == "freeze" and r.fault.duration_s is not None and self._active(r)
            for r in self.records
        )

    def _expired(self, record: FaultRecord, now_s: float) -> bool:
        duration = record.fault.duration_s
        if record.fault.kind == "restart":
            duration = duration or 0.0  # a restart always ends: the router comes back
        applied = record.applied_at_s
        return (
            self._active(record)
            and duration is not None
            and applied is not None
            and now_s >= applied + duration
        )

    @staticmethod
    def _active(record: FaultRecord) -> bool:
        return record.applied_at_s is not None and record.undone_at_s is None and not record.error

    def _act(
        self, record: FaultRecord, now_s: float, progress: tuple[int, int] | None, *, undo: bool
    ) -> None:
        wall_s = self.wall_clock()  # the fault begins as we act, not once docker returns
        try:
            detail = (self.actions.undo if undo else self.actions.apply)(record.fault)
        except (SwarmError, OSError) as err:
            record.error = f"{'undo' if undo else 'apply'}: {err}"
            return
        if undo:
            record.undone_at_s, record.undone_wall_s = now_s, wall_s
        else:
            record.applied_at_s, record.applied_wall_s = now_s, wall_s
            record.applied_step = None if progress is None else progress[0]
        record.detail = "; ".join(d for d in (record.detail, detail) if d)


def _due(fault: Fault, now_s: float, progress: tuple[int, int]) -> bool:
    if fault.at_s is not None:
        return now_s >= fault.at_s
    assert fault.at_step is not None
    return progress >= (fault.at_step, PHASE_RANK[fault.at_phase])


def swarm_progress(positions: list[tuple[int, str, bool]]) -> tuple[int, int]:
    """The furthest (step, phase rank) of the given drones' (step, phase, finished)."""
    ranks = [(step, PHASE_RANK.get(phase, -1)) for step, phase, finished in positions]
    done = [(1 << 30, 0) for *_, finished in positions if finished]
    return max([*ranks, *done], default=(0, -1))
