"""`swarm run DIR`: fly a planned mission as real processes over Zenoh.

It starts a router (unless `--topology peer`), one `swarmd` process per honest
drone and one `swarm-adversary zombie` per zombie, shows live progress by tailing
their JSON-lines logs, and when every drone process has exited (a frozen one counts
as gone) it compares their decisions with `truth.json`. It writes, under DIR/results:

  summary.json     the `swarm sim` shape, plus every process's pid and exit code
  processes.json   pids and command lines, written as soon as everything is started
  tracks.json      every drone's flown track: {"<id>": [[t_mission, e, n(, u)], ...]}
  sitl/            with --sitl: each SITL instance's directory, drone-<i>/
  logs/            drone-<i>.jsonl (event logs), drone-<i>.out and router.out (stdout/stderr)
  mission.png      the plot (`launcher.results.plot`)

`--outsiders FILE` starts keyless attackers before the drones (`swarm-adversary
outsider`, one per entry of the file; adversary/outsider_schedule.py), and
summary.json reports what each did (`outsider_attacks`).
`--faults FILE` applies a fault schedule (kill, freeze, restart here; see
launcher.runner.faults) and summary.json records each fault as applied and undone.
`--containers` flies the same mission in containers (launcher.cli.run_containers).
`--tls` secures every link with mutual TLS and the router enforces the mission's ACL
(docs/security.md); the certificates are issued into DIR/tls if absent. Containers
use TLS unless `--no-tls`. `--transport udp` flies every drone's link over UDP
(launcher.runner.links: no retransmission, no TLS; in containers it needs `--no-tls`).

Exit: 0 success, 1 failed or aborted mission, 2 bad input, 128 + N after signal N.
Whatever happens, every process it started is stopped and reaped before it returns.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import sys
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
from rich.console import Console

from adversary.behaviours import BEHAVIOURS
from adversary.emitter import load_emitters
from adversary.outsider_schedule import load_outsiders
from launcher.cli import run_vehicle
from launcher.mission_dir import check_writable, load_mission_dir
from launcher.results import plot
from launcher.results.logs import DroneLog, LogTail
from launcher.results.report import print_table, summarize, track_summary
from launcher.results.save import EXIT_NOT_SAVED, ResultsNotSavedError, save_results
from launcher.runner.fault_actions import LocalFaults
from launcher.runner.faults import Scheduler, load_schedule, swarm_progress
from launcher.runner.links import TRANSPORTS, check_transport
from launcher.runner.local import Child, Interrupted, Supervisor, Swarm, SwarmSpec
from launcher.runner.outsiders import outsider_reports
from launcher.runner.sitl import start_sitls
from launcher.runner.vehicles import VehicleSetup
from launcher.runner.view import ProgressView
from swarmd.config import to_mapping, write_json_atomic
from swarmd.core.messages import DroneId
from swarmd.errors import ConfigError
from swarmd.mission import Manifest, Truth
from swarmd.vehicle import rf

POLL_S = 0.2
DEADLINE_MARGIN_S = 30.0
STALE_RESULTS = ("summary.json", "processes.json", "mission.png", "tracks.json")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mission", type=Path, help="mission directory written by `swarm plan`")
    parser.add_argument("--zombies", type=int, default=0, help="compromised insiders")
    parser.add_argument("--strategy", default="collude", choices=sorted(BEHAVIOURS))
    parser.add_argument("--from-step", type=int, default=0, help="step from which zombies lie")
    parser.add_argument("--topology", choices=("router", "peer"), default="router")
    parser.add_argument(
        "--transport", choices=TRANSPORTS, default="tcp", help="the drones' links (udp: no TLS)"
    )
    parser.add_argument(
        "--time-scale", type=float, default=10.0, help="mission seconds per wall second"
    )
    parser.add_argument("--seed", type=int, default=0, help="picks the zombies; seeds their lies")
    parser.add_argument(
        "--test-drop-fraction",
        type=float,
        default=0.0,
        metavar="P",
        help="test aid: every drone loses this seeded fraction of the frames it receives",
    )
    parser.add_argument(
        "--start-wait",
        type=float,
        help="wall s to wait for the roster (30+N/2, containers 120+N/2)",
    )
    parser.add_argument("--lease", type=float, default=1.0, help="zenoh link lease, wall s")
    parser.add_argument("--timeout", type=float, help="wall s before the run is stopped")
    parser.add_argument(
        "--zenoh-config", type=Path, help="zenoh JSON5 config for every process (TLS, auth...)"
    )
    parser.add_argument(
        "--emitters", type=Path, help="JSON/TOML file of GNSS jammers and spoofers to start"
    )
    parser.add_argument(
        "--outsiders", type=Path, help="JSON/TOML schedule of keyless attackers to start"
    )
    parser.add_argument("--tls", action="store_true", help="mutual TLS and router ACLs (DIR/tls)")
    parser.add_argument(
        "--no-tls", action="store_true", help="plain TCP, even in containers (TLS by default)"
    )
    parser.add_argument("--json", action="store_true", help="print summary.json instead of a table")
    parser.add_argument("--containers", action="store_true", help="one container per drone")
    parser.add_argument("--faults", type=Path, help="JSON fault schedule (docs/deploy.md)")
    run_vehicle.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    if args.containers:
        from launcher.cli import run_containers  # it imports this module

        return run_containers.run(args)
    invoked = time.monotonic() - _process_age_s()
    manifest, truth = _load(args.mission)
    spec = with_vehicles(swarm_spec(args, manifest), args, manifest, truth)
    schedule = load_schedule(args.faults, manifest, runner="local") if args.faults else None
    _fresh_results(spec.log_dir)
    console = Console(stderr=True)
    watch = Watch(manifest, spec, invoked)
    try:
        with _signals_raise(), Supervisor() as supervisor:
            swarm = Swarm(spec, supervisor)
            watch.swarm = swarm
            if spec.vehicle is not None and spec.vehicle.sitl is not None:
                start_sitls(spec.vehicle.sitl, supervisor)  # idle until their drone connects
            swarm.start()
            _write_processes(args.mission, supervisor.children)
            if schedule is not None:
                watch.faults = Scheduler(schedule, LocalFaults(swarm))
                watch.faults.start()
            watch.run(_deadline_s(args, manifest, spec), ProgressView(console, manifest, spec))
    except Interrupted as stop:
        watch.ended = "interrupted"
        console.print(f"swarm run: {stop}: stopped every process")
        _finish(args, manifest, truth, watch, console)
        return 128 + stop.signo
    return _finish(args, manifest, truth, watch, console)


def swarm_spec(args: argparse.Namespace, manifest: Manifest) -> SwarmSpec:
    """What to start, from the flags; ConfigError names a bad one."""
    n = manifest.drones
    if not 0 <= args.zombies <= n:
        raise ConfigError(f"--zombies must be in [0, {n}]")
    if not 0 <= args.from_step < manifest.waypoints:
        raise ConfigError(f"--from-step must be in [0, {manifest.waypoints - 1}]")
    for flag, value in (("--time-scale", args.time_scale), ("--lease", args.lease)):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{flag} must be a positive number, got {value}")
    if args.start_wait is not None and not (
        math.isfinite(args.start_wait) and args.start_wait >= 0
    ):
        raise ConfigError(f"--start-wait must be a non-negative number, got {args.start_wait}")
    if args.timeout is not None and not 0 < args.timeout < math.inf:  # NaN too
        raise ConfigError(f"--timeout must be a positive number of seconds, got {args.timeout}")
    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        raise ConfigError(f"--zenoh-config {args.zenoh_config}: no such file")
    # `swarm deploy compose` builds its spec here too, and offers no deliberate loss.
    test_drop = getattr(args, "test_drop_fraction", 0.0)
    if not 0 <= test_drop < 1:  # also refuses NaN
        raise ConfigError(f"--test-drop-fraction must be in [0, 1), got {test_drop}")
    if args.emitters is not None and not args.emitters.is_file():
        raise ConfigError(f"--emitters {args.emitters}: no such file")
    emitters = () if args.emitters is None else load_emitters(args.emitters, manifest)
    outsiders_file = getattr(args, "outsiders", None)  # `swarm deploy compose` has none
    if outsiders_file is not None and not outsiders_file.is_file():
        raise ConfigError(f"--outsiders {outsiders_file}: no such file")
    outsiders = () if outsiders_file is None else load_outsiders(outsiders_file)
    tls_dir = mission_tls(args, manifest, emitters)
    picked = np.random.default_rng(args.seed).choice(n, size=args.zombies, replace=False)
    return SwarmSpec(
        manifest_path=args.mission / "manifest.json",
        clue_dir=args.mission / "clues",
        log_dir=args.mission / "results" / "logs",
        drones=n,
        zombies={DroneId(int(i)): args.strategy for i in sorted(picked)},
        from_step=args.from_step,
        topology=args.topology,
        transport=args.transport,
        time_scale=args.time_scale,
        start_wait_s=args.start_wait if args.start_wait is not None else _start_wait_s(args, n),
        lease_s=args.lease,
        seed=args.seed,
        zenoh_config=args.zenoh_config.resolve() if args.zenoh_config else None,
        emitters=emitters,
        outsiders=outsiders,
        test_drop_fraction=test_drop,
        tls_dir=tls_dir,
    )


def _start_wait_s(args: argparse.Namespace, n: int) -> float:
    """The drones' default roster wait: 30 + n/2 s; 120 + n/2 s in containers, which a
    loaded host was seen to start up to 97 s apart (a drone starts as soon as the whole
    roster is up, so a longer wait costs nothing when they come up together)."""
    return (120.0 if getattr(args, "containers", False) else 30.0) + n / 2


def mission_tls(
    args: argparse.Namespace,
    manifest: Manifest,
    emitters: tuple[rf.Emitter, ...],
    router_hosts: tuple[str, ...] = (),
) -> Path | None:
    """DIR/tls, with every certificate the run needs (issued if absent), when the run
    is under TLS: `--tls`, or containers unless `--no-tls`. None for plain TCP."""
    if args.tls and args.no_tls:
        raise ConfigError("--tls and --no-tls contradict each other")
    under_tls = args.tls or (args.containers and not args.no_tls)
    check_transport(args.transport, tls=under_tls, by_default=not args.tls)
    if args.no_tls or not (args.tls or args.containers):
        return None
    if args.topology == "peer":
        raise ConfigError("--tls needs the router (--topology router): it enforces the ACL")
    from launcher.deploy import pki  # cryptography: only for runs that issue certificates

    return pki.ensure(
        args.mission.resolve(),
        manifest.mission_id,
        manifest.drones,
        emitters=[e.emitter_id for e in emitters],
        router_hosts=router_hosts,
    ).resolve()


def with_vehicles(
    spec: SwarmSpec, args: argparse.Namespace, manifest: Manifest, truth: Truth
) -> SwarmSpec:
    """`spec` with the run's vehicles (`launcher.cli.run_vehicle`). An autopilot gets
    airborne before its drone joins the swarm, so unless told otherwise the drones
    also wait for each other as long as one may take to get airborne."""
    setup = run_vehicle.vehicle_setup(args, manifest, truth, args.mission)
    wait_s = spec.start_wait_s
    if setup.autopilot and args.start_wait is None:
        wait_s += setup.ready_timeout_s
    return dataclasses.replace(spec, vehicle=setup, start_wait_s=wait_s)


class Watch:
    """Follows the running swarm until every drone process is gone (or the deadline)."""

    def __init__(self, manifest: Manifest, spec: SwarmSpec, invoked: float) -> None:
        self.manifest, self.spec, self.invoked = manifest, spec, invoked
        self.swarm: Swarm | None = None
        self.tails = {
            DroneId(i): LogTail(spec.log_dir / f"drone-{i}.jsonl") for i in range(spec.drones)
        }
        self.startup_s: float | None = None
        self.ended = "exited"
        self.router_restarts = 0
        self.frozen: set[DroneId] = set()  # drones stopped (SIGSTOP) when the watch ended
        self.faults: Scheduler | None = None  # the --faults schedule, once started

    def log_of(self, child: Child) -> DroneLog | None:
        return None if child.drone is None else self.tails[child.drone].log

    @property
    def logs(self) -> dict[DroneId, DroneLog]:
        return {d: t.log for d, t in self.tails.items()}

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
        if self.faults is not None:
            honest = [t.log for d, t in self.tails.items() if d not in self.spec.zombies]
            self.faults.tick(swarm_progress([(g.step, g.phase, g.finished) for g in honest]))
        if self.swarm.tend() is not None:
            self.router_restarts += 1
        if self.startup_s is None and all(t.log.started for t in self.tails.values()):
            self.startup_s = time.monotonic() - self.invoked

    def _over(self) -> bool:
        assert self.swarm is not None
        gone = all(c.returncode is not None or c.frozen() for c in self.swarm.drones.values())
        return gone and not (self.faults is not None and self.faults.revives())

    def final(self) -> None:
        for tail in self.tails.values():
            tail.poll(final=True)


def _finish(
    args: argparse.Namespace, manifest: Manifest, truth: Truth, watch: Watch, console: Console
) -> int:
    watch.final()
    summary = run_summary(manifest, truth, watch, time.monotonic() - watch.invoked)
    results = args.mission / "results"
    lost = frozenset(DroneId(d) for d in summary["lost"])
    liars = frozenset(DroneId(d) for d in summary["liars"])
    tracks = {str(int(d)): [_rounded(t, *p) for t, p in log.track] for d, log in watch.logs.items()}
    drawing = plot.from_logs(manifest, truth, watch.logs, liars=liars, lost=lost)
    try:
        picture = save_results(
            results,
            summary,
            lambda path: plot.render(drawing, path),
            data={"tracks.json": tracks},
            command="swarm run",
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
    return 0 if summary["success"] else 1


def run_summary(manifest: Manifest, truth: Truth, watch: Watch, wall_s: float) -> dict[str, Any]:
    """summary.json: `launcher.results.report.summarize` plus the processes and timings."""
    assert watch.swarm is not None
    records, rejections = [], Counter[str]()
    for drone, child in sorted(watch.swarm.drones.items()):
        log = own_log(watch.tails[drone].log, drone, manifest.mission_id)
        lost = _lost(child, log, frozen=drone in watch.frozen)
        records.append(log.record(liar=drone in watch.spec.zombies, lost=lost))
        rejections.update(log.rejections)
    extra = {
        "mode": "run",
        "config": _config(watch.spec),
        "processes": [_process(c, watch.log_of(c)) for c in watch.swarm.children],
        "startup_s": watch.startup_s,
        "wall_time_s": wall_s,
        "mission_time_s": max((t.log.mission_time_s for t in watch.tails.values()), default=0.0),
        "router_restarts": watch.router_restarts,
        "faults": [] if watch.faults is None else watch.faults.report(),
        "outsider_attacks": outsider_reports(watch.spec.log_dir, watch.spec.outsiders),
        "tracks": track_summary(
            {d: t.log.track for d, t in watch.tails.items()},
            {d: t.log.vehicle_state for d, t in watch.tails.items()},
        ),
        "ended": watch.ended,
        "logs": str(watch.spec.log_dir),
    }
    summary = summarize(manifest, truth, records, rejections, extra)
    if summary["honest_total"] == 0 or watch.ended != "exited":
        # No honest survivor, or the run was cut short: nothing was shown to work.
        summary["success"] = False
        summary["outcome"] = "aborted" if watch.ended == "exited" else watch.ended
    return summary


def own_log(log: DroneLog, drone: DroneId, mission_id: str) -> DroneLog:
    """`log`, if it is drone `drone`'s log of this mission and that drone started; else
    an empty log of `drone` (it never flew, so it never finished). A process that ran
    with another drone's clue, or another mission's, must not count for this slot."""
    named_other = log.drone is not None and log.drone != drone
    other_mission = log.mission_id is not None and log.mission_id != mission_id
    if named_other or other_mission or (log.finished and not log.started):
        return DroneLog(drone=drone, path=log.path)
    log.drone = drone  # a log that never got its first line still names its drone
    return log


def _lost(child: Child, log: DroneLog, *, frozen: bool) -> bool:
    """Killed or frozen by someone other than the launcher: gone, neither honest nor liar.

    A drone the launcher itself had to stop (deadline, Ctrl-C) is not lost: it simply
    did not finish, which fails the mission."""
    if log.finished:
        return False
    if frozen:
        return True  # SIGSTOPped: its peers dropped it when its lease ran out
    code = child.returncode
    return not child.stopped_by_us and code is not None and (code < 0 or code >= 128)


def _process(child: Child, log: DroneLog | None) -> dict[str, Any]:
    return {
        "name": child.name,
        "role": child.role,
        "drone": None if child.drone is None else int(child.drone),
        "pid": child.pid,
        "exit_code": child.returncode,
        "exit_reason": None if log is None else log.exit_reason,
        "stopped_by_launcher": child.stopped_by_us,
        "output": str(child.out_path),
    }


def _config(spec: SwarmSpec) -> dict[str, Any]:
    strategies = sorted(set(spec.zombies.values()))
    return {
        "zombies": len(spec.zombies),
        "strategy": strategies[0] if strategies else None,
        "from_step": spec.from_step,
        "topology": spec.topology,
        "transport": spec.transport,
        "time_scale": spec.time_scale,
        "seed": spec.seed,
        "emitters": [to_mapping(e) for e in spec.emitters],
        **(spec.vehicle or VehicleSetup()).describe(),
    }


def _deadline_s(args: argparse.Namespace, manifest: Manifest, spec: SwarmSpec) -> float:
    """The worst case the manifest's deadlines allow, in wall seconds (or --timeout)."""
    if args.timeout is not None:
        return float(args.timeout)
    t = manifest.timing
    attempt = t.measure_window_s + t.commit_timeout_s + t.reveal_timeout_s
    attempt += t.decide_timeout_s + t.retry_hold_s
    per_step = t.fly_timeout_s + attempt * (t.max_retries + 1)
    airborne_s = spec.vehicle.ready_timeout_s if spec.vehicle and spec.vehicle.autopilot else 0.0
    wait_s = spec.start_wait_s + airborne_s + DEADLINE_MARGIN_S
    return per_step * manifest.waypoints / spec.time_scale + wait_s


