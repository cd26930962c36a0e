"""What an outsider does and when: its flags, and the `swarm run --outsiders` file.

One `Attack` is one outsider process: a mode (see `adversary.outsider`), when it
starts (wall seconds after it was launched), how long it lasts, how fast it sends,
which key families it aims at and a seed. A schedule file holds a list of them:

    {"outsiders": [
        {"mode": "sniff"},
        {"mode": "flood", "name": "flood-1", "start_after_s": 2, "for_s": 20,
         "rate_hz": 20000, "keys": ["protocol", "liveliness", "rf"], "seed": 1}
    ]}

JSON or TOML, loaded by `swarmd.config.load_file`: an unknown key is refused by name,
a missing `mode` too, and every value is checked here (`check_attack`). A name
defaults to the mode, and names are distinct, since each names its output files.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from swarmd.config import load_file
from swarmd.errors import ConfigError

MODES = ("sniff", "replay", "forge", "garbage", "flood", "impersonate", "rf")
# Which key families a mode may aim at (the first of each tuple is its default set).
FAMILIES = ("protocol", "liveliness", "rf", "telemetry")
DEFAULT_FAMILIES = {
    "flood": ("protocol", "liveliness", "rf"),
    "garbage": ("protocol", "rf", "telemetry"),
}
# Messages per second a mode sends unless told otherwise (sniff and impersonate send
# nothing at a rate: they listen, or hold tokens).
DEFAULT_RATE_HZ = {"replay": 200.0, "forge": 200.0, "garbage": 2000.0, "flood": 20000.0}
DEFAULT_RATE_HZ |= {"rf": 500.0}
MAX_RATE_HZ = 1e6
MAX_NAME_CHARS = 32


@dataclass(frozen=True)
class Attack:
    """One outsider process (see the module docstring)."""

    mode: str
    name: str = ""  # default: the mode
    start_after_s: float = 0.0
    for_s: float | None = None  # None: until stopped
    rate_hz: float | None = None  # None: the mode's default
    keys: tuple[str, ...] = ()  # key families; empty: the mode's default
    seed: int = 0

    @property
    def label(self) -> str:
        return self.name or self.mode

    @property
    def rate(self) -> float:
        """Messages per second (0 for the modes that send none at a rate)."""
        return self.rate_hz if self.rate_hz is not None else DEFAULT_RATE_HZ.get(self.mode, 0.0)

    @property
    def families(self) -> tuple[str, ...]:
        return self.keys or DEFAULT_FAMILIES.get(self.mode, ("protocol",))


@dataclass(frozen=True)
class OutsiderFile:
    """A `swarm run --outsiders` file: {"outsiders": [{...}, ...]}."""

    outsiders: tuple[Attack, ...]


def load_outsiders(path: Path) -> tuple[Attack, ...]:
    """The attacks of an --outsiders file, each checked; ConfigError naming the bad one."""
    attacks = load_file(OutsiderFile, path).outsiders
    try:
        for i, attack in enumerate(attacks):
            _check_at(attack, f"outsiders[{i}]")
        labels = [a.label for a in attacks]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"outsider names must be distinct (give each a name), got {labels}")
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None
    return attacks


def check_attack(attack: Attack) -> Attack:
    """`attack` if every value makes sense; ConfigError saying which does not."""
    _check_at(attack, f"outsider {attack.label}")
    return attack


def _check_at(a: Attack, where: str) -> None:
    if a.mode not in MODES:
        raise ConfigError(f"{where}: mode must be one of {', '.join(MODES)}, not {a.mode!r}")
    name_ok = a.name == "" or (
        len(a.name) <= MAX_NAME_CHARS and a.name.replace("-", "").replace("_", "").isalnum()
    )
    if not name_ok:
        raise ConfigError(f"{where}: name {a.name!r}: letters, digits, - and _ only")
    if not (math.isfinite(a.start_after_s) and a.start_after_s >= 0):
        raise ConfigError(f"{where}: start_after_s must be >= 0 seconds, got {a.start_after_s}")
    if a.for_s is not None and not (math.isfinite(a.for_s) and a.for_s > 0):
        raise ConfigError(f"{where}: for_s must be a positive number of seconds, got {a.for_s}")
    if a.rate_hz is not None:
        if a.mode not in DEFAULT_RATE_HZ:
            raise ConfigError(f"{where}: mode {a.mode} sends nothing at a rate (no rate_hz)")
        if not (math.isfinite(a.rate_hz) and 0 < a.rate_hz <= MAX_RATE_HZ):
            raise ConfigError(f"{where}: rate_hz must be in (0, {MAX_RATE_HZ:g}], got {a.rate_hz}")
    if a.keys and a.mode not in DEFAULT_FAMILIES:
        raise ConfigError(f"{where}: only {' and '.join(DEFAULT_FAMILIES)} take keys")
    unknown = [k for k in a.keys if k not in FAMILIES]
    if unknown or len(set(a.keys)) != len(a.keys):
        raise ConfigError(f"{where}: keys must be distinct, from {', '.join(FAMILIES)}")
    if not 0 <= a.seed < 2**63:
        raise ConfigError(f"{where}: seed must be in [0, 2^63), got {a.seed}")


def attack_flags(attack: Attack) -> list[str]:
    """The `swarm-adversary outsider` flags that describe `attack` (for the launcher)."""
    # "--name=NAME": a name may start with '-', which argparse would take for a flag (fuzz/).
    flags = [attack.mode, f"--name={attack.label}", "--seed", str(attack.seed)]
    flags += ["--start-after", repr(attack.start_after_s)]
    if attack.for_s is not None:
        flags += ["--for", repr(attack.for_s)]
    if attack.rate_hz is not None:
        flags += ["--rate", repr(attack.rate_hz)]
    if attack.keys:
        flags += ["--keys", ",".join(attack.keys)]
    return flags


def with_defaults(attack: Attack) -> Attack:
    """`attack` with its name, rate and key families spelled out (for reports)."""
    return dataclasses.replace(
        attack, name=attack.label, rate_hz=attack.rate or None, keys=attack.families
    )
