"""Rows: each mission file damaged every way (run, sim, swarmd); swapped and foreign files."""

from __future__ import annotations

from tests.unit.bad_input.damage import (
    SWARMD,
    Case,
    copy,
    edit_json,
    mission_file,
    other_mission,
    results_is_a_file,
)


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


FILE_CASES: list[Case] = [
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
]
