"""The outsider's flags and the `swarm run --outsiders` file: strict, one line per mistake."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from adversary import cli
from adversary.outsider import attack_of
from adversary.outsider_schedule import Attack, attack_flags, load_outsiders
from launcher.runner.outsiders import outsider_argv, outsider_reports
from swarmd.errors import ConfigError


def write(tmp_path: Path, data: object, name: str = "o.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def test_a_good_file_loads_with_defaults(tmp_path: Path) -> None:
    path = write(tmp_path, {"outsiders": [{"mode": "sniff"}, {"mode": "flood", "for_s": 5}]})
    sniff, flood = load_outsiders(path)
    assert sniff.label == "sniff" and sniff.rate == 0.0
    assert flood.rate == 20000.0 and flood.families == ("protocol", "liveliness", "rf")


def test_toml_too(tmp_path: Path) -> None:
    path = tmp_path / "o.toml"
    path.write_text('[[outsiders]]\nmode = "garbage"\nrate_hz = 100.0\nkeys = ["rf"]\n')
    (garbage,) = load_outsiders(path)
    assert garbage.rate == 100.0 and garbage.families == ("rf",)


@pytest.mark.parametrize(
    ("entry", "words"),
    [
        ({"mode": "flood", "rates": 1}, "unknown key(s) rates"),
        ({"mod": "flood"}, "unknown key(s) mod"),
        ({}, "mode: missing"),
        ({"mode": "dos"}, "mode must be one of"),
        ({"mode": "sniff", "rate_hz": 5}, "sends nothing at a rate"),
        ({"mode": "flood", "rate_hz": 0}, "rate_hz must be in"),
        ({"mode": "flood", "rate_hz": 1e9}, "rate_hz must be in"),
        ({"mode": "flood", "start_after_s": -1}, "start_after_s must be >= 0"),
        ({"mode": "flood", "for_s": 0}, "for_s must be a positive"),
        ({"mode": "flood", "keys": ["dns"]}, "keys must be distinct"),
        ({"mode": "flood", "keys": ["rf", "rf"]}, "keys must be distinct"),
        ({"mode": "forge", "keys": ["rf"]}, "take keys"),
        ({"mode": "flood", "name": "a/b"}, "letters, digits"),
        ({"mode": "flood", "seed": -1}, "seed must be in"),
        ({"mode": "flood", "rate_hz": "fast"}, "expected a number"),
    ],
)
def test_bad_entries_are_refused_by_name(tmp_path: Path, entry: object, words: str) -> None:
    path = write(tmp_path, {"outsiders": [entry]})
    with pytest.raises(ConfigError) as caught:
        load_outsiders(path)
    assert words in str(caught.value) and str(path) in str(caught.value)
    assert "\n" not in str(caught.value)


def test_names_must_be_distinct(tmp_path: Path) -> None:
    path = write(tmp_path, {"outsiders": [{"mode": "flood"}, {"mode": "flood"}]})
    with pytest.raises(ConfigError, match="distinct"):
        load_outsiders(path)


def test_not_json_and_not_a_list(tmp_path: Path) -> None:
    bad = tmp_path / "o.json"
    bad.write_text("{")
    with pytest.raises(ConfigError, match="not valid json"):
        load_outsiders(bad)
    with pytest.raises(ConfigError, match="expected a list"):
        load_outsiders(write(tmp_path, {"outsiders": {"mode": "flood"}}))


def test_the_flags_say_what_the_entry_says() -> None:
    attack = Attack("flood", "f-1", 2.0, 10.0, 30000.0, ("rf", "protocol"), 9)
    parser = cli.build_parser()
    args = parser.parse_args(["outsider", *attack_flags(attack), "--manifest", "m.json"])
    assert attack_of(args) == attack


def test_the_launcher_gives_an_outsider_no_credentials(tmp_path: Path) -> None:
    argv = outsider_argv(
        ["python", "-m", "adversary.cli"],
        Attack("sniff"),
        manifest=tmp_path / "manifest.json",
        log_dir=tmp_path,
        transport=["--mode", "client", "--zenoh-connect", "tcp/127.0.0.1:1"],
        tls_ca=tmp_path / "tls" / "ca.pem",
    )
    assert "--out" in argv and "--tls-ca" in argv
    assert not {"--tls-cert", "--tls-key", "--zenoh-config", "--stolen-clue"} & set(argv)
    args = cli.build_parser().parse_args(argv[3:])
    assert args.stats == tmp_path / "outsider-sniff.json"


def test_reports_say_when_an_outsider_left_no_stats(tmp_path: Path) -> None:
    (tmp_path / "outsider-flood.json").write_text('{"sent": 3}')
    reports = outsider_reports(tmp_path, (Attack("flood"), Attack("sniff")))
    assert reports[0]["stats"] == {"sent": 3} and reports[1]["stats"] is None
    assert reports[0]["planned"]["rate_hz"] == 20000.0


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["outsider", "dos", "--manifest", "m"], "invalid choice"),
        (["outsider", "sniff", "--manifest", "m", "--rate", "3"], "sends nothing at a rate"),
        (["outsider", "flood", "--manifest", "/no/such"], "no such file"),
        (["outsider", "flood", "--manifest", "m", "--keys", "x"], "keys must be"),
        (["outsider", "flood", "--manifest", "m", "--bogus"], "unrecognized arguments"),
        (["outsider", "flood", "--manifest", "m", "--victim", "1"], "for impersonate only"),
        (["outsider", "sniff", "--manifest", "m", "--stolen-clue", "c"], "for forge only"),
        (["outsider", "forge", "--manifest", "m", "--out", "o"], "for sniff only"),
        (["outsider", "forge", "--manifest", "m", "--stats", "/no/dir/s.json"], "not writable"),
    ],
)
def test_bad_flags_exit_2_with_one_line(
    argv: list[str], words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1
