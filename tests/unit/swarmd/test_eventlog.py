"""The event log's schema (swarmd.eventlog): every kind round-trips, the lines keep
their documented shape, and every malformed input is a LogFormatError naming the line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarmd import eventlog as el
from swarmd.core.messages import DroneId
from swarmd.errors import SwarmError

A, B, C = DroneId(0), DroneId(1), DroneId(7)
REPORTS = ((A, (1.0, 2.0, 3.0)), (C, (-4.5, 0.0, 1e6)))
SAMPLES: dict[type[el.Record], el.Record] = {
    el.Header: el.Header(el.SCHEMA_VERSION),
    el.Start: el.Start("m-1", pid=4242, time_scale=10.0, roster=(A, B, C), alive=(A, C),
                       waited_s=0.5),
    el.Membership: el.Membership(alive=(A, B)),
    el.PhaseChanged: el.PhaseChanged(step=1, attempt=2, phase="commit"),
    el.Fly: el.Fly(step=0, target_enu_m=(10.0, -20.5)),
    el.Revealed: el.Revealed(step=1, attempt=0),
    el.Decided: el.Decided(1, 0, (5.0, 6.0, 7.0), inliers=(A,), outliers=(C,), adopted=False,
                           reports=REPORTS, threshold=2),
    el.Abstained: el.Abstained(1, 1, "no_support", REPORTS, threshold=3),
    el.Withdrew: el.Withdrew(step=2, attempt=0, reason="no_fix"),
    el.Excluded: el.Excluded(step=1, excluded=C, reason="equivocation"),
    el.EvidenceWithheld: el.EvidenceWithheld(accused=C, reason="bad_signature"),
    el.Aborted: el.Aborted(step=2, reason="too_many_attempts"),
    el.Finished: el.Finished(waypoint_enu_m=(7.0, 8.0)),
    el.VehicleState: el.VehicleState(state="pilot", reason="the autopilot switched to RTL"),
    el.Position: el.Position(pos_enu_m=(1.5, -2.0, 30.25)),
    el.Exit: el.Exit(1, "aborted", rejections={"bad_mac": 2, "stale_step": 40},
                     queue_overflow=0, outsiders={"replay": 3, "bad_mac": 9},
                     recovery={"asks_sent": 2, "commits_vouched": 1}),
}  # fmt: skip
ENVELOPE = {"t_wall": 1000.0, "t_mission": 3.0, "drone": 1}
V = el.SCHEMA_VERSION


def write(path: Path, records: list[el.Record], drone: int = 1) -> None:
    log = el.EventLog(path, drone, wall_clock=lambda: 1000.0)
    for i, record in enumerate(records):
        log.write(record, float(i))
    log.close()


def line(event: str, **fields: object) -> str:
    return json.dumps(ENVELOPE | {"event": event} | fields)


HEADER = line("header", schema_version=el.SCHEMA_VERSION)


def read_text(tmp_path: Path, text: str) -> list[el.Entry]:
    path = tmp_path / "drone-1.jsonl"
    path.write_text(text, encoding="utf-8")
    return el.read_log(path)


# ---- writing and reading back ----------------------------------------------------------------


def test_every_record_kind_has_a_sample() -> None:
    assert set(SAMPLES) == set(el.RECORD_TYPES)
    assert set(el.KINDS) == {cls.kind for cls in el.RECORD_TYPES}


def test_every_record_kind_round_trips(tmp_path: Path) -> None:
    path = tmp_path / "drone-1.jsonl"
    records = [r for r in SAMPLES.values() if not isinstance(r, el.Header)]
    write(path, records)
    entries = el.read_log(path)
    assert entries[0].record == el.Header(el.SCHEMA_VERSION)  # written on opening
    assert [e.record for e in entries[1:]] == records
    assert [e.line for e in entries] == list(range(1, len(records) + 2))
    assert {(e.drone, e.t_wall_s) for e in entries} == {(1, 1000.0)}
    assert [e.t_mission_s for e in entries[1:]] == [float(i) for i in range(len(records))]
    assert el.entries_of(entries, el.Decided) == [SAMPLES[el.Decided]]


def test_the_lines_keep_the_documented_names_and_order(tmp_path: Path) -> None:
    path = tmp_path / "drone-1.jsonl"
    write(path, [SAMPLES[el.Start], SAMPLES[el.Excluded], SAMPLES[el.Exit]])
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines[0] == (
        '{"t_wall": 1000.0, "t_mission": 0.0, "drone": 1, "event": "header", '
        f'"schema_version": {V}}}'
    )
    assert lines[1] == (
        '{"t_wall": 1000.0, "t_mission": 0.0, "drone": 1, "event": "start", "mission_id": "m-1",'
        ' "pid": 4242, "time_scale": 10.0, "roster": [0, 1, 7], "alive": [0, 7], "waited_s": 0.5}'
    )
    # "drone" is the logger; the peer it excluded is "excluded".
    assert json.loads(lines[2]) == ENVELOPE | {
        "t_mission": 1.0, "event": "excluded", "step": 1, "excluded": 7, "reason": "equivocation"
    }  # fmt: skip
    assert json.loads(lines[3])["rejections"] == {"bad_mac": 2, "stale_step": 40}


def test_the_mission_time_carries_over_when_not_given(tmp_path: Path) -> None:
    path = tmp_path / "drone-1.jsonl"
    log = el.EventLog(path, 1, wall_clock=lambda: 5.0)
    log.write(SAMPLES[el.Fly], 12.5)
    log.write(SAMPLES[el.Revealed])
    log.close()
    assert [e.t_mission_s for e in el.read_log(path)] == [0.0, 12.5, 12.5]


def test_writing_a_field_of_the_wrong_type_is_our_bug(tmp_path: Path) -> None:
    log = el.EventLog(tmp_path / "drone-1.jsonl", 1)
    with pytest.raises(TypeError):
        log.write(el.Fly(step=0, target_enu_m=("north", 2.0)))  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        log.write(el.Revealed(step=1.5, attempt=0))  # type: ignore[arg-type]
    log.close()


def test_an_appended_run_reads_on_under_its_own_header(tmp_path: Path) -> None:
    path = tmp_path / "drone-1.jsonl"
    write(path, [SAMPLES[el.Fly]])
    write(path, [SAMPLES[el.Finished]])
    kinds = [e.record.kind for e in el.read_log(path)]
    assert kinds == ["header", "fly", "header", "finished"]


# ---- the end of a file ---------------------------------------------------------------------


def test_a_half_written_last_line_is_skipped(tmp_path: Path) -> None:
    whole = line("finished", waypoint_enu_m=[7.0, 8.0])
    entries = read_text(tmp_path, f"{HEADER}\n{whole}\n{whole[:30]}")
    assert [e.record.kind for e in entries] == ["header", "finished"]


def test_a_last_line_that_lost_only_its_newline_is_read(tmp_path: Path) -> None:
    entries = read_text(tmp_path, f"{HEADER}\n{line('revealed', step=0, attempt=0)}")
    assert entries[-1].record == el.Revealed(0, 0)


def test_a_broken_last_line_with_its_newline_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(el.LogFormatError, match=r"drone-1.jsonl:2: not JSON"):
        read_text(tmp_path, f'{HEADER}\n{{"t_wall": 1\n')


def test_blank_lines_are_skipped_but_counted(tmp_path: Path) -> None:
    entries = read_text(tmp_path, f"{HEADER}\n\n{line('revealed', step=0, attempt=0)}\n")
    assert [e.line for e in entries] == [1, 3]


def test_an_unreadable_log_is_a_swarm_error(tmp_path: Path) -> None:
    with pytest.raises(SwarmError, match="cannot read"):
        el.read_log(tmp_path / "absent.jsonl")


# ---- malformed input -------------------------------------------------------------------------

REVEALED = {"step": 0, "attempt": 0}


@pytest.mark.parametrize(
    ("text", "number", "problem"),
    [
        ("", 1, "empty log: no header line"),
        ("\n\n", 1, "empty log"),
        (HEADER[:20], 1, "empty log"),  # only a half-written header
        ("not json\n", 1, "not JSON"),
        (f"{HEADER}\n[1, 2]\n", 2, "not a JSON object but a list"),
        (f"{HEADER}\nNaN\n", 2, "not JSON (NaN is not a number this log writes)"),
        (f"{HEADER}\n" + '{"step": 0}\n', 2, 'no "event" field'),
        (f"{HEADER}\n" + line("landed", **REVEALED), 2, "unknown record kind 'landed'"),
        (f"{HEADER}\n" + json.dumps(ENVELOPE | {"event": 3}), 2,
         "field 'event': expected a string, got an integer"),
        (f"{HEADER}\n" + line("revealed", step=0), 2,
         "'revealed' record: missing field(s) 'attempt'"),
        (f"{HEADER}\n" + line("revealed", **REVEALED, seen=1), 2, "extra field(s) 'seen'"),
        (f"{HEADER}\n" + json.dumps({"event": "revealed", **REVEALED}), 2,
         "missing field(s) 't_wall', 't_mission', 'drone'"),
        (f"{HEADER}\n" + line("revealed", step="0", attempt=0), 2,
         "field 'step': expected an integer, got a string"),
        (f"{HEADER}\n" + line("revealed", step=0.0, attempt=0), 2, "got a number"),
        (f"{HEADER}\n" + line("revealed", step=True, attempt=0), 2, "got a boolean"),
        (f"{HEADER}\n" + line("fly", step=0, target_enu_m=[1.0, "2"]), 2,
         "field 'target_enu_m': expected a number, got a string"),
        (f"{HEADER}\n" + line("fly", step=0, target_enu_m=None), 2, "a list of numbers, got null"),
        (f"{HEADER}\n" + line("membership", alive=[0, -1]), 2, "a drone id (an integer >= 0)"),
        (f"{HEADER}\n" + line("abstained", step=0, attempt=0, reason="x", reports=[[0, [1.0]], [1]],
         threshold=2), 2, "field 'reports': expected a report [id, position]"),
        (f"{HEADER}\n" + line("decided", step=0, attempt=0, waypoint_enu_m=[0.0], inliers=[],
         outliers=[], adopted=1, reports=[], threshold=0), 2,
         "field 'adopted': expected true or false"),
        (f"{HEADER}\n" + line("exit", code=0, reason="finished", rejections={"bad_mac": "2"},
         queue_overflow=0, outsiders={}, recovery={}), 2, "field 'rejections': expected a count"),
        (f"{HEADER}\n" + line("exit", code=0, reason="finished", rejections={},
         queue_overflow=0, outsiders={"replay": -1}, recovery={}), 2,
         "field 'outsiders': expected a count"),
        (f"{HEADER}\n" + line("exit", code=0, reason="finished", rejections={},
         queue_overflow=0, outsiders={}, recovery={"asks_sent": 1.5}), 2,
         "field 'recovery': expected a count"),
        (f"{HEADER}\n" + line("exit", code=0, reason="finished", rejections={},
         queue_overflow=0, recovery={}), 2, "missing field(s) 'outsiders'"),
        (f"{HEADER}\n" + json.dumps(ENVELOPE | {"t_wall": "now", "event": "finished",
         "waypoint_enu_m": [0.0]}), 2, "field 't_wall': expected a number, got a string"),
        (f"{HEADER}\n" + json.dumps(ENVELOPE | {"drone": 2, "event": "revealed", **REVEALED}), 2,
         "drone 2 in the log of drone 1"),
        (line("revealed", **REVEALED), 1,
         f"a 'revealed' record before the header line: not a log of schema version {V}"),
        (line("header", schema_version=V - 1), 1,
         f"schema version {V - 1}; this reader reads only version {V}"),
        (line("header", schema_version=V + 1), 1,
         f"schema version {V + 1}; this reader reads only version {V}"),
        (f"{HEADER}\n{line('header', schema_version=V + 1)}\n{line('revealed', **REVEALED)}\n",
         2, f"schema version {V + 1}"),
        (line("header", schema_version="1"), 1, "field 'schema_version': expected an integer"),
    ],
)  # fmt: skip
def test_malformed_input_is_a_log_format_error_naming_the_line(
    tmp_path: Path, text: str, number: int, problem: str
) -> None:
    with pytest.raises(el.LogFormatError) as caught:
        read_text(tmp_path, text)
    err = caught.value
    assert isinstance(err, SwarmError)
    assert (err.path, err.line) == (tmp_path / "drone-1.jsonl", number)
    assert problem in err.problem, err.problem
    assert str(err) == f"{tmp_path / 'drone-1.jsonl'}:{number}: {err.problem}"


def test_not_utf8_is_a_log_format_error(tmp_path: Path) -> None:
    path = tmp_path / "drone-1.jsonl"
    path.write_bytes(HEADER.encode() + b"\n\xff\xfe\n")
    with pytest.raises(el.LogFormatError, match=":2: not UTF-8"):
        el.read_log(path)


def test_a_record_after_a_refused_header_is_refused_too() -> None:
    reader = el.LogReader("drone-1.jsonl")
    assert reader.parse(HEADER, 1) is not None
    with pytest.raises(el.LogFormatError):
        reader.parse(line("header", schema_version=V + 1), 2)
    with pytest.raises(el.LogFormatError, match=f"after a header of schema version {V + 1}"):
        reader.parse(line("revealed", **REVEALED), 3)
    assert reader.parse(HEADER, 4) is not None  # a header of our version: read on
    assert reader.parse(line("revealed", **REVEALED), 5) is not None
