"""The built-in vehicle's cost per poll, as JSON on stdout.

    python benchmarks/vehicle.py [--legs 5]

A drone's loop polls its vehicle every fix period (0.2 mission s); on one machine
running a hundred drones, the ones flying on share the cores with the peers still
deciding, so this is CPU taken from the consensus window. It flies `--legs` legs of
about 3.6 km (3-D, 15 m/s) and reports the median microseconds per poll in flight,
and per poll while hovering on the target.
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import sys
import time
from collections.abc import Sequence

from swarmd.vehicle.base import VehicleSpec
from swarmd.vehicle.kinematic import KinematicVehicle

POLL_S = 0.2  # mission seconds between polls: the fix period the daemon wakes for


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--legs", type=int, default=5, help="legs to fly (one sample each)")
    args = parser.parse_args(argv)
    if args.legs < 1:
        parser.error("--legs must be at least 1")
    spec = VehicleSpec(0, 3, (0.0, 0.0, 0.0), 15.0, 1.0, 0.5, 0)
    vehicle = KinematicVehicle(spec, random.Random(0))
    flying, hovering, polls = [], [], 0
    now = 0.0
    for leg in range(args.legs):
        sign = 1.0 if leg % 2 == 0 else -1.0
        vehicle.goto((sign * 3000.0, sign * 2000.0, 100.0))
        count, start = 0, time.perf_counter()
        while not vehicle.arrived:
            now += POLL_S
            vehicle.poll(now)
            count += 1
        flying.append(1e6 * (time.perf_counter() - start) / count)
        polls += count
        start = time.perf_counter()
        for _ in range(200):
            now += POLL_S
            vehicle.poll(now)
        hovering.append(1e6 * (time.perf_counter() - start) / 200)
    document = {
        "benchmark": "vehicle",
        "vehicle": "kinematic",
        "dim": 3,
        "polls_in_flight": polls,
        "flight_us_per_poll": round(statistics.median(flying), 1),
        "hover_us_per_poll": round(statistics.median(hovering), 1),
    }
    json.dump(document, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
