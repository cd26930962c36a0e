"""Every bad file and flag of `swarm`, `swarmd` and `swarm-adversary`, in one table.

Each row damages a fresh copy of one planned mission (or writes a bad side file),
calls the program's `main([...])` and asserts three things:
- the documented exit code (2: bad usage or input, before anything starts);
- exactly one error line on stderr, `<program>[ <command>]: error: ...`, saying what
  the row expects, and no traceback (argparse's own usage lines may precede it);
- nothing half-written: the whole directory tree is byte for byte as before.

Every row must be refused before any socket is opened or process started, which is
what lets this table live in tests/unit. Rows that need a real disk (full, read-only)
or a real exit are in tests/integration/test_bad_disks.py.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import pytest

from adversary.cli import main as adversary_main
from launcher.cli.swarm import main as swarm_main
from launcher.planning.output import write_mission
from launcher.planning.plan import PlanRequest, plan_mission
from swarmd.cli import main as swarmd_main

MAINS: dict[str, Callable[[Sequence[str]], int]] = {
    "swarm": swarm_main,
    "swarmd": swarmd_main,
    "swarm-adversary": adversary_main,
}
DRONES = 7
Damage = Callable[[Path, Path], None]  # (mission dir, scratch dir) -> None


@dataclass(frozen=True)
class Case:
    name: str
    program: str
    argv: tuple[str, ...]  # "{m}": the mission copy, "{t}": the scratch directory
    says: str  # a regular expression the error line must match
    damage: Damage | None = None
    code: int = 2


# ---------------------------------------------------------------- ways to damage files


def truncate(rel: str) -> Damage:
    def damage(m: Path, t: Path) -> None:
        path = m / rel
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])

    return damage


def garbage(rel: str, data: bytes = b"\x00\xffnot json at all") -> Damage:
    def damage(m: Path, t: Path) -> None:
        (m / rel).write_bytes(data)

    return damage


def remove(rel: str) -> Damage:
    def damage(m: Path, t: Path) -> None:
        (m / rel).unlink()

    return damage


def directory_in_place_of(rel: str) -> Damage:
    """An unreadable file: root reads past mode bits, so make it a directory."""

    def damage(m: Path, t: Path) -> None:
        (m / rel).unlink()
        (m / rel).mkdir()

    return damage


def copy(src: str, dst: str) -> Damage:
    def damage(m: Path, t: Path) -> None:
        shutil.copy(m / src, m / dst)

    return damage


def edit_json(rel: str, change: Callable[[dict[str, object]], None]) -> Damage:
    def damage(m: Path, t: Path) -> None:
        data = json.loads((m / rel).read_text())
        change(data)
        (m / rel).write_text(json.dumps(data))

    return damage


def side_file(name: str, content: object) -> Damage:
    """Write scratch file `name`: JSON of `content`, or `content` itself if bytes."""

    def damage(m: Path, t: Path) -> None:
        data = content if isinstance(content, bytes) else json.dumps(content).encode()
        (t / name).write_bytes(data)

    return damage


def other_mission(rel: str) -> Damage:
    """`rel` taken from another mission of the same shape."""

    def damage(m: Path, t: Path) -> None:
        shutil.copy(OTHER[0] / rel, m / rel)

    return damage


def results_is_a_file(m: Path, t: Path) -> None:
    (m / "results").write_text("not a directory")


def chmod_key(mode: int) -> Damage:
    def damage(m: Path, t: Path) -> None:
        os.chmod(m / "tls" / "drone-0.key", mode)

    return damage


def foreign_certificate(m: Path, t: Path) -> None:
    for suffix in (".pem", ".key"):
        shutil.copy(OTHER[0] / "tls" / f"drone-0{suffix}", m / "tls" / f"drone-0{suffix}")


def expired_certificate(m: Path, t: Path) -> None:
    import datetime

    from launcher.deploy import pki

    mission_id = json.loads((m / "manifest.json").read_text())["mission_id"]
    shutil.rmtree(m / "tls")
    long_ago = datetime.datetime.now(datetime.UTC) - datetime.timedelta(days=400)
    pki.issue(m / "tls", mission_id, ["drone-0"], validity_days=30, now=long_ago)


def mission_file(rel: str) -> list[tuple[str, Damage, str]]:
    """The damages every mission file must survive, with what the error must say."""
    name = re.escape(rel.rsplit("/", 1)[-1])
    return [
        ("missing", remove(rel), name),
        ("truncated", truncate(rel), name),
        ("garbage", garbage(rel), name),
        ("empty", garbage(rel, b""), name),
        ("not an object", garbage(rel, b"[1, 2]"), name),
        ("unreadable", directory_in_place_of(rel), name),
    ]


# ---------------------------------------------------------------- the table

SWARMD = ("--manifest", "{m}/manifest.json", "--clue", "{m}/clues/drone-0.json")
ZOMBIE = ("zombie", "--strategy", "random", *SWARMD)
EMITTER = ("emitter", "--manifest", "{m}/manifest.json", "--kind", "jam", "--id", "j1")
EMIT_AT = (*EMITTER, "--pos=10,10", "--range", "50")
OUTSIDER = ("outsider", "flood", "--manifest", "{m}/manifest.json")
PLAN = ("plan", "--out", "{t}/new", "--drones", "7", "--dim", "2")


def _file_cases() -> list[Case]:
    cases = []
    for rel in ("manifest.json", "clues/drone-0.json", "clues/drone-4.json", "truth.json"):
        for what, damage, says in mission_file(rel):
            cases.append(Case(f"run: {rel} {what}", "swarm", ("run", "{m}"), says, damage))
            cases.append(Case(f"sim: {rel} {what}", "swarm", ("sim", "{m}"), says, damage))
            if rel != "truth.json":  # a drone never reads the truth
                clue = rel if rel.startswith("clues/") else "clues/drone-0.json"
                argv = ("--manifest", "{m}/manifest.json", "--clue", "{m}/" + clue)
                cases.append(Case(f"swarmd: {rel} {what}", "swarmd", argv, says, damage))
    return cases


CASES: list[Case] = [
    *_file_cases(),
    # A clue in another drone's file, another mission's files, an edited manifest.
    Case(
        "run: drone 3's clue in drone-5.json",
        "swarm",
        ("run", "{m}"),
        "drone-5.json: holds drone 3's clue, not drone 5's",
        copy("clues/drone-3.json", "clues/drone-5.json"),
    ),
    Case(
        "run --containers: a swapped clue",
        "swarm",
        ("run", "{m}", "--containers"),
        "holds drone 3's clue",
        copy("clues/drone-3.json", "clues/drone-5.json"),
    ),
    Case(
        "run --vehicle ardupilot: a swapped clue",
        "swarm",
        ("run", "{m}", "--vehicle", "ardupilot", "--mavlink-base", "tcp:127.0.0.1:5760"),
        "holds drone 3's clue",
        copy("clues/drone-3.json", "clues/drone-5.json"),
    ),
    Case(
        "sim: a swapped clue",
        "swarm",
        ("sim", "{m}"),
        "holds drone 3's clue",
        copy("clues/drone-3.json", "clues/drone-5.json"),
    ),
    Case(
        "deploy compose: a swapped clue",
        "swarm",
        ("deploy", "compose", "{m}", "--out", "{t}/compose.yaml"),
        "holds drone 3's clue",
        copy("clues/drone-3.json", "clues/drone-5.json"),
    ),
    Case(
        "run: another mission's clue",
        "swarm",
        ("run", "{m}"),
        "drone-2.json",
        other_mission("clues/drone-2.json"),
    ),
    Case(
        "run: another mission's truth",
        "swarm",
        ("run", "{m}"),
        "truth.json",
        other_mission("truth.json"),
    ),
    Case(
        "swarmd: another mission's clue",
        "swarmd",
        SWARMD,
        "drone-0.json",
        other_mission("clues/drone-0.json"),
    ),
    Case(
        "run: a re-signed, edited manifest",
        "swarm",
        ("run", "{m}"),
        "signature|authority",
        edit_json("manifest.json", lambda d: d.update(tolerance_m=500.0)),
    ),
    Case(
        "swarmd: a manifest with an unknown key",
        "swarmd",
        SWARMD,
        "unknown key",
        edit_json("manifest.json", lambda d: d.update(extra=1)),
    ),
    Case("run: no mission there", "swarm", ("run", "{t}/nowhere"), "no manifest.json"),
    Case(
        "run: results is a file", "swarm", ("run", "{m}"), "cannot write there", results_is_a_file
    ),
    Case(
        "sim: results is a file", "swarm", ("sim", "{m}"), "cannot write there", results_is_a_file
    ),
    # swarm plan: sizes, numbers, paths, --out.
    Case(
        "plan: 100000 drones",
        "swarm",
        ("plan", "--out", "{t}/new", "--drones", "100000"),
        "at most 256",
    ),
    Case(
        "plan: 257 drones", "swarm", ("plan", "--out", "{t}/new", "--drones", "257"), "at most 256"
    ),
    Case(
        "plan: 2 drones in 2-D",
        "swarm",
        ("plan", "--out", "{t}/new", "--drones", "2", "--dim", "2"),
        "--drones",
    ),
    Case("plan: -5 drones", "swarm", ("plan", "--out", "{t}/new", "--drones", "-5"), "--drones"),
    Case(
        "plan: --out is a file",
        "swarm",
        ("plan", "--out", "{t}/afile", "--drones", "7"),
        "not a directory",
        side_file("afile", b"x"),
    ),
    Case(
        "plan: --out below a file",
        "swarm",
        ("plan", "--out", "{t}/afile/m", "--drones", "7"),
        "cannot write there",
        side_file("afile", b"x"),
    ),
    Case(
        "plan: --out holds a mission", "swarm", ("plan", "--out", "{m}", "--drones", "7"), "--force"
    ),
    *[
        Case(f"plan: {flag} {value}", "swarm", (*PLAN, flag, value), re.escape(flag))
        for flag, value in [
            ("--waypoints", "0"),
            ("--waypoints", "-3"),
            ("--waypoints", "100000000"),
            ("--sigma", "-1"),
            ("--sigma", "nan"),
            ("--sigma", "inf"),
            ("--tolerance", "0"),
            ("--tolerance", "nan"),
            ("--tolerance", "inf"),
            ("--radius-min", "0"),
            ("--radius-min", "nan"),
            ("--radius-max", "inf"),
            ("--radius-min", "500"),  # above --radius-max's 1000 default? no: below; see next
            ("--error-ratio", "nan"),
            ("--error-ratio", "0"),
            ("--elevation-max", "nan"),
            ("--elevation-max", "0"),
            ("--faults", "x"),
            ("--faults", "-1"),
            ("--slack", "-1"),
            ("--seed", "-1"),
            ("--launch", "1,2,3"),
            ("--launch", "nan,0"),
            ("--origin", "46,6"),
            ("--origin", "91,0,0"),
            ("--origin", "nan,0,0"),
            ("--dim", "4"),
            ("--fault-mode", "sometimes"),
        ]
        if (flag, value) != ("--radius-min", "500")
    ],
    Case(
        "plan: --radius-min above --radius-max",
        "swarm",
        (*PLAN, "--radius-min", "900", "--radius-max", "100"),
        "radius",
    ),
    Case("plan: --path missing", "swarm", (*PLAN, "--path", "{t}/none.json"), "--path"),
    Case(
        "plan: --path truncated",
        "swarm",
        (*PLAN, "--path", "{t}/p.json"),
        "--path",
        side_file("p.json", b'{"waypoints_enu_m": [[1, 2], [3'),
    ),
    Case(
        "plan: --path garbage",
        "swarm",
        (*PLAN, "--path", "{t}/p.json"),
        "--path",
        side_file("p.json", b"\xff\xfe\x00"),
    ),
    Case(
        "plan: --path wrong width",
        "swarm",
        (*PLAN, "--path", "{t}/p.json"),
        "--path",
        side_file("p.json", {"waypoints_enu_m": [[1, 2, 3]]}),
    ),
    Case(
        "plan: --path NaN",
        "swarm",
        (*PLAN, "--path", "{t}/p.json"),
        "--path",
        side_file("p.json", b'{"waypoints_enu_m": [[NaN, 2]]}'),
    ),
    # swarm run: flags.
    *[
        Case(f"run: {flag} {value}", "swarm", ("run", "{m}", flag, value), re.escape(flag))
        for flag, value in [
            ("--zombies", "-1"),
            ("--zombies", "8"),
            ("--from-step", "-1"),
            ("--from-step", "2"),
            ("--time-scale", "0"),
            ("--time-scale", "-1"),
            ("--time-scale", "nan"),
            ("--time-scale", "inf"),
            ("--lease", "0"),
            ("--lease", "nan"),
            ("--start-wait", "-1"),
            ("--start-wait", "nan"),
            ("--start-wait", "inf"),
            ("--timeout", "0"),
            ("--timeout", "-1"),
            ("--timeout", "nan"),
            ("--timeout", "inf"),
            ("--test-drop-fraction", "1"),
            ("--test-drop-fraction", "-0.1"),
            ("--test-drop-fraction", "nan"),
            ("--strategy", "nonsense"),
            ("--topology", "mesh"),
            ("--zenoh-config", "{t}/none.json5"),
            ("--emitters", "{t}/none.json"),
            ("--faults", "{t}/none.json"),
            ("--altitude-m", "30"),  # an autopilot flag without --vehicle ardupilot
            ("--gcs", "tcp:1.2.3.4"),
        ]
    ],
    *[
        Case(
            f"run: --emitters {what}",
            "swarm",
            ("run", "{m}", "--emitters", "{t}/e.json"),
            "e.json",
            side_file("e.json", content),
        )
        for what, content in [
            ("truncated", b'{"emitters": [{"emitter_id": "j'),
            ("garbage", b"\x00\x01\x02"),
            ("not an object", [1, 2]),
            ("unknown key", {"emitters": [], "extra": 1}),
            (
                "wrong dimension",
                {
                    "emitters": [
                        {"emitter_id": "j", "kind": "jam", "pos_enu_m": [1, 2, 3], "range_m": 5}
                    ]
                },
            ),
            (
                "NaN range",
                b'{"emitters": [{"emitter_id": "j", "kind": "jam", '
                b'"pos_enu_m": [1, 2], "range_m": NaN}]}',
            ),
            (
                "negative range",
                {
                    "emitters": [
                        {"emitter_id": "j", "kind": "jam", "pos_enu_m": [1, 2], "range_m": -5}
                    ]
                },
            ),
            (
                "duplicate ids",
                {
                    "emitters": [
                        {"emitter_id": "j", "kind": "jam", "pos_enu_m": [1, 2], "range_m": 5},
                        {"emitter_id": "j", "kind": "jam", "pos_enu_m": [1, 2], "range_m": 5},
                    ]
                },
            ),
        ]
    ],
    *[
        Case(
            f"run: --faults {what}",
            "swarm",
            ("run", "{m}", "--faults", "{t}/f.json"),
            "f.json|--faults",
            side_file("f.json", content),
        )
        for what, content in [
            ("truncated", b'{"faults": [{"kind": "ki'),
            ("garbage", b"\xff\xff"),
            ("not an object", [1]),
            ("unknown kind", {"faults": [{"kind": "explode", "drones": [1], "at_s": 1}]}),
            ("drone outside the roster", {"faults": [{"kind": "kill", "drones": [99], "at_s": 1}]}),
            ("negative time", {"faults": [{"kind": "kill", "drones": [1], "at_s": -1}]}),
        ]
    ],
    # swarm run: vehicles and conflicting flags.
    Case(
        "run: ardupilot with no autopilot source",
        "swarm",
        ("run", "{m}", "--vehicle", "ardupilot"),
        "--sitl",
    ),
    Case(
        "run: --sitl missing binary",
        "swarm",
        ("run", "{m}", "--vehicle", "ardupilot", "--sitl", "{t}/arducopter"),
        "arducopter",
    ),
    Case(
        "run: --mavlink-base and --mavlink-map",
        "swarm",
        (
            "run",
            "{m}",
            "--vehicle",
            "ardupilot",
            "--mavlink-base",
            "tcp:127.0.0.1:5760",
            "--mavlink-map",
            "{t}/map.json",
        ),
        "exclude each other",
    ),
    Case(
        "run: --mavlink-base bad URL",
        "swarm",
        ("run", "{m}", "--vehicle", "ardupilot", "--mavlink-base", "carrier-pigeon"),
        "mavlink",
    ),
    Case(
        "run: --ready-timeout 0",
        "swarm",
        (
            "run",
            "{m}",
            "--vehicle",
            "ardupilot",
            "--mavlink-base",
            "tcp:127.0.0.1:5760",
            "--ready-timeout",
            "0",
        ),
        "--ready-timeout",
    ),
    Case(
        "run: --altitude-m nan",
        "swarm",
        (
            "run",
            "{m}",
            "--vehicle",
            "ardupilot",
            "--mavlink-base",
            "tcp:127.0.0.1:5760",
            "--altitude-m",
            "nan",
        ),
        "--altitude-m",
    ),
    *[
        Case(
            f"run: --mavlink-map {what}",
            "swarm",
            ("run", "{m}", "--vehicle", "ardupilot", "--mavlink-map", "{t}/map.json"),
            "--mavlink-map",
            damage,
        )
        for what, damage in [
            ("missing", None),
            ("truncated", side_file("map.json", b'{"0": "tcp:127.0.0.1:57')),
            ("garbage", side_file("map.json", b"\xff\x00")),
            ("not an object", side_file("map.json", ["tcp:127.0.0.1:5760"])),
            (
                "a drone short",
                side_file(
                    "map.json", {str(i): f"tcp:127.0.0.1:{5760 + i}" for i in range(DRONES - 1)}
                ),
            ),
            (
                "a drone outside the roster",
                side_file(
                    "map.json", {str(i): f"tcp:127.0.0.1:{5760 + i}" for i in range(DRONES + 1)}
                ),
            ),
            ("a bad URL", side_file("map.json", {str(i): "pigeon" for i in range(DRONES)})),
            (
                "one URL twice",
                side_file("map.json", {str(i): "tcp:127.0.0.1:5760" for i in range(DRONES)}),
            ),
        ]
    ],
    Case(
        "run: --containers with an autopilot",
        "swarm",
        (
            "run",
            "{m}",
            "--containers",
            "--vehicle",
            "ardupilot",
            "--mavlink-base",
            "tcp:127.0.0.1:5760",
        ),
        "--containers|ardupilot",
    ),
    # swarm sim, deploy, demo, experiment: flags.
    *[
        Case(f"sim: {flag} {value}", "swarm", ("sim", "{m}", flag, value), re.escape(flag))
        for flag, value in [
            ("--loss", "1"),
            ("--loss", "-0.5"),
            ("--loss", "nan"),
            ("--burst", "0.5"),
            ("--burst", "nan"),
            ("--burst", "inf"),
            ("--zombies", "99"),
            ("--from-step", "9"),
        ]
    ],
    Case(
        "deploy compose: --out is a directory",
        "swarm",
        ("deploy", "compose", "{m}", "--out", "{t}"),
        "--out",
    ),
    Case("demo: --time-scale x", "swarm", ("demo", "--time-scale", "x"), "--time-scale"),
    Case("no command", "swarm", (), "(?i)command"),
    Case("unknown command", "swarm", ("fly",), "fly"),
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
    # swarm router, swarm deploy certs, the emitter's credential.
    *[
        Case(f"router: {' '.join(extra)}", "swarm", ("router", "--no-multicast", *extra), says)
        for extra, says in [
            (("--lease", "nan"), "lease"),
            (("--lease", "0"), "lease"),
            (("--lease", "inf"), "lease"),
            (("--listen", "bogus"), "endpoint"),
            (("--zenoh-config", "{t}/none"), "--zenoh-config"),
            (("--manifest", "{m}/manifest.json"), "--manifest"),
            (("--tls", "{t}/none", "--manifest", "{m}/manifest.json"), "--tls"),
        ]
    ],
    Case(
        "deploy certs: a truncated manifest",
        "swarm",
        ("deploy", "certs", "{m}"),
        "manifest.json",
        truncate("manifest.json"),
    ),
    Case(
        "deploy certs: --days 0",
        "swarm",
        ("deploy", "certs", "{m}", "--days", "0"),
        "days|validity",
    ),
    Case(
        "emitter: a truncated credential",
        "swarm-adversary",
        (*EMIT_AT, "--credential", "{t}/c.json"),
        "c.json",
        side_file("c.json", b'{"format": "geo'),
    ),
    Case(
        "emitter: a missing credential",
        "swarm-adversary",
        (*EMIT_AT, "--credential", "{t}/c.json"),
        "c.json",
    ),
]

OTHER: list[Path] = []  # another mission of the same shape, for the foreign-file rows


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from launcher.deploy import pki

    def plan(seed: int) -> Path:
        out = tmp_path_factory.mktemp(f"mission-{seed}")
        mission = plan_mission(PlanRequest(drones=DRONES, dim=2, seed=seed, waypoints=2))
        write_mission(out, mission)
        pki.issue(out / "tls", mission.manifest.mission_id, pki.identities(DRONES))
        return out

    OTHER[:] = [plan(11)]
    return plan(10)


def _tree(root: Path) -> dict[str, tuple[int, bytes | None]]:
    """Every path below `root`: its mode and, for a file, its bytes."""
    out: dict[str, tuple[int, bytes | None]] = {}
    for path in sorted(root.rglob("*")):
        data = path.read_bytes() if path.is_file() else None
        out[str(path.relative_to(root))] = (path.stat().st_mode, data)
    return out


def _error_lines(stderr: str, program: str) -> list[str]:
    """stderr's lines, less argparse's usage block (which precedes its error line)."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    if lines and lines[0].startswith("usage:"):
        lines = [line for line in lines if not line.startswith(("usage:", " "))]
    return lines


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_is_one_line_and_an_exit_code_and_writes_nothing(
    case: Case, planned: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mission = Path(shutil.copytree(planned, tmp_path / "m", symlinks=True))
    scratch = tmp_path / "t"
    scratch.mkdir()
    if case.damage is not None:
        case.damage(mission, scratch)
    before = _tree(tmp_path)
    argv = [a.replace("{m}", str(mission)).replace("{t}", str(scratch)) for a in case.argv]
    capsys.readouterr()
    code = MAINS[case.program](argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in err + out
    lines = _error_lines(err, case.program)
    assert len(lines) == 1, f"expected one error line, got {lines!r}"
    [line] = lines
    assert re.match(rf"{re.escape(case.program)}( [a-z]+)?: error: ", line), line
    assert re.search(case.says, line), f"{line!r} does not say {case.says!r}"
    assert code == case.code, line
    assert _tree(tmp_path) == before, "something was written"
