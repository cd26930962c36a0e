"""`swarm-adversary`: attacks on a running swarm.

    swarm-adversary zombie --manifest DIR/manifest.json --clue DIR/clues/drone-<i>.json
                           --strategy NAME [--from-step S] [--coalition 3,5] [--seed N]
                           [every `swarmd` flag: --zenoh-connect, --log, --time-scale, ...]
    swarm-adversary emitter --manifest DIR/manifest.json --kind jam|spoof --id NAME
                            --pos E,N[,U] --range M [--drift DE,DN[,DU] --max M]
                            [--for S] [--period S] [--credential FILE]
                            [--zenoh-connect ENDPOINT ...] [--tls DIR]
    swarm-adversary outsider sniff|replay|forge|garbage|flood|impersonate|rf
                             --manifest DIR/manifest.json [--for S] [--rate HZ]
                             [--start-after S] [--stats FILE] [--out FILE] [--stolen-clue FILE]
                             [--zenoh-connect ENDPOINT ...]

`zombie` is a compromised insider: the real drone daemon (`swarmd.daemon.Daemon`)
with its real clue and key, whose outgoing messages pass through a lying behaviour
(`adversary.zombie.ZombieHook`). `--coalition` lists every colluding zombie of the
run (this one included); they agree on their lie over Zenoh. Exit codes are the
daemon's: 0 finished, 1 aborted, 2 bad usage or input, 128 + N after signal N.

`emitter` is a GNSS jammer or spoofer (`adversary.emitter`): no drone key, acting on
the drones' receivers through the simulated RF environment. Drones let it act only
with `--credential FILE`, the authorisation `swarm run` issues for each emitter it
launches (`swarmd.rfauth`); without one it is what an outsider can start, and is
refused. It switches itself off before it exits: 0 after `--for` seconds, 128 + N
after signal N.
Under `--tls DIR` it presents DIR/emitter-<id>.pem, which the router's ACL lets put
on its own RF key alone. A zombie's `--tls` is swarmd's: the drone's own certificate.

`outsider` is an attacker with no key and no certificate (`adversary.outsider`): it
sniffs, replays, forges, sends garbage, floods, impersonates or fakes emitters. Exit:
0 after `--for` seconds, 128 + N after signal N, 1 if refused at connect, 2 bad usage.
"""

from __future__ import annotations

import argparse
import math
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np

import swarmd.without_openssl  # noqa: F401 - before numpy.random imports hashlib
from adversary import outsider
from adversary.behaviours import BEHAVIOURS, Coalition
from adversary.emitter import broadcast, check_emitter, forged_credential
from adversary.zombie import ZombieHook
from swarmd import cli as swarmd_cli
from swarmd.config import comma_floats
from swarmd.core.messages import DroneId
from swarmd.daemon import EXIT_CRASHED
from swarmd.errors import ConfigError, SwarmError
from swarmd.mission import Clue, Manifest, load_clue, load_manifest, protocol_params
from swarmd.rfauth import Credential, load_credential
from swarmd.rfenv import EMITTER_TTL_S
from swarmd.transport import keys, tls
from swarmd.transport.session_config import zenoh_config
from swarmd.transport.zenoh_bus import publisher_session
from swarmd.vehicle import rf

EXIT_USAGE = 2


