"""`swarm deploy build` and `swarm deploy compose DIR`: the image and the compose file.

    swarm deploy build [--rebuild] [--base IMAGE] [--json]
    swarm deploy compose DIR [--zombies F --strategy S --emitters FILE --faults FILE]
                             [--out FILE] [--image TAG] [--no-tls] [--transport tcp|udp]
                             [flags of `swarm run`]
    swarm deploy certs DIR [--emitters FILE] [--observer NAME ...] [--router-host HOST ...]
                           [--days N]

`build` makes `geoswarm:<version>` (launcher.deploy.image): from a registry's
Python base where one answers, else from a debootstrapped Debian base that it builds
once and caches (`--rebuild` builds the base again). It prints which base it used,
how long it took and the image's size.

`compose` writes DIR/deploy/docker-compose.yml (launcher.runner.compose), which
`docker-compose -f DIR/deploy/docker-compose.yml up` (or `docker compose`) runs by
hand: a router, one container per drone, the zombies and the emitters, with each
clue given to its own drone alone and the logs in DIR/results/logs as `swarm run`
writes them (docs/deploy.md). Its services use mutual TLS and the router's ACL
unless `--no-tls`, with certificates issued into DIR/tls if absent.

`certs` issues the mission's PKI into DIR/tls (`launcher.deploy.pki`): the CA, and a
key and certificate for the router, the launcher, every drone, every emitter of
`--emitters` and every `--observer`. What exists is kept; only what is missing is
issued (docs/security.md).

Exit: 0 done, 1 the build or docker failed, 2 bad usage or input.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from adversary.behaviours import BEHAVIOURS
from adversary.emitter import load_emitters
from launcher.cli import run as run_cli
from launcher.deploy.docker import DeployError, docker_missing
from launcher.deploy.image import ensure_image
from launcher.mission_dir import check_writable
from launcher.runner import compose as compose_file
from launcher.runner.faults import load_schedule
from launcher.runner.links import TRANSPORTS
from swarmd.config import to_mapping
from swarmd.errors import ConfigError
from swarmd.transport import tls

EXIT_FAILED = 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="deploy_command", required=True, metavar="ACTION")
    build = sub.add_parser("build", help="build the geoswarm image (offline if need be)")
    build.add_argument("--rebuild", action="store_true", help="rebuild the Debian base too")
    build.add_argument("--base", help="build on this base image instead of choosing one")
    build.add_argument("--json", action="store_true", help="print the build report as JSON")
    build.set_defaults(deploy_handler=_build)
    write = sub.add_parser("compose", help="write DIR/deploy/docker-compose.yml")
    write.add_argument("mission", type=Path, help="mission directory written by `swarm plan`")
    write.add_argument("--zombies", type=int, default=0, help="compromised insiders")
    write.add_argument("--strategy", default="collude", choices=sorted(BEHAVIOURS))
    write.add_argument("--from-step", type=int, default=0, help="step from which zombies lie")
    write.add_argument("--seed", type=int, default=0, help="picks the zombies; seeds their lies")
    write.add_argument("--time-scale", type=float, default=10.0, help="mission s per wall s")
    write.add_argument("--start-wait", type=float, help="wall s the drones wait for each other")
    write.add_argument("--lease", type=float, default=1.0, help="zenoh link lease, wall s")
    write.add_argument("--zenoh-config", type=Path, help="zenoh JSON5 config for every service")
    write.add_argument("--emitters", type=Path, help="JSON/TOML file of GNSS emitters")
    write.add_argument("--faults", type=Path, help="fault schedule it must be able to carry out")
    write.add_argument("--out", type=Path, help="default DIR/deploy/docker-compose.yml")
    write.add_argument("--image", help="image tag (default geoswarm:<version>)")
    write.add_argument("--no-tls", action="store_true", help="plain TCP, no certificates or ACL")
    write.add_argument(
        "--transport", choices=TRANSPORTS, default="tcp", help="the drones' links (udp: no TLS)"
    )
    write.set_defaults(deploy_handler=_compose)
    certs = sub.add_parser("certs", help="issue the mission's CA and certificates (DIR/tls)")
    certs.add_argument("mission", type=Path, help="mission directory written by `swarm plan`")
    certs.add_argument("--emitters", type=Path, help="JSON/TOML file of the GNSS emitters")
    certs.add_argument(
        "--observer", action="append", default=[], metavar="NAME", help="a listener, repeatable"
    )
    certs.add_argument(
        "--router-host",
        action="append",
        default=[],
        metavar="HOST",
        help="another name or address clients dial the router by, repeatable",
    )
    certs.add_argument("--days", type=int, default=90, help="validity of new certificates")
    certs.set_defaults(deploy_handler=_certs)


def run(args: argparse.Namespace) -> int:
    handler = args.deploy_handler
    try:
        code: int = handler(args)
    except DeployError as err:
        print(f"swarm deploy: error: {err}", file=sys.stderr)
        return EXIT_FAILED
    return code


def _build(args: argparse.Namespace) -> int:
    missing = docker_missing()
    if missing is not None:
        raise DeployError(f"cannot build: {missing}")
    report = ensure_image(_say, rebuild=args.rebuild, base=args.base)
    if args.json:
        json.dump(to_mapping(report) | {"source_tag": report.source_tag}, sys.stdout, indent=1)
        print()
    else:
        state = f"built in {report.build_s:.0f} s" if report.built else "already up to date"
        print(f"{report.tag}: {state}, {report.size_bytes / 1e6:.0f} MB, base {report.base}")
    return 0


def _compose(args: argparse.Namespace) -> int:
    manifest, _ = run_cli._load(args.mission)
    spec = run_cli.swarm_spec(_as_run_flags(args), manifest)
    schedule = load_schedule(args.faults, manifest, runner="containers") if args.faults else None
    if args.out is not None and args.out.is_dir():
        raise ConfigError(f"--out {args.out} is a directory")
    plan = compose_file.ComposePlan.create(
        spec, manifest, schedule, image=args.image or compose_file.default_image()
    )
    out = _write_compose(plan, args.out)
    print(f"compose file: {out}")
    print(f"run it:       {' '.join(compose_file.up_command(out))}")
    return 0


def _write_compose(plan: compose_file.ComposePlan, out: Path | None) -> Path:
    """`compose_file.write`, its directories proven writable first; on a failed write
    (a full disk) the clue copies it staged are removed, and one ConfigError says why."""
    folder = (out or plan.default_path()).resolve().parent
    check_writable(folder, "--out directory")
    check_writable(plan.spec.log_dir, "results directory")  # the containers' empty logs
    try:
        return compose_file.write(plan, out)
    except OSError as err:
        shutil.rmtree(folder / "secrets", ignore_errors=True)  # private keys: none half-left
        raise ConfigError(f"cannot write the compose files in {folder}: {err.strerror}") from None


def _certs(args: argparse.Namespace) -> int:
    from launcher.deploy import pki

    manifest, _ = run_cli._load(args.mission)
    if args.emitters is not None and not args.emitters.is_file():
        raise ConfigError(f"--emitters {args.emitters}: no such file")
    emitters = [] if args.emitters is None else load_emitters(args.emitters, manifest)
    names = pki.identities(manifest.drones, [e.emitter_id for e in emitters], args.observer)
    tls_dir = args.mission / pki.TLS_DIR
    router = tls.cert_path(tls_dir, tls.ROUTER)
    if args.router_host and router.is_file():
        router.unlink()  # issued again below, naming the new hosts too
    issued = pki.issue(
        tls_dir,
        manifest.mission_id,
        names,
        router_hosts=args.router_host,
        validity_days=args.days,
    )
    kept = len(issued.names) - len(issued.created)
    print(f"{tls_dir}: {len(issued.created)} certificates issued, {kept} kept")
    return 0


def _as_run_flags(args: argparse.Namespace) -> argparse.Namespace:
    """`args` over the defaults of every `swarm run` flag, so that `swarm_spec` reads
    the same flags as `swarm run --containers` (and those `compose` does not offer)."""
    parser = argparse.ArgumentParser()
    run_cli.add_arguments(parser)
    flags = parser.parse_args([str(args.mission)])
    for name, value in vars(args).items():
        setattr(flags, name, value)
    flags.containers = True  # a compose file is for containers: TLS unless --no-tls, their wait
    return flags


def _say(line: str) -> None:
    print(f"swarm deploy: {line}", file=sys.stderr, flush=True)
