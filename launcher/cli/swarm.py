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

EXIT_USAGE = 2

# name -> (module, one-line help). A module is imported only when its command runs.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("launcher.cli.demo", "plan and fly a small demo mission with two colluding zombies"),
    "plan": ("launcher.cli.plan", "plan a mission: manifest, secret clues, truth"),
    "run": ("launcher.cli.run", "fly a planned mission as real processes over Zenoh"),
    "sim": ("launcher.cli.sim", "fly a planned mission in the in-process simulator"),
    "experiment": ("launcher.cli.experiment", "run a study (e.g. the paper's Fig. 9 campaign)"),
    "deploy": ("launcher.cli.deploy", "build the container image; write a mission's compose file"),
    "router": ("launcher.cli.router", "run a Zenoh router (no zenohd needed) until SIGINT/SIGTERM"),
}


class CommandModule(Protocol):
    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...
    def run(self, args: argparse.Namespace) -> int: ...


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The `swarm` parser. Only `command`'s module is imported (to add its flags), so
    one command's import cost or breakage never reaches the others."""
    parser = argparse.ArgumentParser(prog="swarm", description="geoswarm launcher")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        command_parser = sub.add_parser(name, help=help_text, description=help_text)
        if name == command:
            module: CommandModule = importlib.import_module(module_name)
            module.add_arguments(command_parser)
            command_parser.set_defaults(handler=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(next((a for a in argv if not a.startswith("-")), None))
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    try:
        code: int = args.handler(args)
    except SwarmError as err:
        print(f"swarm {args.command}: error: {err}", file=sys.stderr)
        code_of_error: int = getattr(err, "exit_code", EXIT_USAGE)  # bad input, unless it says
        return code_of_error
    return code
