"""A keyless flooder for benchmarks/flood.py: `size`-byte payloads at `rate` per second.

    python benchmarks/flooder.py MISSION_ID ROSTER ENDPOINT RATE SECONDS SIZE

It puts random bytes on protocol keys of step 0 that name roster members
(`geoswarm/<mission>/s/0/<phase>/<drone>`), one in ten on an RF key, paced against
the clock, through the project's own publisher session (no key, no certificate).
Prints one JSON line: sent, seconds, achieved rate. Not the adversary CLI (that is
`swarm-adversary outsider flood`, whose payloads are small); this one sends large ones.
"""

from __future__ import annotations

import json
import os
import sys
import time

from swarmd.core.messages import DroneId, MessageKind
from swarmd.transport import keys
from swarmd.transport.session_config import zenoh_config
from swarmd.transport.zenoh_bus import publisher_session

TICK_S = 0.002


def main(argv: list[str]) -> int:
    mission, roster, endpoint = argv[0], int(argv[1]), argv[2]
    rate, seconds, size = float(argv[3]), float(argv[4]), int(argv[5])
    phases = [MessageKind.COMMIT, MessageKind.REVEAL, MessageKind.DECIDE]
    pool = [keys.message(mission, 0, phases[i % 3], DroneId(i % roster)) for i in range(90)]
    pool += [keys.gnss_emitter(mission, f"e{i}") for i in range(10)]
    payload = os.urandom(size)
    config = zenoh_config("client", connect=[endpoint], multicast=False)
    sent = 0
    with publisher_session(config) as put:
        started = time.monotonic()
        while (now := time.monotonic()) < started + seconds:
            due = int(rate * (now - started)) - sent
            for _ in range(max(0, min(due, 2000))):
                put(pool[sent % len(pool)], payload)
                sent += 1
            time.sleep(TICK_S)
        elapsed = time.monotonic() - started
    print(json.dumps({"sent": sent, "seconds": round(elapsed, 2), "achieved_hz": sent / elapsed}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
