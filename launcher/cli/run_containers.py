"""`swarm run DIR --containers`: the same mission, one container per drone.

It builds the image if it is missing or older than the code (`swarm deploy build`;
$GEOSWARM_IMAGE names an image to use as it is instead), writes
DIR/deploy/docker-compose.yml (`swarm deploy compose`), starts it under a project
name of its own, and shows the same live view from the same logs, which the
containers write to DIR/results/logs. When every drone container has exited (or is
paused for good) it tears the project down, checks that nothing of it is left, and
writes the summary.json and plot of `swarm run`, with container names, addresses and
exit codes where a local run has pids. `--faults FILE` applies a schedule
(`launcher.runner.faults`) to the containers and networks and records it;
`--outsiders FILE` starts each keyless attacker in a container of its own.

Exit: 0 success, 1 failed or aborted mission (or anything of the run left behind),
2 bad input or no Docker, 128 + N after signal N.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from collections import Counter
from typing import Any

from rich.console import Console

from launcher.cli import run as run_cli
from launcher.deploy.docker import compose_tool, docker_missing, image_exists, image_size_bytes
from launcher.deploy.image import ImageReport, ensure_image
from launcher.results import plot
from launcher.results.logs import DroneLog, LogTail
from launcher.results.report import print_table, summarize
from launcher.results.save import EXIT_NOT_SAVED, ResultsNotSavedError, save_results
from launcher.runner import compose
from launcher.runner.containers import Container, ContainerSwarm, project_name
from launcher.runner.fault_actions import ContainerFaults
from launcher.runner.faults import Fault, Schedule, Scheduler, load_schedule, swarm_progress
from launcher.runner.local import Interrupted, SwarmSpec
from launcher.runner.outsiders import outsider_reports
from launcher.runner.view import ProgressView
from swarmd.config import write_json_atomic
from swarmd.core.messages import DroneId
from swarmd.errors import ConfigError
from swarmd.mission import Manifest, Truth

IMAGE_ENV = "GEOSWARM_IMAGE"
POLL_S = 0.2
REFRESH_S = 1.0  # container states: one `docker inspect` of them all per second


def run(args: argparse.Namespace) -> int:
    invoked = time.monotonic() - run_cli._process_age_s()
    manifest, truth = run_cli._load(args.mission)
    spec = run_cli.swarm_spec(args, manifest)
    schedule = load_schedule(args.faults, manifest, runner="containers") if args.faults else None
    _check_supported(args, spec)
    console = Console(stderr=True)
    image = _image(console)
    plan = compose.ComposePlan.create(spec, manifest, schedule, image=image.tag)
    run_cli._fresh_results(spec.log_dir)
    compose_file = compose.write(plan)
    watch = ContainerWatch(manifest, spec, invoked, schedule)
    watch.launched = time.monotonic()  # start-up counts from here: an image build is not one
    swarm = ContainerSwarm(plan, compose_file, project_name(manifest.mission_id))
    watch.swarm = swarm
    code: int | None = None
    try:
        with run_cli._signals_raise(), swarm:
            _fly(args, manifest, spec, watch, console)
    except Interrupted as stop:
        watch.ended = "interrupted"
        console.print(f"swarm run: {stop}: stopped every container")
        code = 128 + stop.signo
    finally:
        # The clue copies served this run's containers, which are gone: fewer copies
        # of private keys on disk (`swarm deploy compose` writes them again).
        shutil.rmtree(compose_file.parent / "secrets", ignore_errors=True)
    finished = _finish(args, manifest, truth, watch, image)
    return finished if code is None else code


def _image(console: Console) -> ImageReport:
    """The image to run: $GEOSWARM_IMAGE as it is (a test session pins the one it
    built), else `ensure_image`, which rebuilds it if the code has changed."""
    pinned = os.environ.get(IMAGE_ENV)
    if not pinned:
        return ensure_image(lambda line: console.print(f"swarm run: {line}"))
    if not image_exists(pinned):
        raise ConfigError(f"${IMAGE_ENV}={pinned}: no such image (run `swarm deploy build`)")
    return ImageReport(pinned, "pinned", False, 0.0, image_size_bytes(pinned), "pinned")


def _check_supported(args: argparse.Namespace, spec: SwarmSpec) -> None:
    """What containers cannot do yet is refused before anything starts."""
    missing = docker_missing()
    if missing is not None:
        raise ConfigError(f"--containers: {missing}")
    if args.topology != "router":
        raise ConfigError("--containers runs a router topology (sites for partitions) only")
    if getattr(args, "vehicle", "kinematic") != "kinematic" or getattr(args, "gcs", None):
        raise ConfigError("--containers flies the kinematic vehicle, with no --gcs, only")
    if getattr(spec, "test_drop_fraction", 0.0):
        raise ConfigError("--containers takes no --test-drop-fraction (use a netem fault)")
    compose_tool()  # DeployError now, not mid-run, if there is no compose tool


def _fly(
    args: argparse.Namespace,
    manifest: Manifest,
    spec: SwarmSpec,
    watch: ContainerWatch,
    console: Console,
) -> None:
    assert watch.swarm is not None
    try:
        watch.swarm.start()
        _write_containers(args, watch.swarm)
        if watch.scheduler is not None:
            watch.scheduler.start()
        deadline_s = run_cli._deadline_s(args, manifest, spec)
        watch.run(deadline_s, ProgressView(console, manifest, spec))
    finally:
        if watch.scheduler is not None:
            watch.scheduler.finish()  # unpause, reconnect, clear netem: a clean teardown


class ContainerWatch:
    """Follows the containers and their logs until every drone is gone (or the deadline)."""

    def __init__(
        self, manifest: Manifest, spec: SwarmSpec, invoked: float, schedule: Schedule | None
    ) -> None:
        self.manifest, self.spec, self.invoked = manifest, spec, invoked
        self.swarm: ContainerSwarm | None = None
        self.tails = {
            DroneId(i): LogTail(spec.log_dir / f"drone-{i}.jsonl") for i in range(spec.drones)
        }
        self.scheduler = None if schedule is None else Scheduler(schedule, self)
        self.launched = invoked
        self.startup_s: float | None = None
        self.ended = "exited"
        self.frozen: set[DroneId] = set()
        self._refreshed = 0.0

    @property
    def logs(self) -> dict[DroneId, DroneLog]:
        return {d: t.log for d, t in self.tails.items()}

    def apply(self, fault: Fault) -> str:  # FaultActions, refreshing states after each
        assert self.swarm is not None
        detail = ContainerFaults(self.swarm).apply(fault)
        self.swarm.refresh()
        return detail

    def undo(self, fault: Fault) -> str:
        assert self.swarm is not None
        detail = ContainerFaults(self.swarm).undo(fault)
        self.swarm.refresh()
        return detail

    @property
    def router_restarts(self) -> int:
        """Restarts by the router's restart policy, plus those a restart fault made."""
        assert self.swarm is not None
        routers = [c for c in self.swarm.containers.values() if c.role == "router"]
        made = 0 if self.scheduler is None else sum(
            r.fault.kind == "restart" and r.undone_at_s is not None for r in self.scheduler.records
        )  # fmt: skip
        return sum(c.restarts for c in routers) + made

    def run(self, deadline_s: float, view: ProgressView) -> None:
        assert self.swarm is not None
        deadline = time.monotonic() + deadline_s
        with view:
            while True:
                self.poll()
                view.update(self.logs, self.startup_s, self.router_restarts)
                over = self._over()
                if over or time.monotonic() >= deadline:
                    self.ended = "exited" if over else "deadline"
                    self.frozen = {d for d, c in self.swarm.drones.items() if c.frozen()}
                    return
                time.sleep(POLL_S)

    def poll(self) -> None:
        assert self.swarm is not None
        for tail in self.tails.values():
            tail.poll()
        if time.monotonic() - self._refreshed >= REFRESH_S:
            self.swarm.refresh()
            self._refreshed = time.monotonic()
        if self.scheduler is not None:
            honest = [t.log for d, t in self.tails.items() if d not in self.spec.zombies]
            self.scheduler.tick(swarm_progress([(g.step, g.phase, g.finished) for g in honest]))
        if self.startup_s is None and all(t.log.started for t in self.tails.values()):
            self.startup_s = time.monotonic() - self.launched

    def _over(self) -> bool:
        assert self.swarm is not None
        gone = all(c.returncode is not None or c.frozen() for c in self.swarm.drones.values())
        return gone and not (self.scheduler is not None and self.scheduler.revives())


