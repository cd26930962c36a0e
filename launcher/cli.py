"""`swarm`: the launcher's command line.

Each subcommand lives in its own module, which exposes `add_arguments(parser)` and
`run(args) -> int`. `main(argv)` returns the exit code: 0 success, 1 a failed or
aborted mission, 2 bad usage or input.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import Protocol

from swarmd.errors import SwarmError

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2

# name -> (module, one-line help). Modules are imported only when their command runs.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("launcher.demo_cli", "plan and fly a small demo mission with two colluding zombies"),
    "plan": ("launcher.plan_cli", "plan a mission: manifest, secret clues, truth"),
    "run": ("launcher.run_cli", "fly a planned mission as real processes over Zenoh"),
    "sim": ("launcher.sim_cli", "fly a planned mission in the in-process simulator"),
    "experiment": ("launcher.experiment_cli", "run a study (e.g. the paper's Fig. 9 campaign)"),
    "router": ("launcher.router_cli", "run a Zenoh router (no zenohd needed) until SIGINT/SIGTERM"),
}


class CommandModule(Protocol):
    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...
    def run(self, args: argparse.Namespace) -> int: ...


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with the message (its default), but never prints a traceback."""


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="swarm", description="geoswarm launcher")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        module: CommandModule = importlib.import_module(module_name)
        command = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(command)
        command.set_defaults(handler=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    try:
        code: int = args.handler(args)
    except SwarmError as err:
        print(f"swarm {args.command}: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    return code


if __name__ == "__main__":
    sys.exit(main())
