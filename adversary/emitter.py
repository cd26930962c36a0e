"""A GNSS jammer or spoofer on a running swarm's simulated RF environment.

An emitter is not a drone: it holds no clue, and it does not join the protocol. It
puts one `swarmd.vehicle.rf.Emitter` on `keys.gnss_emitter(mission, id)` every
`period_s` (wall), so that a drone whose session comes up later still hears it and
none lets it expire (`swarmd.rfenv.EMITTER_TTL_S`), and switches it off (the same
message with `on: false`) before it exits, whether its time ran out or a signal
stopped it. Every message carries the launcher's authorisation and the emitter's
signature (`swarmd.rfauth.Credential`); without a credential the emitter signs an
authorisation of its own, which is what an outsider can do, and drones refuse it.
Every drone admits what it may (`swarmd.rfenv`) and its kinematic vehicle applies it
to its own true position (see `swarmd.vehicle.kinematic`): inside a jammer's range it
gets no fix; inside a spoofer's range its believed position runs away from the truth
at the spoofer's drift.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from swarmd.config import load_file
from swarmd.crypto import Signer
from swarmd.errors import ConfigError
from swarmd.mission import Manifest, load_manifest
from swarmd.rfauth import Credential, grant, load_authority, write_credential
from swarmd.vehicle import rf

Put = Callable[[str, bytes], None]
AUTHORISATION_LIFETIME_S = 24 * 3600.0  # what the launcher grants; the TTL does the rest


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
    if e.range_m > rf.MAX_RANGE_M:
        raise ConfigError(
            f"{where}: range must be at most {rf.MAX_RANGE_M:g} m (a jammer's physical"
            f" reach; docs/security.md), got {e.range_m:g}"
        )
    if math.hypot(*e.drift_enu_m_s) > rf.MAX_DRIFT_M_S:
        raise ConfigError(
            f"{where}: drift must be at most {rf.MAX_DRIFT_M_S:g} m/s (a spoofer's ceiling;"
            f" swarmd/vehicle/rf.py), got {math.hypot(*e.drift_enu_m_s):g}"
        )
    if not (math.isfinite(e.max_offset_m) and e.max_offset_m >= 0):
        raise ConfigError(f"{where}: max offset must be >= 0 metres, got {e.max_offset_m}")
    if e.kind == "jam" and (e.drift_enu_m_s or e.max_offset_m):
        raise ConfigError(f"{where}: a drift and a max offset are for a spoofer")
    if e.kind == "spoof" and not e.drift_enu_m_s:
        raise ConfigError(f"{where}: a spoofer needs a drift (m/s, ENU) to pull drones away")
    return emitter


def emitter_flags(emitter: rf.Emitter) -> list[str]:
    """The `swarm-adversary emitter` flags that describe `emitter` (for the launcher)."""
    # "--id=ID": an id may start with '-', which argparse would take for a flag (fuzz/).
    flags = ["--kind", emitter.kind, f"--id={emitter.emitter_id}", "--range", repr(emitter.range_m)]
    flags.append("--pos=" + ",".join(repr(x) for x in emitter.pos_enu_m))
    if emitter.kind == "spoof":
        flags.append("--drift=" + ",".join(repr(x) for x in emitter.drift_enu_m_s))
        flags += ["--max", repr(emitter.max_offset_m)]
    return flags


def issue_credential(manifest_path: Path, emitter: rf.Emitter) -> Path:
    """Authorise `emitter` for the mission of `manifest_path` with its `authority.json`
    (what the launcher does for each emitter it starts): the credential's path, under
    the mission's `emitters/` (mode 0600). ConfigError if the authority is missing or
    is not the one the manifest names."""
    mission_dir = manifest_path.parent
    authority_path = mission_dir / "authority.json"
    if not authority_path.is_file():
        raise ConfigError(f"{authority_path}: no such file (emitters need the mission authority)")
    authority = load_authority(authority_path)
    manifest = load_manifest(manifest_path)
    if authority.public_hex != manifest.authority_key:
        raise ConfigError(f"{authority_path}: not the authority that signed {manifest_path}")
    credential = grant(
        authority,
        manifest.mission_id,
        emitter,
        now_s=time.time(),
        lifetime_s=AUTHORISATION_LIFETIME_S,
    )
    path = mission_dir / "emitters" / f"{emitter.emitter_id}.json"
    write_credential(path, credential)
    return path


def forged_credential(mission_id: str, emitter: rf.Emitter) -> Credential:
    """A credential signed by a key of our own, not the mission authority's: what an
    outsider without `authority.json` can make. Drones refuse its messages."""
    return grant(Signer.generate(), mission_id, emitter, now_s=time.time(), lifetime_s=3600.0)


def broadcast(
    put: Put,
    key: str,
    emitter: rf.Emitter,
    *,
    credential: Credential,
    period_s: float,
    duration_s: float | None,
    should_stop: Callable[[], bool],
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    wall_clock: Callable[[], float] = time.time,
) -> None:
    """Put `emitter` on `key` every `period_s`, signed afresh with `credential`, until
    `duration_s` has passed (None: no end) or `should_stop()`, then once more switched
    off."""
    signer, auth = credential.signer, credential.authorisation_bytes

    def signed(state: rf.Emitter) -> bytes:
        return rf.encode(state, sent_s=wall_clock(), authorisation=auth, sign=signer.sign)

    ends = None if duration_s is None else clock() + duration_s
    try:
        while not should_stop() and (ends is None or clock() < ends):
            put(key, signed(emitter))
            # Short naps, so a signal or the end is seen within a tenth of a second.
            wake = clock() + period_s
            while not should_stop() and clock() < wake and (ends is None or clock() < ends):
                sleep(min(0.1, max(0.0, wake - clock())))
    finally:
        put(key, signed(dataclasses.replace(emitter, on=False)))
