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
from dataclasses import dataclass
from pathlib import Path

from swarmd.config import load_file
from swarmd.errors import ConfigError
from swarmd.mission import Manifest
from swarmd.vehicle import rf

Put = Callable[[str, bytes], None]


@dataclass(frozen=True)
class EmitterFile:
    """A `swarm run --emitters` file (JSON or TOML): {"emitters": [{...}, ...]}, each
    entry with the fields of `rf.Emitter` (`emitter_id`, `kind`, `pos_enu_m`, `range_m`,
    and for a spoofer `drift_enu_m_s` and optionally `max_offset_m`)."""

    emitters: tuple[rf.Emitter, ...]


def load_emitters(path: Path, manifest: Manifest) -> tuple[rf.Emitter, ...]:
    """The emitters of an --emitters file, each checked; ConfigError naming the bad one."""
    emitters = load_file(EmitterFile, path).emitters
    ids = [e.emitter_id for e in emitters]
    if len(set(ids)) != len(ids):
        raise ConfigError(f"{path}: emitter ids must be distinct, got {ids}")
    try:
        return tuple(check_emitter(e, manifest) for e in emitters)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


def check_emitter(emitter: rf.Emitter, manifest: Manifest) -> rf.Emitter:
    """`emitter` if it fits the mission and makes sense; ConfigError saying why not."""
    e = emitter
    ok_id = 0 < len(e.emitter_id) <= rf.MAX_ID_CHARS and e.emitter_id.isprintable()
    if not ok_id or "/" in e.emitter_id:  # it is a key segment too
        raise ConfigError(
            f"emitter id {e.emitter_id!r}: 1 to {rf.MAX_ID_CHARS} printable characters, no '/'"
        )
    where = f"emitter {e.emitter_id}"
    if e.kind not in rf.KINDS:
        raise ConfigError(f"{where}: kind must be one of {', '.join(rf.KINDS)}, not {e.kind!r}")
    if not e.on:
        raise ConfigError(f"{where}: starts switched on (it switches itself off on exit)")
    vectors = [("position", e.pos_enu_m)]
    if e.drift_enu_m_s:
        vectors.append(("drift", e.drift_enu_m_s))
    for name, vector in vectors:
        if len(vector) != manifest.dim or not all(math.isfinite(x) for x in vector):
            raise ConfigError(f"{where}: {name} must be {manifest.dim} finite numbers (ENU)")
    if not (math.isfinite(e.range_m) and e.range_m > 0):
        raise ConfigError(f"{where}: range must be a positive number of metres, got {e.range_m}")
    if not (math.isfinite(e.max_offset_m) and e.max_offset_m >= 0):
        raise ConfigError(f"{where}: max offset must be >= 0 metres, got {e.max_offset_m}")
    if e.kind == "jam" and (e.drift_enu_m_s or e.max_offset_m):
        raise ConfigError(f"{where}: a drift and a max offset are for a spoofer")
    if e.kind == "spoof" and not e.drift_enu_m_s:
        raise ConfigError(f"{where}: a spoofer needs a drift (m/s, ENU) to pull drones away")
    return emitter


def emitter_flags(emitter: rf.Emitter) -> list[str]:
    """The `swarm-adversary emitter` flags that describe `emitter` (for the launcher)."""
    flags = ["--kind", emitter.kind, "--id", emitter.emitter_id, "--range", repr(emitter.range_m)]
    flags.append("--pos=" + ",".join(repr(x) for x in emitter.pos_enu_m))
    if emitter.kind == "spoof":
        flags.append("--drift=" + ",".join(repr(x) for x in emitter.drift_enu_m_s))
        flags += ["--max", repr(emitter.max_offset_m)]
    return flags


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
