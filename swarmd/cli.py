"""`swarmd`: one drone, one process.

    swarmd --manifest DIR/manifest.json --clue DIR/clues/drone-<i>.json
           [--zenoh-connect ENDPOINT ...] [--zenoh-listen ENDPOINT] [--mode client|peer]
           [--no-multicast] [--zenoh-config FILE] [--vehicle kinematic|ardupilot]
           [--mavlink URL] [--on-finish land|rtl|hold] [--altitude-m M] [--ready-timeout S]
           [--log FILE] [--time-scale X] [--start-wait S] [--lease S] [--gcs udpout:HOST:PORT]
           [--tls DIR]

With `--tls DIR` (the mission's tls/ directory, `swarm deploy certs`) every link is
mutual TLS with the drone's own certificate DIR/drone-<i>.pem (`swarmd.transport.tls`).

With an autopilot (`--vehicle ardupilot --mavlink URL`) the vehicle is connected,
armed and airborne before the drone joins the bus (`swarmd.vehicle.autopilot`), and
on every way out, the mission's end included, it does what `--on-finish` says.
With `--gcs` the drone also sends MAVLink telemetry of its own (`swarmd.gcs`).

Exit codes: 0 the mission finished; 1 it aborted (no decision within the retry
budget); 2 bad usage or input (one line on stderr); 128 + N after signal N (130 for
SIGINT, 143 for SIGTERM), having closed the session; 70 our own bug (traceback on
stderr). Start it as a fresh process (the launcher spawns, never forks): a Zenoh
session must not cross a fork.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import signal
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from types import FrameType

import swarmd.without_openssl  # noqa: F401 - before anything imports hashlib
from swarmd.core.messages import DroneId
from swarmd.crypto import PairwiseMacs, Signer
from swarmd.daemon import EXIT_CRASHED, Daemon, DaemonConfig
from swarmd.disclosure import PositionDisclosure
from swarmd.errors import ConfigError, SwarmError
from swarmd.eventlog import EventLog
from swarmd.hooks import OutgoingHook
from swarmd.intake import DeliberateLoss
from swarmd.mission import Clue, Manifest, load_clue, load_manifest
from swarmd.observers import DroneObservers, check_gcs_url
from swarmd.screen import Screen
from swarmd.transport import keys, tls
from swarmd.transport.session_config import DEFAULT_LEASE_S, zenoh_config
from swarmd.transport.zenoh_bus import ZenohBus
from swarmd.vehicle import kinematic as _kinematic  # noqa: F401 - registers 'kinematic'
from swarmd.vehicle.autopilot import ON_FINISH, AutopilotOptions, AutopilotVehicle
from swarmd.vehicle.base import VEHICLES, VehicleSpec, make_vehicle, spec_for

EXIT_USAGE = 2


class StrictParser(argparse.ArgumentParser):
    """argparse whose errors become SwarmErrors (one line, exit 2) instead of exits."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise ConfigError(message)


def build_parser() -> argparse.ArgumentParser:
    p = StrictParser(prog="swarmd", description="one geoswarm drone")
    p.add_argument("--manifest", type=Path, required=True, help="the mission's manifest.json")
    p.add_argument("--clue", type=Path, required=True, help="this drone's clues/drone-<i>.json")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--mode", choices=("client", "peer"), default="client", help="zenoh mode")
    p.add_argument("--no-multicast", action="store_true", help="disable multicast scouting")
    p.add_argument(
        "--zenoh-config", type=Path, help="zenoh JSON5 config (TLS, auth...); its keys win"
    )
    p.add_argument(
        "--tls", type=Path, metavar="DIR", help="mutual TLS with DIR/ca.pem, DIR/drone-<i>.*"
    )
    p.add_argument("--vehicle", default="kinematic", help="vehicle backend")
    p.add_argument("--mavlink", metavar="URL", help="the autopilot's pymavlink connection")
    p.add_argument("--on-finish", choices=ON_FINISH, default="land", help="at the end")
    p.add_argument(
        "--altitude-m", type=float, default=20.0, help="above home: take-off and 2-D missions"
    )
    p.add_argument(
        "--ready-timeout", type=float, default=180.0, help="wall s to get the vehicle airborne"
    )
    p.add_argument("--log", type=Path, help="JSON-lines event log to append to")
    p.add_argument("--time-scale", type=float, default=1.0, help="mission s per wall s")
    p.add_argument(
        "--start-wait", type=float, default=30.0, help="wall s to wait for the whole roster"
    )
    p.add_argument("--lease", type=float, default=DEFAULT_LEASE_S, help="zenoh link lease, s")
    p.add_argument("--gcs", metavar="URL", help="MAVLink telemetry out: udpout:HOST:PORT")
    p.add_argument(
        "--test-drop-fraction",
        type=float,
        default=0.0,
        metavar="P",
        help="test aid: lose this seeded fraction of received protocol frames",
    )
    p.add_argument("--test-drop-seed", type=int, default=0, help="seeds --test-drop-fraction")
    return p


