"""The RF decoder (`swarmd.vehicle.rf.decode`) and the drone's RF gate (`swarmd.rfenv`).

An input is one payload from `keys.all_gnss_emitters`, after a first byte that picks
who sent it:

- 0: anyone on the bus: the payload goes to `RFEnvironment.admit` as it is;
- 1: an emitter the launcher authorised, but lying (a stolen credential): if the
  payload decodes, the harness authorises its id, kind and range with the mission
  authority and signs it with the emitter's key, so that mutated positions, drifts,
  caps and times get past the signatures to the vehicle.

What `admit` lets act then goes where a drone sends it (`swarmd.daemon`): the
kinematic vehicle's `sense_rf`, after which the vehicle flies for a while and takes
fixes, and the environment expires what fell silent. None of it may raise (the
decoder's own error, `rf.RFFormatError`, is counted by `admit`, never raised), and
every fix must be finite: a non-finite fix would become a Reveal that `codec.encode`
refuses, and a liar would have crashed a drone.
"""

from __future__ import annotations

import math
import random
from pathlib import Path

from fuzz.common import (
    MISSION_ID,
    PARSED,
    FuzzMission,
    Harness,
    expect,
    fixed_signer,
    plan_fixed_mission,
)
from swarmd.crypto import Signer, Verifier
from swarmd.rfauth import EmitterAuthorisation, issue
from swarmd.rfenv import RFEnvironment
from swarmd.vehicle import rf
from swarmd.vehicle.base import VehicleSpec
from swarmd.vehicle.kinematic import KinematicVehicle

NOW_S = 1_766_190_000.0  # the fixed wall clock (Unix seconds) every message is judged by
FLY_S = 3.0  # how long the vehicle flies after hearing the emitter (mission seconds)
AUTH_LIFETIME_S = 3600.0


class _Clock:
    def __init__(self) -> None:
        self.now_s = NOW_S

    def __call__(self) -> float:
        return self.now_s


class _RF:
    def __init__(self, mission: FuzzMission) -> None:
        m = mission.manifest
        self.authority = mission.authority
        self.emitter_key = fixed_signer("emitter")
        self.spec = VehicleSpec(
            drone=0,
            dim=m.dim,
            launch_enu_m=m.launch_enu_m,
            cruise_speed_m_s=m.timing.cruise_speed_m_s,
            arrival_tolerance_m=m.tolerance_m,
            sigma_m=m.sigma_m,
            seed=0,
        )
        self.target = tuple(x + 50.0 for x in m.launch_enu_m)

    def one_input(self, data: bytes) -> str:
        if not data:
            return "empty"
        payload = data[1:] if data[0] % 2 == 0 else self._authorised(data[1:])
        if payload is None:
            return "RFFormatError"
        clock = _Clock()
        env = RFEnvironment(MISSION_ID, Verifier.from_hex(self.authority.public_hex), clock)
        emitter = env.admit(payload)
        if emitter is None:
            return "refused: " + ",".join(sorted(env.refused))
        vehicle = KinematicVehicle(self.spec, random.Random(0))
        vehicle.goto(self.target)
        vehicle.sense_rf(emitter, 0.0)
        self._fly(vehicle, 0.0, FLY_S)
        clock.now_s += 60.0
        for off in env.expire():
            vehicle.sense_rf(off, FLY_S)
        self._fly(vehicle, FLY_S, 2 * FLY_S)
        return PARSED

    def _fly(self, vehicle: KinematicVehicle, start_s: float, end_s: float) -> None:
        for event in vehicle.poll(end_s):
            fix = getattr(event, "pos_enu_m", None)
            if fix is not None:
                expect(all(math.isfinite(x) for x in fix), f"a fix is finite, not {fix}")

    def _authorised(self, payload: bytes) -> bytes | None:
        """`payload`'s claims, authorised and signed as the launcher and emitter would."""
        try:
            message = rf.decode(payload)
        except rf.RFFormatError:
            return None
        e = message.emitter
        return signed(self.authority, self.emitter_key, e, message.sent_s)


def signed(authority: Signer, key: Signer, emitter: rf.Emitter, sent_s: float) -> bytes:
    """`emitter`'s message at `sent_s`, authorised for what it claims and signed."""
    auth = EmitterAuthorisation(
        MISSION_ID,
        emitter.emitter_id,
        emitter.kind,
        bytes.fromhex(key.public_hex),
        float(min(emitter.range_m, rf.MAX_RANGE_M)),
        NOW_S + AUTH_LIFETIME_S,
    )
    return rf.encode(emitter, sent_s=sent_s, authorisation=issue(authority, auth), sign=key.sign)


def seeds(mission: FuzzMission) -> tuple[bytes, ...]:
    dim, key = mission.manifest.dim, fixed_signer("emitter")
    here = (0.0, 0.0, 50.0)[:dim]
    emitters = [
        rf.Emitter("jam-1", "jam", here, 300.0),
        rf.Emitter("spoof-1", "spoof", here, 500.0, True, (2.0, -1.0, 0.5)[:dim], 400.0),
        rf.Emitter("spoof-2", "spoof", here, 500.0, True, (1.0, 1.0, 0.0)[:dim], 0.0),
        rf.Emitter("jam-1", "jam", here, 300.0, on=False),
    ]
    out: list[bytes] = []
    for e in emitters:
        payload = signed(mission.authority, key, e, NOW_S - 0.5)
        out += [b"\x00" + payload, b"\x01" + payload]
    return tuple(out)


def build(workdir: Path, target: str = "rf") -> Harness:
    mission = plan_fixed_mission(workdir / "mission")
    return Harness(_RF(mission).one_input, seeds(mission))