def _finish(
    args: argparse.Namespace,
    manifest: Manifest,
    truth: Truth,
    watch: ContainerWatch,
    image: ImageReport,
) -> int:
    """After the teardown: the summary, the plot, the table; and any leftover is an error."""
    assert watch.swarm is not None
    for tail in watch.tails.values():
        tail.poll(final=True)
    summary = container_summary(manifest, truth, watch, time.monotonic() - watch.invoked, image)
    results = args.mission / "results"
    lost = frozenset(DroneId(d) for d in summary["lost"])
    liars = frozenset(DroneId(d) for d in summary["liars"])
    drawing = plot.from_logs(manifest, truth, watch.logs, liars=liars, lost=lost)
    try:
        picture = save_results(
            results, summary, lambda path: plot.render(drawing, path), command="swarm run"
        )
    except ResultsNotSavedError as err:
        print_table(summary, Console())
        print(f"swarm run: error: {err}", file=sys.stderr)
        return EXIT_NOT_SAVED
    if args.json:
        json.dump(summary, sys.stdout, indent=1)
        print()
    else:
        print_table(summary, Console())
        print(f"summary: {results / 'summary.json'}")
        print(f"plot:    {picture or '(none)'}")
        print(f"logs:    {watch.spec.log_dir}")
    if watch.swarm.leftovers:
        left = ", ".join(watch.swarm.leftovers)
        print(f"swarm run: error: the run left behind {left}", file=sys.stderr)
        return 1
    return 0 if summary["success"] else 1