def main(argv: Sequence[str] | None = None, outgoing: OutgoingHook | None = None) -> int:
    """Run one drone; returns the exit code (see the module docstring).

    `outgoing` is for `adversary.zombie`, which runs this same entry point with a hook."""
    try:
        args = build_parser().parse_args(argv)
        check_args(args)
        manifest = load_manifest(args.manifest)
        clue = load_clue(args.clue, manifest)
        return run_drone(args, manifest, clue, outgoing=outgoing)
    except SwarmError as err:
        print(f"swarmd: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except Exception:
        traceback.print_exc()
        return EXIT_CRASHED


def check_args(args: argparse.Namespace) -> None:
    """Refuse bad swarmd flags with a ConfigError (shared with `swarm-adversary zombie`)."""
    for flag, value in (("--time-scale", args.time_scale), ("--lease", args.lease)):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{flag} must be a positive number, got {value}")
    if not (math.isfinite(args.start_wait) and args.start_wait >= 0):
        raise ConfigError(f"--start-wait must be a non-negative number, got {args.start_wait}")
    if args.vehicle not in VEHICLES:
        known = ", ".join(sorted(VEHICLES))
        raise ConfigError(f"--vehicle: unknown backend {args.vehicle!r} (known: {known})")
    if (args.vehicle == "ardupilot") != (args.mavlink is not None):
        raise ConfigError("--vehicle ardupilot and --mavlink URL go together")
    if args.mavlink is not None:
        autopilot_options(args)  # ConfigError for a bad URL, altitude or timeout
    for flag, path in (("--manifest", args.manifest), ("--clue", args.clue)):
        if not path.is_file():
            raise ConfigError(f"{flag} {path}: no such file")
    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        raise ConfigError(f"--zenoh-config {args.zenoh_config}: no such file")
    if args.tls is not None and args.mode != "client":
        # A drone's certificate is a client's (only the router's may serve), and the
        # router is where the ACL holds.
        raise ConfigError("--tls needs --mode client: the mission's router enforces its ACL")
    if args.gcs is not None:
        check_gcs_url(args.gcs)
    deliberate_loss(args)  # a fraction outside [0, 1) is refused before anything starts
    if args.log is not None and not args.log.parent.is_dir():
        raise ConfigError(f"--log {args.log}: directory {args.log.parent} does not exist")


def run_drone(
    args: argparse.Namespace,
    manifest: Manifest,
    clue: Clue,
    *,
    outgoing: OutgoingHook | None = None,
    extra_subscriptions: Sequence[str] = (),
) -> int:
    """Open the bus, run the daemon until it exits, close everything; the exit code.

    `args` are this parser's; a zombie passes its hook and the coalition's key
    expression in `extra_subscriptions` (its samples reach `outgoing.observe`)."""
    me = DroneId(clue.drone_id)
    tls_files = None
    if args.tls is not None:  # checked before anything starts: one line, exit 2
        tls_files = tls.identity(args.tls, tls.drone_name(me), mission_id=manifest.mission_id)
    vehicle = make_vehicle(args.vehicle, vehicle_spec(args, manifest, clue.drone_id))
    config = zenoh_config(
        args.mode,
        connect=args.zenoh_connect,
        listen=args.zenoh_listen,
        config_file=args.zenoh_config,
        lease_s=args.lease,
        multicast=False if args.no_multicast else None,
        tls_files=tls_files,
    )
    log = EventLog(args.log, clue.drone_id)
    # Telemetry and the GCS show one position, withheld until each step's Reveal.
    disclosure = PositionDisclosure(vehicle, manifest.waypoints)
    observers = DroneObservers.open(
        me, vehicle, log, manifest.origin, args.gcs, disclosure=disclosure
    )
    autopilot = vehicle if isinstance(vehicle, AutopilotVehicle) else None
    try:
        if autopilot is not None:
            # Airborne before we join: our liveliness token then means "ready to fly".
            caught = catch_signals()  # landing on a signal needs the process alive
            if not autopilot.prepare(args.ready_timeout, observers.watch(lambda: bool(caught))):
                return 128 + caught[0]
        subscriptions = [keys.all_messages(manifest.mission_id)]
        subscriptions += [keys.all_gnss_emitters(manifest.mission_id), *extra_subscriptions]
        bus = ZenohBus.open(
            config,
            manifest.mission_id,
            me,
            subscriptions,
            open_timeout_s=args.start_wait,
            screen=drone_screen(manifest, clue),
        )
        # Only now (for a kinematic drone): a signal while the session is still opening
        # just ends the process, which has nothing to close yet (and should not sit out
        # the open timeout).
        signals = caught if autopilot is not None else catch_signals()
        try:
            daemon = Daemon(
                manifest,
                clue,
                bus,
                vehicle,
                log,
                config=DaemonConfig(
                    time_scale=args.time_scale,
                    start_wait_s=args.start_wait,
                    test_drop=deliberate_loss(args),
                ),
                outgoing=outgoing,
                on_action=observers.on_action,
                on_telemetry=observers.on_telemetry,
                disclosure=disclosure,
            )
            return daemon.run(lambda: signals[0] if signals else None).code
        finally:
            bus.close()
    finally:
        if autopilot is not None:
            autopilot.finish()  # land, rtl or hold, unless a pilot is in charge
            autopilot.close()
        observers.on_telemetry(None)  # the end: the on-finish state, the last position
        observers.close()
        log.close()


def drone_screen(manifest: Manifest, clue: Clue) -> Screen:
    """The screen every sample passes on the bus's reader threads (`swarmd.screen`)."""
    me, mission = clue.drone_id, manifest.mission_id
    macs = PairwiseMacs(Signer.from_hex(clue.private_key), manifest.drone_keys, me, mission)
    return Screen(mission, macs)


def deliberate_loss(args: argparse.Namespace) -> DeliberateLoss | None:
    """The deliberate loss `--test-drop-fraction` asks for (None: none, the default)."""
    if args.test_drop_fraction == 0:
        return None
    return DeliberateLoss(args.test_drop_fraction, args.test_drop_seed)


def autopilot_options(args: argparse.Namespace) -> AutopilotOptions:
    """The autopilot flags as options; ConfigError (from the options) if one is bad."""
    if not (math.isfinite(args.ready_timeout) and args.ready_timeout > 0):
        raise ConfigError(f"--ready-timeout must be a positive number, got {args.ready_timeout}")
    return AutopilotOptions(
        url=args.mavlink,
        on_finish=args.on_finish,
        altitude_m=args.altitude_m,
        ready_timeout_s=args.ready_timeout,
    )


def vehicle_spec(args: argparse.Namespace, manifest: Manifest, drone: int) -> VehicleSpec:
    """The vehicle spec from the manifest, with the origin and the autopilot's options
    for an autopilot backend."""
    spec = spec_for(manifest, drone, random_seed())
    if args.mavlink is None:
        return spec
    return dataclasses.replace(spec, origin=manifest.origin, autopilot=autopilot_options(args))


def catch_signals() -> list[int]:
    """SIGINT and SIGTERM only append to the returned list; the loop sees it and exits."""
    caught: list[int] = []

    def on_signal(signo: int, frame: FrameType | None) -> None:
        caught.append(signo)  # no lock, no I/O: safe whatever the main thread was doing

    for signo in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signo, on_signal)
    return caught


def random_seed() -> int:
    """A fresh 63-bit seed from the OS, for what nobody needs to reproduce (a vehicle's
    noise, a coalition's lies); not through `secrets`, which would bring in OpenSSL."""
    return int.from_bytes(os.urandom(8)) >> 1


if __name__ == "__main__":
    sys.exit(main())
