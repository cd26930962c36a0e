"""swarmd.transport.tls: the checks on a process's TLS files, and its zenoh settings."""

from __future__ import annotations

import datetime
import json
import shutil
from pathlib import Path

import pytest
from cryptography import x509

from adversary import cli as adversary_cli
from launcher import cli as launcher_cli
from launcher.deploy import pki
from swarmd import cli as swarmd_cli
from swarmd.errors import ConfigError
from swarmd.transport import tls
from swarmd.transport.session_config import tls_client_config, zenoh_config

MISSION = "0123456789abcdef"
NOW = datetime.datetime(2026, 12, 19, 12, 0, tzinfo=datetime.UTC)


@pytest.fixture(scope="module")
def tls_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("mission") / "tls"
    pki.issue(folder, MISSION, pki.identities(3, ["jam-1"]), now=NOW)
    return folder


def test_the_stdlib_reader_agrees_with_cryptography(tls_dir: Path) -> None:
    for name in ("router", "drone-2", "emitter-jam-1", "ca"):
        path = tls_dir / f"{name}.pem"
        ours = tls.read_certificate(path)
        theirs = x509.load_pem_x509_certificate(path.read_bytes())
        assert ours.not_before == theirs.not_valid_before_utc
        assert ours.not_after == theirs.not_valid_after_utc
        cn = theirs.subject.get_attributes_for_oid(x509.NameOID.COMMON_NAME)[0].value
        assert ours.subject_cn == cn
    assert tls.read_certificate(tls_dir / "drone-2.pem").subject_cn == "drone-2"
    assert tls.read_certificate(tls_dir / "drone-2.pem").issuer_cn == tls.CA_PREFIX + MISSION


def test_a_good_identity_is_its_three_files(tls_dir: Path) -> None:
    files = tls.identity(tls_dir, "drone-1", mission_id=MISSION, now=NOW)
    assert files == tls.TLSFiles(
        tls_dir / "ca.pem", tls_dir / "drone-1.pem", tls_dir / "drone-1.key"
    )


