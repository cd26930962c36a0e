"""The live view of `swarm run`: a progress bar and one status line, from the logs.

Progress counts honest decisions (drones × steps). The status line shows the step
the swarm is at (the furthest step any honest drone has reached), how many drones
the honest drones see alive, how many have committed to and decided the current
step, and every exclusion so far; with autopilots, how many vehicles are in each
state (waiting for their EKF, armed, flying, landed, lost, a pilot in charge), from
the drones' `vehicle` records. Rich's own refresh thread is off (we refresh from the
watch loop), so the launcher has one thread only and can spawn safely.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from types import TracebackType

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    SpinnerColumn,
    TextColumn,
    TimeElapsedColumn,
)

from launcher.results.logs import DroneLog
from launcher.runner.local import SwarmSpec
from swarmd.core.messages import DroneId
from swarmd.mission import Manifest

COMMITTED = frozenset({"commit", "reveal", "decide", "hold"})
ALARMING = frozenset({"lost", "pilot"})  # autopilot states: the drone no longer flies for us


class ProgressView:
    """Context manager around a `rich.progress.Progress`; `update` from the watch loop."""

    def __init__(self, console: Console, manifest: Manifest, spec: SwarmSpec) -> None:
        self.manifest, self.spec = manifest, spec
        self.honest = [DroneId(i) for i in range(spec.drones) if DroneId(i) not in spec.zombies]
        self.progress = Progress(
            SpinnerColumn(),
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("{task.fields[status]}"),
            console=console,
            auto_refresh=False,
        )
        total = len(self.honest) * manifest.waypoints
        self.task = self.progress.add_task("starting", total=total, status="")

    def __enter__(self) -> ProgressView:
        self.progress.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.progress.refresh()
        self.progress.stop()

    def update(
        self, logs: Mapping[DroneId, DroneLog], startup_s: float | None, router_restarts: int
    ) -> None:
        honest = [logs[d] for d in self.honest]
        decided = sum(len(log.decisions) for log in honest)
        description = self._description(honest, startup_s)
        self.progress.update(
            self.task,
            completed=decided,
            description=description,
            status=self.status(logs, router_restarts),
        )
        self.progress.refresh()

    def _description(self, honest: list[DroneLog], startup_s: float | None) -> str:
        if startup_s is None:
            started = sum(log.started for log in honest)
            return f"starting {started}/{len(honest)} honest drones"
        step = current_step(honest, self.manifest.waypoints)
        return f"step {min(step + 1, self.manifest.waypoints)}/{self.manifest.waypoints}"

    def status(self, logs: Mapping[DroneId, DroneLog], router_restarts: int) -> str:
        """One line: roster, commits and decisions this step, exclusions, restarts."""
        honest = [logs[d] for d in self.honest]
        step = current_step(honest, self.manifest.waypoints)
        vehicles = vehicle_states(logs)
        if step >= self.manifest.waypoints:
            return " · ".join(p for p in (f"finished {len(honest)}/{len(honest)}", vehicles) if p)
        if not any(log.started for log in honest) and vehicles:
            return vehicles  # the autopilots are still getting airborne
        alive = max((len(log.alive) for log in honest if log.started), default=0)
        committed = sum(
            log.step > step or (log.step == step and log.phase in COMMITTED) for log in honest
        )
        decided = sum(step in log.decisions for log in honest)
        excluded = sorted({int(e.drone) for log in honest for _, e in log.exclusions})
        parts = [
            f"roster {alive}/{self.spec.drones}",
            f"committed {committed}",
            f"decided {decided}/{len(honest)}",
        ]
        if excluded:
            parts.append(f"excluded {','.join(map(str, excluded))}")
        aborted = sum(log.aborted is not None for log in honest)
        if aborted:
            parts.append(f"[red]aborted {aborted}[/]")
        if router_restarts:
            parts.append(f"router restarts {router_restarts}")
        if vehicles:
            parts.append(vehicles)
        return " · ".join(parts)


def vehicle_states(logs: Mapping[DroneId, DroneLog]) -> str:
    """'flying 4, waiting_ekf 1': every drone's autopilot by state ('' without any);
    a lost vehicle or a pilot in charge in red."""
    counts = Counter(log.vehicle_state for log in logs.values() if log.vehicle_state)
    shown = []
    for state, count in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])):
        text = f"{state} {count}"
        shown.append(f"[red]{text}[/]" if state in ALARMING else text)
    return ", ".join(shown)


def current_step(honest: list[DroneLog], steps: int) -> int:
    """The furthest step an honest drone is working on (K once all have finished)."""
    if honest and all(log.finished for log in honest):
        return steps
    return max((log.step for log in honest), default=0)
