"""Rows: `swarmd` and `swarm-adversary` (zombie, emitter, outsider) flags, files and TLS files."""

from __future__ import annotations

import re

from tests.unit.bad_input.damage import (
    EMIT_AT,
    EMITTER,
    OUTSIDER,
    SWARMD,
    ZOMBIE,
    Case,
    chmod_key,
    expired_certificate,
    foreign_certificate,
    remove,
    side_file,
    truncate,
)

AGENT_CASES: list[Case] = [
    # swarmd: flags.
    *[
        Case(f"swarmd: {flag} {value}", "swarmd", (*SWARMD, flag, value), re.escape(flag))
        for flag, value in [
            ("--time-scale", "0"),
            ("--time-scale", "-2"),
            ("--time-scale", "nan"),
            ("--time-scale", "inf"),
            ("--lease", "0"),
            ("--lease", "nan"),
            ("--start-wait", "-1"),
            ("--start-wait", "nan"),
            ("--vehicle", "hovercraft"),
            ("--vehicle", "ardupilot"),
            ("--mavlink", "tcp:127.0.0.1:5760"),
            ("--test-drop-fraction", "1"),
            ("--test-drop-fraction", "nan"),
            ("--gcs", "udpout:nowhere"),
            ("--log", "{t}/no/such/dir/drone.jsonl"),
            ("--zenoh-config", "{t}/none.json5"),
            ("--mode", "satellite"),
            ("--tls", "{t}/no-tls"),
        ]
    ],
    Case("swarmd: --log is a directory", "swarmd", (*SWARMD, "--log", "{t}"), "--log"),
    Case(
        "swarmd: --ready-timeout 0",
        "swarmd",
        (
            *SWARMD,
            "--vehicle",
            "ardupilot",
            "--mavlink",
            "tcp:127.0.0.1:5760",
            "--ready-timeout",
            "0",
        ),
        "--ready-timeout",
    ),
    Case(
        "swarmd: --altitude-m nan",
        "swarmd",
        (
            *SWARMD,
            "--vehicle",
            "ardupilot",
            "--mavlink",
            "tcp:127.0.0.1:5760",
            "--altitude-m",
            "nan",
        ),
        "altitude",
    ),
    Case(
        "swarmd: --mavlink bad URL",
        "swarmd",
        (*SWARMD, "--vehicle", "ardupilot", "--mavlink", "pigeon"),
        "pigeon|URL|url",
    ),
    Case("swarmd: no --clue", "swarmd", ("--manifest", "{m}/manifest.json"), "--clue"),
    # swarmd and zombies under TLS: a wrong, an expired, an exposed certificate.
    Case(
        "swarmd: another mission's certificate",
        "swarmd",
        (*SWARMD, "--tls", "{m}/tls"),
        "drone-0",
        foreign_certificate,
    ),
    Case(
        "swarmd: an expired certificate",
        "swarmd",
        (*SWARMD, "--tls", "{m}/tls"),
        "expired|date|valid",
        expired_certificate,
    ),
    Case(
        "swarmd: a key readable by others",
        "swarmd",
        (*SWARMD, "--tls", "{m}/tls"),
        "drone-0.key",
        chmod_key(0o644),
    ),
    Case(
        "zombie: a key readable by its group",
        "swarm-adversary",
        (*ZOMBIE, "--tls", "{m}/tls"),
        "drone-0.key",
        chmod_key(0o640),
    ),
    # swarm-adversary zombie: its own flags, and the daemon's.
    *[
        Case(f"zombie: {' '.join(extra)}", "swarm-adversary", (*ZOMBIE, *extra), says)
        for extra, says in [
            (("--from-step", "5"), "--from-step"),
            (("--from-step", "-1"), "--from-step"),
            (("--coalition", "1,x"), "--coalition"),
            (("--coalition", "99"), "--coalition"),
            (("--time-scale", "nan"), "--time-scale"),
            (("--lease", "-1"), "--lease"),
        ]
    ],
    Case(
        "zombie: unknown strategy",
        "swarm-adversary",
        ("zombie", "--strategy", "sulk", *SWARMD),
        "--strategy",
    ),
    Case(
        "zombie: a truncated clue",
        "swarm-adversary",
        ZOMBIE,
        "drone-0.json",
        truncate("clues/drone-0.json"),
    ),
    # swarm-adversary emitter.
    *[
        Case(f"emitter: {' '.join(extra)}", "swarm-adversary", (*EMITTER, *extra), says)
        for extra, says in [
            (("--pos=10,10", "--range", "-1"), "range"),
            (("--pos=10,10", "--range", "nan"), "range"),
            (("--pos=10,10", "--range", "inf"), "range"),
            (("--pos=10", "--range", "5"), "--pos"),
            (("--pos=nan,1", "--range", "5"), "--pos"),
            (("--pos=10,10", "--range", "5", "--period", "0"), "--period"),
            (("--pos=10,10", "--range", "5", "--for", "nan"), "--for"),
            (("--pos=10,10", "--range", "5", "--for", "-1"), "--for"),
            (("--pos=10,10", "--range", "5", "--drift=1"), "--drift"),
            (("--pos=10,10", "--range", "5", "--max", "nan"), "max|offset"),
            (("--pos=10,10", "--range", "5", "--zenoh-config", "{t}/none"), "--zenoh-config"),
            (("--pos=10,10", "--range", "5", "--bogus"), "unrecognized"),
        ]
    ],
    Case(
        "emitter: a bad id",
        "swarm-adversary",
        (
            "emitter",
            "--manifest",
            "{m}/manifest.json",
            "--kind",
            "jam",
            "--id",
            "a/b",
            "--pos=1,1",
            "--range",
            "5",
        ),
        "id",
    ),
    Case(
        "emitter: unknown kind",
        "swarm-adversary",
        (
            "emitter",
            "--manifest",
            "{m}/manifest.json",
            "--kind",
            "laser",
            "--id",
            "x",
            "--pos=1,1",
            "--range",
            "5",
        ),
        "--kind",
    ),
    Case(
        "emitter: truncated manifest",
        "swarm-adversary",
        EMIT_AT,
        "manifest.json",
        truncate("manifest.json"),
    ),
    Case(
        "emitter: missing manifest",
        "swarm-adversary",
        EMIT_AT,
        "manifest.json",
        remove("manifest.json"),
    ),
    Case("adversary: no command", "swarm-adversary", (), "(?i)command"),
    # swarm-adversary outsider.
    *[
        Case(f"outsider: {' '.join(extra)}", "swarm-adversary", (*OUTSIDER, *extra), says)
        for extra, says in [
            (("--rate", "0"), "rate"),
            (("--rate", "-5"), "rate"),
            (("--rate", "nan"), "rate"),
            (("--rate", "inf"), "rate"),
            (("--for", "nan"), "for"),
            (("--for", "0"), "for"),
            (("--start-after", "-1"), "start"),
            (("--start-after", "nan"), "start"),
            (("--keys", "everything"), "keys|famil"),
            (("--zenoh-config", "{t}/none"), "--zenoh-config"),
            (("--tls-cert", "{m}/tls/drone-0.pem"), "--tls-key|--tls-cert"),
        ]
    ],
    Case(
        "outsider: unknown mode",
        "swarm-adversary",
        ("outsider", "smash", "--manifest", "{m}/manifest.json"),
        "MODE|smash",
    ),
    Case(
        "outsider: a victim outside the roster",
        "swarm-adversary",
        ("outsider", "impersonate", "--manifest", "{m}/manifest.json", "--victim", "99"),
        "victim|99",
    ),
    Case(
        "outsider: a truncated manifest",
        "swarm-adversary",
        OUTSIDER,
        "manifest.json",
        truncate("manifest.json"),
    ),
    Case(
        "outsider: a truncated stolen clue",
        "swarm-adversary",
        (
            "outsider",
            "forge",
            "--manifest",
            "{m}/manifest.json",
            "--stolen-clue",
            "{m}/clues/drone-1.json",
        ),
        "drone-1.json",
        truncate("clues/drone-1.json"),
    ),
    *[
        Case(
            f"run: --outsiders {what}",
            "swarm",
            ("run", "{m}", "--outsiders", "{t}/o.json"),
            "o.json|--outsiders",
            damage,
        )
        for what, damage in [
            ("missing", None),
            ("truncated", side_file("o.json", b'{"outsiders": [{"mode": "fl')),
            ("garbage", side_file("o.json", b"\xff\xfe")),
            ("unknown key", side_file("o.json", {"outsiders": [{"mode": "sniff", "x": 1}]})),
            ("unknown mode", side_file("o.json", {"outsiders": [{"mode": "smash"}]})),
            (
                "negative rate",
                side_file("o.json", {"outsiders": [{"mode": "flood", "rate_hz": -1}]}),
            ),
            (
                "two of one name",
                side_file("o.json", {"outsiders": [{"mode": "sniff"}, {"mode": "sniff"}]}),
            ),
        ]
    ],
]
