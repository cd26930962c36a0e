"""`python -m launcher.cli ARGS`: the same as `swarm ARGS`."""

import sys

from launcher.cli.swarm import main

sys.exit(main())
