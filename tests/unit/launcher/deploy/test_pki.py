"""launcher.deploy.pki: the mission CA and one certificate per identity."""

from __future__ import annotations

import datetime
import ipaddress
import stat
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from launcher.deploy import pki
from swarmd.errors import ConfigError
from swarmd.transport import tls

MISSION = "0123456789abcdef"


def _cert(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def _cn(name: x509.Name) -> str:
    return str(name.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def test_every_identity_gets_a_private_key_and_a_certificate_naming_it(tmp_path: Path) -> None:
    names = pki.identities(3, ["jam-1"], ["ground"])
    assert names == (
        "router", "launcher", "drone-0", "drone-1", "drone-2", "emitter-jam-1", "observer-ground"
    )  # fmt: skip
    issued = pki.issue(tmp_path, MISSION, names)
    assert issued.created == names
    ca = _cert(tmp_path / "ca.pem")
    assert _cn(ca.subject) == tls.CA_PREFIX + MISSION
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    for name in (*names, "ca"):
        assert stat.S_IMODE((tmp_path / f"{name}.key").stat().st_mode) == 0o600
    for name in names:
        cert = _cert(tmp_path / f"{name}.pem")
        assert _cn(cert.subject) == name
        assert cert.issuer == ca.subject
        cert.verify_directly_issued_by(ca)
        span = cert.not_valid_after_utc - cert.not_valid_before_utc
        assert datetime.timedelta(days=90) <= span <= datetime.timedelta(days=90, minutes=6)


def test_only_the_router_may_serve_and_it_names_its_hosts(tmp_path: Path) -> None:
    pki.issue(tmp_path, MISSION, ["router", "drone-0"], router_hosts=["router-a", "10.0.0.2"])
    router = _cert(tmp_path / "router.pem")
    usages = router.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert ExtendedKeyUsageOID.SERVER_AUTH in usages
    sans = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert set(sans.get_values_for_type(x509.DNSName)) == {"router", "localhost", "router-a"}
    assert set(sans.get_values_for_type(x509.IPAddress)) == {
        ipaddress.ip_address("127.0.0.1"), ipaddress.ip_address("::1"),
        ipaddress.ip_address("10.0.0.2"),
    }  # fmt: skip
    drone = _cert(tmp_path / "drone-0.pem")
    drone_usages = drone.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert list(drone_usages) == [ExtendedKeyUsageOID.CLIENT_AUTH]
    with pytest.raises(x509.ExtensionNotFound):
        drone.extensions.get_extension_for_class(x509.SubjectAlternativeName)


def test_an_existing_pki_is_kept_and_only_what_is_missing_issued(tmp_path: Path) -> None:
    pki.issue(tmp_path, MISSION, ["router", "drone-0"])
    before = (tmp_path / "drone-0.pem").read_bytes()
    again = pki.issue(tmp_path, MISSION, ["router", "drone-0", "emitter-jam-1"])
    assert again.created == ("emitter-jam-1",)
    assert (tmp_path / "drone-0.pem").read_bytes() == before
    _cert(tmp_path / "emitter-jam-1.pem").verify_directly_issued_by(_cert(tmp_path / "ca.pem"))


def test_an_expired_certificate_is_issued_again(tmp_path: Path) -> None:
    long_ago = datetime.datetime.now(datetime.UTC) - datetime.timedelta(days=200)
    pki.issue(tmp_path, MISSION, ["drone-0"], validity_days=3000, now=long_ago)  # the CA
    pki.issue(tmp_path, MISSION, ["drone-1"], validity_days=30, now=long_ago)
    again = pki.issue(tmp_path, MISSION, ["drone-0", "drone-1"])
    assert again.created == ("drone-1",)
    assert _cert(tmp_path / "drone-1.pem").not_valid_after_utc > datetime.datetime.now(datetime.UTC)


def test_another_missions_ca_is_not_reused(tmp_path: Path) -> None:
    pki.issue(tmp_path, "ffff", ["drone-0"])
    with pytest.raises(ConfigError, match="not of mission"):
        pki.issue(tmp_path, MISSION, ["drone-0"])


def test_ensure_reissues_a_router_certificate_that_lacks_a_host(tmp_path: Path) -> None:
    tls_dir = pki.ensure(tmp_path, MISSION, 2)
    drone = (tls_dir / "drone-1.pem").read_bytes()
    pki.ensure(tmp_path, MISSION, 2, emitters=["jam-1"], router_hosts=["router-b"])
    sans = _cert(tls_dir / "router.pem").extensions.get_extension_for_class(
        x509.SubjectAlternativeName
    )
    assert "router-b" in sans.value.get_values_for_type(x509.DNSName)
    assert (tls_dir / "drone-1.pem").read_bytes() == drone
    assert (tls_dir / "emitter-jam-1.key").is_file()


def test_bad_requests_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="duplicate"):
        pki.identities(1, ["x", "x"])
    with pytest.raises(ConfigError, match="certificate name"):
        pki.identities(1, ["jam/1"])
    with pytest.raises(ConfigError, match="validity"):
        pki.issue(tmp_path, MISSION, ["drone-0"], validity_days=0)
