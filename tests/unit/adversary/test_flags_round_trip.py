"""The flags the launcher writes for an emitter or an outsider parse back into the
same thing (regressions found by fuzz/, docs/fuzzing.md): an id or a name that
starts with '-' was taken by argparse for a flag, so the child refused to start
(`--id -jam`: "expected one argument") after the launcher had accepted the file."""

from __future__ import annotations

import dataclasses

import pytest

from adversary import cli
from adversary.emitter import emitter_flags
from adversary.outsider import attack_of
from adversary.outsider_schedule import Attack, attack_flags
from swarmd.config import comma_floats
from swarmd.vehicle import rf


@pytest.mark.parametrize("emitter_id", ["jam-1", "-jam", "--x", "-1"])
def test_an_emitter_id_comes_back_from_its_flags(emitter_id: str) -> None:
    emitter = rf.Emitter(emitter_id, "spoof", (-1.0, 2.5, 3.0), 300.0, True, (2.0, 0.0, 0.0))
    args = cli.build_parser().parse_args(["emitter", "--manifest", "m", *emitter_flags(emitter)])
    assert args.emitter_id == emitter_id
    assert comma_floats("--pos", args.pos, 3) == emitter.pos_enu_m
    assert comma_floats("--drift", args.drift, 3) == emitter.drift_enu_m_s


@pytest.mark.parametrize("name", ["flood-1", "-f", "-1", "-x_y"])
def test_an_outsider_name_comes_back_from_its_flags(name: str) -> None:
    attack = Attack("flood", name, 2.0, 10.0, 30000.0, ("rf", "protocol"), 9)
    args = cli.build_parser().parse_args(["outsider", *attack_flags(attack), "--manifest", "m"])
    assert attack_of(args) == dataclasses.replace(attack, name=attack.label)