def container_summary(
    manifest: Manifest, truth: Truth, watch: ContainerWatch, wall_s: float, image: ImageReport
) -> dict[str, Any]:
    """summary.json as `swarm run` writes it, with containers in place of processes."""
    swarm = watch.swarm
    assert swarm is not None
    records, rejections = [], Counter[str]()
    for drone, container in sorted(swarm.drones.items()):
        log = run_cli.own_log(watch.tails[drone].log, drone, manifest.mission_id)
        lost = _lost(container, log, frozen=drone in watch.frozen)
        records.append(log.record(liar=drone in watch.spec.zombies, lost=lost))
        rejections.update(log.rejections)
    config = {**run_cli._config(watch.spec), "runner": "containers", "image": image.tag}
    config |= {"project": swarm.project, "compose": " ".join(compose_tool())}
    extra = {
        "mode": "run",
        "config": config,
        "processes": [_container(c, watch) for c in swarm.containers.values()],
        "startup_s": watch.startup_s,
        "image_build_s": image.build_s if image.built else 0.0,
        "wall_time_s": wall_s,
        "mission_time_s": max((t.log.mission_time_s for t in watch.tails.values()), default=0.0),
        "router_restarts": watch.router_restarts,
        "faults": [] if watch.scheduler is None else watch.scheduler.report(),
        "outsider_attacks": outsider_reports(
            compose.outsider_logs(watch.spec.log_dir), watch.spec.outsiders
        ),
        "teardown": {"seconds": swarm.teardown_s, "left_behind": swarm.leftovers},
        "ended": watch.ended,
        "logs": str(watch.spec.log_dir),
    }
    summary = summarize(manifest, truth, records, rejections, extra)
    if summary["honest_total"] == 0 or watch.ended != "exited":
        summary["success"] = False
        summary["outcome"] = "aborted" if watch.ended == "exited" else watch.ended
    return summary


def _lost(container: Container, log: DroneLog, *, frozen: bool) -> bool:
    """Killed or paused by someone other than the launcher: gone, neither honest nor liar."""
    if log.finished:
        return False
    if frozen:
        return True
    code = container.returncode
    return not container.stopped_by_us and code is not None and code >= 128


def _container(container: Container, watch: ContainerWatch) -> dict[str, Any]:
    log = None if container.drone is None else watch.tails[container.drone].log
    return {
        "name": container.service,
        "role": container.role,
        "drone": None if container.drone is None else int(container.drone),
        "container": container.name,
        "addresses": list(container.addresses),
        "exit_code": container.returncode,
        "exit_reason": None if log is None else log.exit_reason,
        "restarts": container.restarts,
        "stopped_by_launcher": container.stopped_by_us,
        "output": str(container.out_path),
    }


def _write_containers(args: argparse.Namespace, swarm: ContainerSwarm) -> None:
    """results/processes.json, as a local run writes it: which container is which."""
    listed = [
        {"name": c.service, "role": c.role, "drone": c.drone, "container": c.name,
         "id": c.container_id, "addresses": list(c.addresses), "project": swarm.project}
        for c in swarm.containers.values()
    ]  # fmt: skip
    write_json_atomic(args.mission / "results" / "processes.json", listed)
