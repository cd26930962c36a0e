"""The `swarm` command line: `swarm.main` and one module per sub-command."""

from launcher.cli.swarm import main

__all__ = ["main"]
