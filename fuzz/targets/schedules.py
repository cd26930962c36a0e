"""The schedule files of `swarm run`: emitters (`--emitters`) and faults (`--faults`).

An input is a file: its first byte picks the suffix ('j': .json, 't': .toml); for the
fault schedule the second byte's low bit picks the runner the schedule is checked for
(0: local, 1: containers). The only error allowed is `ConfigError`. What loads is
then used as the launcher uses it: each emitter gets its credential
(`swarmd.rfauth.grant`) and its `swarm-adversary emitter` flags, which that command
must parse back into the same emitter, as `rf.decode` must its signed wire form; a schedule is
run by a `Scheduler` on a fake clock through every step and phase to the end, with
actions that only record what they were asked.
"""

from __future__ import annotations

import json
from pathlib import Path

from adversary import cli as adversary_cli
from adversary.emitter import emitter_flags, load_emitters
from fuzz.common import (
    MISSION_ID,
    PARSED,
    FuzzMission,
    Harness,
    Scratch,
    expect,
    fixed_signer,
    plan_fixed_mission,
)
from fuzz.targets.mission import _toml
from fuzz.targets.rf import AUTH_LIFETIME_S, NOW_S, signed
from launcher.runner.faults import PHASE_RANK, Fault, Scheduler, load_schedule
from swarmd.config import comma_floats
from swarmd.errors import ConfigError
from swarmd.rfauth import grant
from swarmd.vehicle import rf

RUNNERS = ("local", "containers")


class _Actions:
    """Fault actions that do nothing but say so."""

    def apply(self, fault: Fault) -> str:
        return f"applied {fault.kind}"

    def undo(self, fault: Fault) -> str:
        return f"undone {fault.kind}"


class _Clock:
    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


class _Schedules:
    def __init__(self, mission: FuzzMission) -> None:
        self.manifest = mission.manifest
        self.authority, self.key = mission.authority, fixed_signer("emitter")
        self.scratch = Scratch("schedules")

    def emitters(self, data: bytes) -> str:
        suffix, text = _suffix(data)
        try:
            emitters = load_emitters(self.scratch.write(text, suffix), self.manifest)
        except ConfigError:
            return "ConfigError"
        for emitter in emitters:
            expect(
                _from_flags(emitter_flags(emitter), self.manifest.dim) == emitter,
                f"the emitter flags the launcher writes give back {emitter}",
            )
            grant(self.authority, MISSION_ID, emitter, now_s=NOW_S, lifetime_s=AUTH_LIFETIME_S)
            again = rf.decode(signed(self.authority, self.key, emitter, NOW_S)).emitter
            expect(again == emitter, f"an emitter survives its wire form: {emitter}")
        return PARSED

    def faults(self, data: bytes) -> str:
        suffix, text = _suffix(data)
        runner = RUNNERS[data[1] & 1] if len(data) > 1 else "local"
        try:
            schedule = load_schedule(
                self.scratch.write(text[1:], suffix), self.manifest, runner=runner
            )
        except ConfigError:
            return "ConfigError"
        clock = _Clock()
        scheduler = Scheduler(schedule, _Actions(), clock=clock, wall_clock=clock)
        scheduler.start()
        for step in range(self.manifest.waypoints):
            for rank in sorted(set(PHASE_RANK.values())):
                clock.now_s += 7.5
                scheduler.tick((step, rank))
        scheduler.finish()
        json.dumps(scheduler.report(), allow_nan=False)  # summary.json's "faults"
        return PARSED


def _from_flags(flags: list[str], dim: int) -> rf.Emitter | str:
    """The emitter `swarm-adversary emitter` makes of `flags` (as its `run_emitter`
    does), or the error it would exit with."""
    try:
        args = adversary_cli.build_parser().parse_args(["emitter", "--manifest", "m", *flags])
        drift = () if args.drift is None else comma_floats("--drift", args.drift, dim)
        position = comma_floats("--pos", args.pos, dim)
    except ConfigError as err:
        return str(err)
    return rf.Emitter(
        args.emitter_id,
        args.kind,
        position,
        args.range_m,
        drift_enu_m_s=drift,
        max_offset_m=args.max_offset_m,
    )


def _suffix(data: bytes) -> tuple[str, bytes]:
    return (".toml" if data[:1] == b"t" else ".json"), data[1:]


def emitter_seeds(dim: int) -> tuple[bytes, ...]:
    here = [100.0, -50.0, 60.0][:dim]
    document = {
        "emitters": [
            {"emitter_id": "jam-1", "kind": "jam", "pos_enu_m": here, "range_m": 300.0},
            {
                "emitter_id": "spoof-1",
                "kind": "spoof",
                "pos_enu_m": here,
                "range_m": 500.0,
                "drift_enu_m_s": [2.0, -1.0, 0.5][:dim],
                "max_offset_m": 400.0,
            },
        ]
    }
    text = json.dumps(document)
    return b"j" + text.encode(), b"t" + _toml(document)


def fault_seeds() -> tuple[bytes, ...]:
    local = {
        "faults": [
            {"kind": "kill", "drones": [3], "at_step": 1, "at_phase": "commit"},
            {"kind": "freeze", "drones": [4], "at_s": 20, "duration_s": 10},
            {"kind": "restart", "at_step": 1, "duration_s": 2},
        ]
    }
    containers = {
        "faults": [
            {"kind": "isolate", "drones": [2], "at_step": 1, "duration_s": 15},
            {
                "kind": "partition",
                "groups": [
                    {"name": "big", "drones": [0, 1, 2]},
                    {"name": "small", "drones": [3, 4]},
                ],
                "at_step": 0,
                "duration_s": 30,
            },
            {
                "kind": "netem",
                "drones": [0, 1],
                "at_s": 0,
                "delay_ms": 100,
                "jitter_ms": 20,
                "loss_pct": 5,
            },
        ]
    }
    out = []
    for runner, doc in ((b"\x00", local), (b"\x01", containers)):
        out += [b"j" + runner + json.dumps(doc).encode(), b"t" + runner + _toml(doc)]
    return tuple(out)


def build(workdir: Path, target: str = "faults") -> Harness:
    mission = plan_fixed_mission(workdir / "mission")
    harness = _Schedules(mission)
    if target == "emitters":
        return Harness(harness.emitters, emitter_seeds(mission.manifest.dim))
    return Harness(harness.faults, fault_seeds())
