"""`swarm-adversary outsider MODE`: an attacker with no key and no certificate.

Anyone who can reach a router can try this. It knows what is public (the manifest:
mission id, roster, the drones' public keys) and what it hears; unless it is given a
stolen clue (`--stolen-clue`), it holds no key the mission knows. Modes:

  sniff        subscribe to `geoswarm/**` and every liveliness token; one JSON line per
               sample (`adversary.eavesdrop`) to --out (default stdout), and the tally,
               leaks before reveal included, in the stats
  replay       re-publish every protocol frame it hears at once (the same step), and old
               frames later, on their own keys and on the current step's
  forge        well-formed messages of every phase claiming real drones' ids, signed
               with its own key (with --stolen-clue, the stolen drone's)
  garbage      random bytes and frame-shaped msgpack on protocol, RF and telemetry keys
  flood        --rate messages per second (default 2 x 10^4) on protocol and RF keys,
               and liveliness tokens declared and dropped, for --for seconds
  impersonate  liveliness tokens with a real drone's id (--victim) and ids outside the
               roster, held until it stops
  rf           fake emitters: a jammer and a spoofer of range 10^9 m at the origin, and
               distinct harmless emitters at --rate (the emitter-table flood)

It waits --start-after seconds (listening), attacks for --for seconds (default: until
a signal), then writes its stats (JSON: what it sent, the rate it achieved, what
it heard) to --stats or, without it, one line to stderr. The rate is paced against
the clock and measured: `achieved_hz` is what was put, not what was asked.

Exit: 0 after --for, 128 + N after signal N, 70 on our own bug (a traceback; the
stats say `crashed`), 1 if it could not connect within
CONNECT_TIMEOUT_S (refused, e.g. by a TLS router: the stats say `connected: false` and
why; 1 even if a signal ended its retries), 2 bad usage or input.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import zenoh

from adversary import outsider_payloads as pay
from adversary.outsider_attack import Outsider, Stats, target_of
from adversary.outsider_schedule import FAMILIES, MODES, Attack, check_attack, with_defaults
from swarmd import cli as swarmd_cli
from swarmd.config import write_json_atomic
from swarmd.core.messages import DroneId
from swarmd.crypto import Signer
from swarmd.daemon import EXIT_CRASHED
from swarmd.errors import ConfigError, TransportError
from swarmd.mission import load_clue, load_manifest
from swarmd.transport.session_config import tls_client_config, zenoh_config

EXIT_REFUSED = 1
CONNECT_TIMEOUT_S = 2.0  # a router that is up refuses at once; this is for one starting


def add_parser(sub: Any) -> None:
    """The `outsider` subcommand of `swarm-adversary` (adversary/cli.py)."""
    p = sub.add_parser(
        "outsider",
        help="an attacker with no key: sniff, replay, forge, garbage, flood, impersonate, rf",
        description="Attack a running swarm from outside (see adversary/outsider.py).",
    )
    p.add_argument("attack", choices=MODES, metavar="MODE", help=", ".join(MODES))
    p.add_argument("--manifest", type=Path, required=True, help="the mission's manifest")
    p.add_argument("--name", default="", help="names its stats (default: the mode)")
    p.add_argument("--start-after", type=float, default=0.0, help="wall s listening first")
    p.add_argument("--for", dest="for_s", type=float, help="wall s of attack (default: forever)")
    p.add_argument("--rate", type=float, help="messages per second (default per mode)")
    p.add_argument("--keys", help=f"comma-separated key families: {', '.join(FAMILIES)}")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--victim", type=int, help="impersonate: the real drone's id (default 0)")
    p.add_argument("--stolen-clue", type=Path, help="forge: sign as this clue's drone")
    p.add_argument("--out", type=Path, help="sniff: JSON lines here (default stdout)")
    p.add_argument("--stats", type=Path, help="the stats JSON here (default: stderr)")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--mode", choices=("client", "peer"), default="client", help="zenoh mode")
    p.add_argument("--no-multicast", action="store_true")
    p.add_argument("--zenoh-config", type=Path, help="zenoh JSON5 config; its keys win")
    p.add_argument("--tls-ca", type=Path, help="dial over TLS trusting this CA (it is public)")
    p.add_argument("--tls-cert", type=Path, help="with --tls-key: a (stolen) certificate")
    p.add_argument("--tls-key", type=Path, help="the private key of --tls-cert")


def attack_of(args: argparse.Namespace) -> Attack:
    """The checked `Attack` the flags describe; ConfigError naming a bad one."""
    families = tuple(k for k in (args.keys or "").split(",") if k)
    attack = Attack(
        args.attack, args.name, args.start_after, args.for_s, args.rate, families, args.seed
    )
    return check_attack(attack)


def main(args: argparse.Namespace) -> int:
    """Run one outsider from its parsed flags; the exit code (see the module doc)."""
    attack = attack_of(args)
    _check_mode_flags(args)
    if args.stats is not None and not _writable_dir(args.stats.parent):
        raise ConfigError(f"--stats {args.stats}: its directory is missing or not writable")
    if not args.manifest.is_file():
        raise ConfigError(f"--manifest {args.manifest}: no such file")
    manifest = load_manifest(args.manifest)
    victim = DroneId(0 if args.victim is None else args.victim)
    if not 0 <= victim < manifest.drones:
        raise ConfigError(f"--victim must be a drone id in [0, {manifest.drones - 1}]")
    signer, stolen = Signer.generate(), None
    if args.stolen_clue is not None:
        clue = load_clue(args.stolen_clue, manifest)
        signer, stolen = Signer.from_hex(clue.private_key), DroneId(clue.drone_id)
    config = _config(args)
    stats = Stats(with_defaults(attack))
    signals = swarmd_cli.catch_signals()
    with _records(args.out if attack.mode == "sniff" else None) as out:
        try:
            session = _open(config, lambda: bool(signals))
        except TransportError as err:
            stats.refused = str(err)
            _write_stats(stats, args.stats)
            return EXIT_REFUSED  # even if a signal cut the retries short: it never got in
        stats.connected = True
        forger = pay.Forger(target_of(manifest), signer, stolen)
        try:
            outsider = Outsider(
                session, manifest, attack, stats=stats, forger=forger, out=out, victim=victim
            )
            outsider.run(lambda: bool(signals))
        except Exception:
            traceback.print_exc()  # our own bug: loud, with the daemon's crash code
            stats.extra["crashed"] = True
            _write_stats(stats, args.stats)
            return EXIT_CRASHED
        finally:
            session.close()  # type: ignore[no-untyped-call]
    _write_stats(stats, args.stats)
    return 128 + signals[0] if signals else 0


# The flags only one mode uses, refused with any other (a flag that would be ignored).
_MODE_FLAGS = (
    ("--stolen-clue", "stolen_clue", "forge"),
    ("--out", "out", "sniff"),
    ("--victim", "victim", "impersonate"),
)


def _writable_dir(path: Path) -> bool:
    return path.is_dir() and os.access(path, os.W_OK)


def _check_mode_flags(args: argparse.Namespace) -> None:
    for flag, dest, mode in _MODE_FLAGS:
        if getattr(args, dest) is not None and args.attack != mode:
            raise ConfigError(f"{flag} is for {mode} only, not {args.attack}")


def _config(args: argparse.Namespace) -> zenoh.Config:
    """The session's config: plain, or TLS with whatever certificate it has (none, or a
    stolen one, passed to zenoh unchecked: an attacker tries what it holds)."""
    if (args.tls_cert is None) != (args.tls_key is None):
        raise ConfigError("--tls-cert and --tls-key go together")
    if args.tls_ca is None:
        if args.tls_cert is not None:
            raise ConfigError("--tls-cert needs --tls-ca")
        return zenoh_config(
            args.mode,
            connect=args.zenoh_connect,
            config_file=args.zenoh_config,
            multicast=False if args.no_multicast else None,
        )
    if args.mode != "client" or args.zenoh_config is not None:
        raise ConfigError("--tls-ca dials as a client, with no --zenoh-config")
    for path in (args.tls_ca, args.tls_cert, args.tls_key):
        if path is not None and not path.is_file():
            raise ConfigError(f"{path}: no such file")
    return tls_client_config(
        args.tls_ca, args.tls_cert, args.tls_key, args.zenoh_connect, check=False
    )


def _open(config: zenoh.Config, should_stop: Callable[[], bool]) -> zenoh.Session:
    """A session, retried for CONNECT_TIMEOUT_S; TransportError (refused) after that."""
    deadline = time.monotonic() + CONNECT_TIMEOUT_S
    while True:
        try:
            return zenoh.open(config)
        except zenoh.ZError as err:
            if time.monotonic() >= deadline or should_stop():
                raise TransportError(f"cannot connect: {err}") from None
            time.sleep(0.2)


@contextlib.contextmanager
def _records(path: Path | None) -> Iterator[IO[str] | None]:
    if path is None:
        yield sys.stdout
        return
    try:
        handle = path.open("w", encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"--out {path}: cannot write ({err.strerror})") from None
    with handle:
        yield handle


def _write_stats(stats: Stats, path: Path | None) -> None:
    document = stats.as_json()
    if path is None:
        print(json.dumps(document), file=sys.stderr)
    else:
        write_json_atomic(path, document)