def _load(directory: Path) -> tuple[Manifest, Truth]:
    """The mission, every clue checked (`launcher.mission_dir`): a bad file is refused
    (exit 2) before anything starts."""
    mission = load_mission_dir(directory)
    return mission.manifest, mission.truth


def _fresh_results(log_dir: Path) -> None:
    """Remove a previous run's results: logs are appended to, and a stale summary or
    process list must never be mistaken for this run's."""
    check_writable(log_dir, "results directory")  # exit 2 now, not a lost run later
    try:
        for old in log_dir.iterdir():
            if old.suffix in (".jsonl", ".out"):
                old.unlink()
        for name in STALE_RESULTS:
            (log_dir.parent / name).unlink(missing_ok=True)
    except OSError as err:
        raise ConfigError(f"results directory {log_dir}: {err.strerror or err}") from None


def _write_processes(mission: Path, children: list[Child]) -> None:
    path = mission / "results" / "processes.json"
    try:
        write_json_atomic(path, [{**_process(c, None), "argv": c.argv} for c in children])
    except OSError as err:  # a full disk: stop the run (exit 1) rather than fly blind
        raise ResultsNotSavedError(f"cannot write {path}: {err.strerror or err}") from None


@contextmanager
def _signals_raise() -> Iterator[None]:
    """SIGINT and SIGTERM become `Interrupted`, so the supervisor's exit stops everything."""

    def on_signal(signo: int, frame: FrameType | None) -> None:
        raise Interrupted(signo)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for signo, handler in previous.items():
            signal.signal(signo, handler)


def _process_age_s() -> float:
    """How long ago this process started (so start-up time includes interpreter start)."""
    try:
        ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return max(0.0, uptime - ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return 0.0


def _rounded(*values: float) -> list[float]:
    """Millimetres and milliseconds: a track file need not carry float noise."""
    return [round(v, 3) for v in values]