def build_parser() -> argparse.ArgumentParser:
    parser = swarmd_cli.StrictParser(
        prog="swarm-adversary", description="attacks on a geoswarm swarm"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    zombie = sub.add_parser(
        "zombie",
        help="a compromised insider: the real daemon with a lying behaviour",
        description="Run a zombie drone. Every swarmd flag is accepted as well.",
    )
    zombie.add_argument("--strategy", required=True, choices=sorted(BEHAVIOURS))
    zombie.add_argument("--from-step", type=int, default=0, help="first step at which it lies")
    zombie.add_argument(
        "--coalition", help="comma-separated ids of every colluding zombie (default: alone)"
    )
    zombie.add_argument("--seed", type=int, help="the coalition's RNG seed (default: random)")
    emitter = sub.add_parser(
        "emitter",
        help="a GNSS jammer or spoofer acting on the drones' receivers",
        description="Run a GNSS jammer or spoofer until --for runs out or a signal.",
    )
    emitter.add_argument("--manifest", type=Path, required=True, help="the mission's manifest")
    emitter.add_argument("--kind", required=True, choices=rf.KINDS)
    emitter.add_argument("--id", dest="emitter_id", required=True, help="a name, e.g. jam-1")
    emitter.add_argument(
        "--pos", required=True, help="ENU metres, e.g. --pos=-120,40 (the '=' lets it start with -)"
    )
    emitter.add_argument("--range", dest="range_m", type=float, required=True, help="metres")
    emitter.add_argument(
        "--drift", help="spoof: m/s (ENU) at which it pulls a captive away, e.g. --drift=-2,0"
    )
    emitter.add_argument(
        "--max", dest="max_offset_m", type=float, default=0.0, help="spoof: offset cap, m"
    )
    emitter.add_argument("--for", dest="duration_s", type=float, help="wall s, then off")
    emitter.add_argument("--period", type=float, default=0.25, help="wall s between repeats")
    emitter.add_argument(
        "--credential",
        type=Path,
        metavar="FILE",
        help="the launcher's authorisation and this emitter's key (without: self-signed,"
        " which drones refuse)",
    )
    emitter.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT")
    emitter.add_argument("--mode", choices=("client", "peer"), default="client")
    emitter.add_argument("--no-multicast", action="store_true")
    emitter.add_argument("--zenoh-config", type=Path, help="zenoh JSON5 config; its keys win")
    emitter.add_argument(
        "--tls", type=Path, metavar="DIR", help="mutual TLS with DIR/ca.pem, DIR/emitter-<id>.*"
    )
    outsider.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse, validate and run; returns the exit code (see the module docstring)."""
    try:
        own, rest = build_parser().parse_known_args(argv)
        if own.command == "emitter":
            if rest:
                raise ConfigError(f"unrecognized arguments: {' '.join(rest)}")
            return run_emitter(own)
        if own.command == "outsider":
            if rest:
                raise ConfigError(f"unrecognized arguments: {' '.join(rest)}")
            return outsider.main(own)
        daemon_args = swarmd_cli.build_parser().parse_args(rest)
        swarmd_cli.check_args(daemon_args)
        manifest = load_manifest(daemon_args.manifest)
        clue = load_clue(daemon_args.clue, manifest)
        hook = build_hook(manifest, clue, own)
        return run_zombie(daemon_args, manifest, clue, hook)
    except SwarmError as err:
        print(f"swarm-adversary: error: {err}", file=sys.stderr)
        return EXIT_USAGE


def build_hook(manifest: Manifest, clue: Clue, own: argparse.Namespace) -> ZombieHook:
    """The lying hook for drone `clue.drone_id`, from the zombie's own flags."""
    me = DroneId(clue.drone_id)
    if not 0 <= own.from_step < manifest.waypoints:
        raise ConfigError(f"--from-step must be in [0, {manifest.waypoints - 1}]")
    members = _coalition(own.coalition, manifest.drones) | {me}
    seed = own.seed if own.seed is not None else swarmd_cli.random_seed()
    coalition = Coalition(
        frozenset(members),
        protocol_params(manifest),
        own.strategy,
        own.from_step,
        np.random.default_rng(seed),
    )
    return ZombieHook.build(me, BEHAVIOURS[own.strategy](me, coalition))


def run_zombie(args: argparse.Namespace, manifest: Manifest, clue: Clue, hook: ZombieHook) -> int:
    """`swarmd`'s own run (the real daemon), with the hook and the coalition channel."""
    try:
        return swarmd_cli.run_drone(
            args, manifest, clue, outgoing=hook, extra_subscriptions=[hook.subscription]
        )
    except SwarmError:
        raise
    except Exception:
        traceback.print_exc()  # our own bug: loud, with the daemon's crash code
        return EXIT_CRASHED


def run_emitter(args: argparse.Namespace) -> int:
    """Check the flags, then broadcast until done; the exit code (see the module doc)."""
    for flag, value in (("--period", args.period), ("--for", args.duration_s)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{flag} must be a positive number of seconds, got {value}")
    if args.period > EMITTER_TTL_S / 3:  # drones switch off an emitter not heard for the TTL
        raise ConfigError(f"--period must be at most {EMITTER_TTL_S / 3:g} s, got {args.period}")
    if not args.manifest.is_file():
        raise ConfigError(f"--manifest {args.manifest}: no such file")
    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        raise ConfigError(f"--zenoh-config {args.zenoh_config}: no such file")
    manifest = load_manifest(args.manifest)
    drift = () if args.drift is None else comma_floats("--drift", args.drift, manifest.dim)
    kind: Literal["jam", "spoof"] = "jam" if args.kind == "jam" else "spoof"
    emitter = check_emitter(
        rf.Emitter(
            args.emitter_id,
            kind,
            comma_floats("--pos", args.pos, manifest.dim),
            args.range_m,
            drift_enu_m_s=drift,
            max_offset_m=args.max_offset_m,
        ),
        manifest,
    )
    credential = _emitter_credential(args.credential, manifest.mission_id, emitter)
    config = zenoh_config(
        args.mode,
        connect=args.zenoh_connect,
        config_file=args.zenoh_config,
        multicast=False if args.no_multicast else None,
        tls_files=_emitter_tls(args.tls, emitter.emitter_id, manifest.mission_id),
    )
    with publisher_session(config) as put:
        signals = swarmd_cli.catch_signals()
        broadcast(
            put,
            keys.gnss_emitter(manifest.mission_id, emitter.emitter_id),
            emitter,
            credential=credential,
            period_s=args.period,
            duration_s=args.duration_s,
            should_stop=lambda: bool(signals),
        )
    return 128 + signals[0] if signals else 0


def _emitter_credential(path: Path | None, mission_id: str, emitter: rf.Emitter) -> Credential:
    """The emitter's credential; without one, a self-signed one (an outsider's)."""
    if path is None:
        print(
            "swarm-adversary: warning: no --credential: the authorisation is self-signed and"
            " drones refuse it",
            file=sys.stderr,
        )
        return forged_credential(mission_id, emitter)
    if not path.is_file():
        raise ConfigError(f"--credential {path}: no such file")
    return load_credential(path, mission_id, emitter.emitter_id)


def _emitter_tls(tls_dir: Path | None, emitter_id: str, mission_id: str) -> tls.TLSFiles | None:
    if tls_dir is None:
        return None
    return tls.identity(tls_dir, tls.emitter_name(emitter_id), mission_id=mission_id)


def _coalition(text: str | None, drones: int) -> set[DroneId]:
    if not text:
        return set()
    try:
        ids = {DroneId(int(x)) for x in text.split(",") if x.strip()}
    except ValueError:
        raise ConfigError(f"--coalition must be comma-separated drone ids, got {text!r}") from None
    bad = sorted(i for i in ids if not 0 <= i < drones)
    if bad:
        raise ConfigError(f"--coalition: {bad} not in the roster 0..{drones - 1}")
    return ids


if __name__ == "__main__":
    sys.exit(main())