@pytest.mark.parametrize(
    ("when", "message"),
    [
        (NOW + datetime.timedelta(days=91), "expired on"),
        (NOW - datetime.timedelta(days=1), "not valid before"),
    ],
)
def test_a_certificate_out_of_date_is_refused(
    tls_dir: Path, when: datetime.datetime, message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        tls.identity(tls_dir, "drone-1", now=when)


def test_another_missions_ca_or_certificate_is_refused(tls_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not of mission ffff"):
        tls.identity(tls_dir, "drone-1", mission_id="ffff", now=NOW)
    other = tmp_path / "tls"
    pki.issue(other, "ffff", pki.identities(2), now=NOW)
    mixed = tls.TLSFiles(tls_dir / "ca.pem", other / "drone-1.pem", other / "drone-1.key")
    with pytest.raises(ConfigError, match="issued by 'geoswarm CA ffff'"):
        tls.check(mixed, name="drone-1", now=NOW)


def test_someone_elses_certificate_is_refused(tls_dir: Path) -> None:
    stolen = tls.TLSFiles(tls_dir / "ca.pem", tls_dir / "drone-2.pem", tls_dir / "drone-2.key")
    with pytest.raises(ConfigError, match="issued to 'drone-2', not 'drone-1'"):
        tls.check(stolen, name="drone-1", now=NOW)


def test_a_key_readable_by_others_is_refused(tmp_path: Path) -> None:
    folder = tmp_path / "tls"
    pki.issue(folder, MISSION, ["drone-0"], now=NOW)
    (folder / "drone-0.key").chmod(0o640)
    with pytest.raises(ConfigError, match=r"readable by others \(mode 640\)"):
        tls.identity(folder, "drone-0", now=NOW)


@pytest.mark.parametrize("broken", ["ca.pem", "drone-0.pem", "drone-0.key"])
def test_a_missing_or_garbled_file_is_one_line(tmp_path: Path, broken: str) -> None:
    folder = tmp_path / "tls"
    pki.issue(folder, MISSION, ["drone-0"], now=NOW)
    (folder / broken).write_bytes(b"-----BEGIN CERTIFICATE-----\nAAAA\n-----END CERTIFICATE-----\n")
    with pytest.raises(ConfigError, match=broken):
        tls.identity(folder, "drone-0", now=NOW)
    (folder / broken).unlink()
    with pytest.raises(ConfigError, match=broken):
        tls.identity(folder, "drone-0", now=NOW)


def test_no_directory_and_bad_names_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such directory"):
        tls.identity(tmp_path / "absent", "drone-0")
    for name in ("", "../x", "a/b", "drone 1", "x" * 64):
        with pytest.raises(ConfigError, match="certificate name"):
            tls.check_name(name)


def test_endpoints_become_tls_and_others_are_refused() -> None:
    assert tls.endpoint("tcp/127.0.0.1:7447") == "tls/127.0.0.1:7447"
    assert tls.endpoint("tls/router:7447") == "tls/router:7447"
    for bad in ("udp/127.0.0.1:7447", "quic/x:1", "tcp/"):
        with pytest.raises(ConfigError, match="under TLS"):
            tls.endpoint(bad)


def test_a_client_config_holds_mutual_tls_and_tls_endpoints(tls_dir: Path) -> None:
    files = tls.identity(tls_dir, "drone-0", now=NOW)
    config = zenoh_config("client", connect=["tcp/127.0.0.1:7447"], tls_files=files)
    assert json.loads(config.get_json("connect/endpoints")) == ["tls/127.0.0.1:7447"]
    link = json.loads(config.get_json("transport/link/tls"))
    assert link["root_ca_certificate"] == str(tls_dir / "ca.pem")
    assert link["connect_certificate"] == str(tls_dir / "drone-0.pem")
    assert link["connect_private_key"] == str(tls_dir / "drone-0.key")
    assert link["enable_mtls"] is True
    assert link["verify_name_on_connect"] is True
    assert link["listen_certificate"] is None
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False


def test_a_router_config_listens_on_tls_only(tls_dir: Path) -> None:
    files = tls.identity(tls_dir, "router", now=NOW)
    config = zenoh_config("router", listen=["tcp/0.0.0.0:7447"], tls_files=files)
    assert json.loads(config.get_json("listen/endpoints")) == ["tls/0.0.0.0:7447"]
    link = json.loads(config.get_json("transport/link/tls"))
    assert link["listen_certificate"] == str(tls_dir / "router.pem")
    assert link["listen_private_key"] == str(tls_dir / "router.key")
    peer = zenoh_config("peer", connect=["tcp/127.0.0.1:1"], tls_files=files)
    assert json.loads(peer.get_json("listen/endpoints")) == []  # no plain default listener


def test_a_config_file_still_wins(tls_dir: Path, tmp_path: Path) -> None:
    own = tmp_path / "zenoh.json5"
    own.write_text('{transport: {link: {tls: {root_ca_certificate: "/elsewhere/ca.pem"}}}}')
    files = tls.identity(tls_dir, "drone-0", now=NOW)
    config = zenoh_config("client", connect=["tls/h:1"], config_file=own, tls_files=files)
    link = json.loads(config.get_json("transport/link/tls"))
    assert link["root_ca_certificate"] == "/elsewhere/ca.pem"
    assert link["connect_certificate"] == str(tls_dir / "drone-0.pem")


def test_an_outsider_config_without_a_certificate(tls_dir: Path) -> None:
    config = tls_client_config(tls_dir / "ca.pem", None, None, ["tls/127.0.0.1:1"])
    link = json.loads(config.get_json("transport/link/tls"))
    assert link["connect_certificate"] is None
    assert link["enable_mtls"] is None
    unchecked = tls_client_config(
        tls_dir / "ca.pem",
        tls_dir / "drone-0.pem",
        tls_dir / "absent.key",
        ["tls/h:1"],
        check=False,
    )
    assert json.loads(unchecked.get_json("transport/link/tls"))["connect_private_key"].endswith(
        "absent.key"
    )


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("planned") / "m"
    argv = ["plan", "--out", str(folder), "--drones", "4", "--dim", "2", "--waypoints", "1"]
    assert launcher_cli.main([*argv, "--tls"]) == 0
    return folder


def _drone_argv(mission: Path, drone: int, tls_dir: Path) -> list[str]:
    clue = mission / "clues" / f"drone-{drone}.json"
    return [
        "--manifest",
        str(mission / "manifest.json"),
        "--clue",
        str(clue),
        "--tls",
        str(tls_dir),
    ]


def test_swarmd_refuses_an_exposed_key_with_one_line_before_it_starts(
    planned: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "tls"
    shutil.copytree(planned / "tls", copy)
    (copy / "drone-1.key").chmod(0o644)
    assert swarmd_cli.main(_drone_argv(planned, 1, copy)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "drone-1.key: private key is readable by others" in err[0]


def test_swarmd_and_the_emitter_refuse_a_missing_or_foreign_identity(
    planned: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = tmp_path / "other"
    pki.issue(other, "ffffffffffffffff", pki.identities(4))
    assert swarmd_cli.main(_drone_argv(planned, 2, other)) == 2
    assert "not of mission" in capsys.readouterr().err
    emitter = ["emitter", "--manifest", str(planned / "manifest.json"), "--kind", "jam"]
    emitter += ["--id", "jam-7", "--pos=0,0", "--range", "10", "--tls", str(planned / "tls")]
    assert adversary_cli.main(emitter) == 2
    assert "emitter-jam-7.key: cannot read the private key" in capsys.readouterr().err
