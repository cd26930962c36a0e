"""The outsider schedule (`swarm run --outsiders FILE`, `adversary.outsider_schedule`).

An input is a file: its first byte picks the suffix ('j': .json, 't': .toml). The only
error allowed is `ConfigError`. What loads is then used as the launcher uses it: each
attack becomes its `swarm-adversary outsider` command line
(`launcher.runner.outsiders.outsider_argv`), which that command must parse back into
the same attack (its name spelled out), and its report entry (`with_defaults`), which
must be JSON.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from adversary import cli as adversary_cli
from adversary.outsider import attack_of
from adversary.outsider_schedule import Attack, attack_flags, load_outsiders, with_defaults
from fuzz.common import PARSED, Harness, Scratch, expect, split_suffix
from fuzz.targets.mission import _toml
from launcher.runner.outsiders import outsider_argv
from swarmd.config import to_mapping
from swarmd.errors import ConfigError


class _Outsiders:
    def __init__(self) -> None:
        self.scratch = Scratch("outsiders")

    def one_input(self, data: bytes) -> str:
        suffix, text = split_suffix(data)
        try:
            attacks = load_outsiders(self.scratch.write(text, suffix))
        except ConfigError:
            return "ConfigError"
        for attack in attacks:
            program = ["python", "-m", "adversary.cli"]
            argv = outsider_argv(
                program, attack, manifest=Path("m.json"), log_dir=Path("logs"), transport=[]
            )
            named = dataclasses.replace(attack, name=attack.label)
            again = _from_flags(attack_flags(attack))
            expect(again == named, f"the outsider flags the launcher writes give back {named}")
            expect(argv[3:5] == ["outsider", attack.mode], f"an outsider command line: {argv}")
            json.dumps(to_mapping(with_defaults(attack)), allow_nan=False)
        return PARSED


def _from_flags(flags: list[str]) -> Attack | str:
    """The attack `swarm-adversary outsider` makes of `flags`, or the error it exits with."""
    try:
        args = adversary_cli.build_parser().parse_args(["outsider", *flags, "--manifest", "m"])
        return attack_of(args)
    except ConfigError as err:
        return str(err)


def seeds() -> tuple[bytes, ...]:
    document = {
        "outsiders": [
            {"mode": "sniff"},
            {
                "mode": "flood",
                "name": "flood-1",
                "start_after_s": 2,
                "for_s": 20,
                "rate_hz": 20000,
                "keys": ["protocol", "liveliness", "rf"],
                "seed": 1,
            },
            {"mode": "garbage", "keys": ["telemetry"], "rate_hz": 500.5},
            {"mode": "replay", "name": "replay_2", "start_after_s": 0.5},
            {"mode": "impersonate", "for_s": 1e3},
            {"mode": "forge", "seed": 7},
            {"mode": "rf", "rate_hz": 50},
        ]
    }
    return b"j" + json.dumps(document).encode(), b"t" + _toml(document)


def build(workdir: Path, target: str = "outsiders") -> Harness:
    return Harness(_Outsiders().one_input, seeds())
