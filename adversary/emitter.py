"""A GNSS jammer or spoofer on a running swarm's simulated RF environment.

An emitter is not a drone: it holds no clue and no key, and it does not join the
protocol. It puts one `swarmd.vehicle.rf.Emitter` on `keys.gnss_emitter(mission, id)`
every `period_s` (wall), so that a drone whose session comes up later still hears it,
and switches it off (the same message with `on: false`) before it exits, whether its
time ran out or a signal stopped it. Every drone's kinematic vehicle reads these
messages and applies them to its own true position (see `swarmd.vehicle.kinematic`):
inside a jammer's range it gets no fix; inside a spoofer's range its believed
position runs away from the truth at the spoofer's drift.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

from swarmd.config import comma_floats
from swarmd.errors import ConfigError
from swarmd.mission import Manifest
from swarmd.vehicle import rf

Put = Callable[[str, bytes], None]


def build_emitter(
    manifest: Manifest,
    *,
    emitter_id: str,
    kind: str,
    pos: str,
    range_m: float,
    drift: str | None,
    max_offset_m: float,
) -> rf.Emitter:
    """The emitter the flags describe, checked against the mission; ConfigError if not."""
    if kind not in rf.KINDS:
        raise ConfigError(f"--kind must be one of {', '.join(rf.KINDS)}, not {kind!r}")
    if not 0 < len(emitter_id) <= 64 or not emitter_id.isprintable() or "/" in emitter_id:
        raise ConfigError("--id must be 1 to 64 printable characters, without '/'")
    if not (math.isfinite(range_m) and range_m > 0):
        raise ConfigError(f"--range must be a positive number of metres, got {range_m}")
    if not (math.isfinite(max_offset_m) and max_offset_m >= 0):
        raise ConfigError(f"--max must be a non-negative number of metres, got {max_offset_m}")
    if kind == "jam" and (drift is not None or max_offset_m):
        raise ConfigError("--drift and --max are for a spoofer (--kind spoof)")
    if kind == "spoof" and drift is None:
        raise ConfigError("a spoofer needs --drift: how fast (m/s, ENU) it pulls a drone away")
    return rf.Emitter(
        emitter_id=emitter_id,
        kind="jam" if kind == "jam" else "spoof",
        pos_enu_m=comma_floats("--pos", pos, manifest.dim),
        range_m=range_m,
        on=True,
        drift_enu_m_s=() if drift is None else comma_floats("--drift", drift, manifest.dim),
        max_offset_m=max_offset_m,
    )


def broadcast(
    put: Put,
    key: str,
    emitter: rf.Emitter,
    *,
    period_s: float,
    duration_s: float | None,
    should_stop: Callable[[], bool],
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> None:
    """Put `emitter` on `key` every `period_s` until `duration_s` has passed (None: no
    end) or `should_stop()`, then put it once more switched off."""
    on = rf.encode(emitter)
    ends = None if duration_s is None else clock() + duration_s
    try:
        while not should_stop() and (ends is None or clock() < ends):
            put(key, on)
            # Short naps, so a signal or the end is seen within a tenth of a second.
            wake = clock() + period_s
            while not should_stop() and clock() < wake and (ends is None or clock() < ends):
                sleep(min(0.1, max(0.0, wake - clock())))
    finally:
        put(key, rf.encode(dataclasses.replace(emitter, on=False)))
