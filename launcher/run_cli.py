"""`swarm run DIR`: fly a planned mission as real processes (work in progress)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mission", type=Path, help="mission directory written by `swarm plan`")


def run(args: argparse.Namespace) -> int:
    print("swarm run: not implemented yet")
    return 2
