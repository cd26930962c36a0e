"""Rows: `swarm plan`, `run`, `sim`, `deploy`, `demo` and `router` flags and side files."""

from __future__ import annotations

import re

from tests.unit.bad_input.damage import (
    DRONES,
    EMIT_AT,
    PLAN,
    Case,
    side_file,
    truncate,
)

LAUNCHER_CASES: list[Case] = [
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
    Case("run: --tls with --no-tls", "swarm", ("run", "{m}", "--tls", "--no-tls"), "contradict"),
    Case("run: --tls with peers", "swarm", ("run", "{m}", "--tls", "--topology", "peer"), "--tls"),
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
    Case(
        "deploy compose: --out below a file",
        "swarm",
        ("deploy", "compose", "{m}", "--out", "{t}/afile/c.yml"),
        "cannot write there",
        side_file("afile", b"x"),
    ),
    Case("demo: --time-scale x", "swarm", ("demo", "--time-scale", "x"), "--time-scale"),
    *[
        Case(
            f"demo: --time-scale {value}",
            "swarm",
            ("demo", "--out", "{t}/demo", "--time-scale", value),
            "--time-scale",
        )
        for value in ("nan", "0", "-1", "inf")
    ],
    Case("demo: --seed -1", "swarm", ("demo", "--out", "{t}/demo", "--seed", "-1"), "--seed"),
    *[
        Case(
            f"experiment: {' '.join(extra)}",
            "swarm",
            ("experiment", "campaign", "--trials", "10", "--out", "{t}/ex", *extra),
            says,
            side_file("afile", b"x"),
        )
        for extra, says in [
            (("--lambdas", "nan,1"), "--lambdas"),
            (("--lambdas", "1"), "--lambdas"),
            (("--trials", "0"), "--trials"),
            (("--waypoints", "0"), "--waypoints"),
            (("--seed", "-1"), "--seed"),
            (("--confidence", "nan"), "--confidence"),
            (("--drones", "5:10:0"), "--drones"),
            (("--simulate", "--sim-radius", "nan"), "--sim-radius"),
            (("--out", "{t}/afile"), "--out"),
            (("--out", "{t}/afile/below"), "--out"),
        ]
    ],
    Case("no command", "swarm", (), "(?i)command"),
    Case("unknown command", "swarm", ("fly",), "fly"),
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
