"""The outsiders of a `swarm run --outsiders FILE`: how each is started, what it did.

Each `adversary.outsider_schedule.Attack` is one `swarm-adversary outsider` child (a
container of its own under `--containers`, `launcher.runner.compose`), started before
the drones (it is on the network first) with the run's transport flags and nothing
else: it holds no clue, no key and no certificate, so it is not
given the run's `--zenoh-config` either (that file may hold credentials). Under TLS
it is told the CA certificate, which is public, and presents none. It writes its
stats to `logs/outsider-<name>.json` when the launcher stops it (SIGTERM), and a
sniffer its records to `logs/outsider-<name>.jsonl`; `outsider_reports` reads the
stats back for summary.json (`outsider_attacks`; `outsiders` there is what the
drones refused from outsiders).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from adversary.outsider_schedule import Attack, attack_flags, with_defaults
from swarmd.config import to_mapping


def stats_path(log_dir: Path, attack: Attack) -> Path:
    return log_dir / f"outsider-{attack.label}.json"


def outsider_argv(
    program: list[str],
    attack: Attack,
    *,
    manifest: Path,
    log_dir: Path,
    transport: list[str],
    tls_ca: Path | None = None,
) -> list[str]:
    """The command line of one outsider: `program` (`swarm-adversary`, or a Python and
    `-m adversary.cli`) and its flags, its files at the paths it sees them under."""
    argv = [*program, "outsider", *attack_flags(attack)]
    argv += ["--manifest", str(manifest), "--stats", str(stats_path(log_dir, attack))]
    if attack.mode == "sniff":
        argv += ["--out", str(records_path(log_dir, attack))]
    if tls_ca is not None:
        argv += ["--tls-ca", str(tls_ca)]
    return [*argv, "--no-multicast", *transport]


def records_path(log_dir: Path, attack: Attack) -> Path:
    """Where a sniffer writes what it heard."""
    return log_dir / f"outsider-{attack.label}.jsonl"


def clear_stale(log_dir: Path, attack: Attack) -> None:
    """Remove a previous run's stats of `attack`, which must never pass for this run's
    (the launcher clears old logs by suffix, and stats are .json)."""
    stats_path(log_dir, attack).unlink(missing_ok=True)


def outsider_reports(log_dir: Path, attacks: tuple[Attack, ...]) -> list[dict[str, Any]]:
    """Each outsider as planned and, if it wrote them, its stats (else `stats: null`:
    it never ran to its end, which is worth seeing)."""
    reports = []
    for attack in attacks:
        try:
            stats = json.loads(stats_path(log_dir, attack).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            stats = None
        reports.append({"planned": to_mapping(with_defaults(attack)), "stats": stats})
    return reports
