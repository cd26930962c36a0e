"""The mission PKI: one CA per mission, one key and certificate per process.

Layout, in the mission directory (names are `swarmd.transport.tls`'s, which loads them):

    tls/ca.pem              the mission CA's certificate (public; every process trusts it)
    tls/ca.key              the CA's private key (0600; stays with the launcher, which
                            issues certificates for the emitters it launches later)
    tls/<cn>.pem, .key      one per identity: router, drone-<i>, emitter-<id>,
                            observer-<name>, launcher (keys 0600)

The common name says who holds the certificate, and the router's ACL
(`swarmd.transport.acl`) grants by common name. Keys are ECDSA P-256, which every
TLS stack zenoh uses accepts and whose handshakes are cheap. Certificates last
`DEFAULT_VALIDITY_DAYS` (a mission's PKI is re-issued with its mission, not renewed).
Only the router's certificate can serve TLS (extended key usage serverAuth) and it names
the hosts clients dial (`router_hosts`): a drone's certificate cannot impersonate it.
"""

from __future__ import annotations

import datetime
import ipaddress
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from swarmd.config import write_bytes_atomic
from swarmd.errors import ConfigError
from swarmd.transport import tls

DEFAULT_VALIDITY_DAYS = 90
TLS_DIR = "tls"
CA_KEY = "ca.key"
SECRET_MODE = 0o600
PUBLIC_MODE = 0o644
# What a client may dial the router as: this host, and the compose service names
# (`router`, `router-<site>`; see launcher.runner.compose.Site).
ROUTER_HOSTS = ("router", "localhost", "127.0.0.1", "::1")
# A clock a little behind ours must still accept a certificate issued just now.
BACKDATE = datetime.timedelta(minutes=5)


@dataclass(frozen=True)
class Issued:
    """What `issue` wrote or found: the common names, in order, and which were new."""

    names: tuple[str, ...]
    created: tuple[str, ...]


def identities(
    drones: int, emitters: Iterable[str] = (), observers: Iterable[str] = ()
) -> tuple[str, ...]:
    """Every common name of a mission: router, launcher, drones, emitters, observers."""
    names = [tls.ROUTER, tls.LAUNCHER, *(tls.drone_name(i) for i in range(drones))]
    names += [tls.emitter_name(e) for e in emitters]
    names += [tls.observer_name(o) for o in observers]
    for name in names:
        tls.check_name(name)
    if len(set(names)) != len(names):
        raise ConfigError(f"duplicate certificate names in {', '.join(names)}")
    return tuple(names)


def ensure(
    mission_dir: Path,
    mission_id: str,
    drones: int,
    *,
    emitters: Iterable[str] = (),
    observers: Iterable[str] = (),
    router_hosts: Sequence[str] = (),
) -> Path:
    """The mission's tls/ directory, with a certificate for everyone a run starts (the
    router, the launcher, every drone, `emitters`, `observers`): what is missing is
    issued, and a router certificate that does not name every one of `router_hosts`
    is issued again. Returns mission_dir/tls."""
    tls_dir = mission_dir / TLS_DIR
    names = identities(drones, emitters, observers)
    router_cert = tls.cert_path(tls_dir, tls.ROUTER)
    if router_cert.is_file() and not set(router_hosts) <= _hosts(router_cert):
        router_cert.unlink()
    issue(tls_dir, mission_id, names, router_hosts=router_hosts)
    return tls_dir


def _hosts(cert_path: Path) -> set[str]:
    """The DNS names and IP addresses a certificate names (empty if it cannot be read)."""
    try:
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
        sans = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except (OSError, ValueError, x509.ExtensionNotFound):
        return set()
    names = set(sans.get_values_for_type(x509.DNSName))
    return names | {str(ip) for ip in sans.get_values_for_type(x509.IPAddress)}


def issue(
    tls_dir: Path,
    mission_id: str,
    names: Sequence[str],
    *,
    router_hosts: Sequence[str] = (),
    validity_days: int = DEFAULT_VALIDITY_DAYS,
    now: datetime.datetime | None = None,
) -> Issued:
    """Make sure `tls_dir` holds the CA and a certificate for each of `names`.

    A missing CA is created for mission `mission_id` (then every certificate is issued
    afresh); an existing one is reused, and only names without a certificate in date
    are issued.
    The router's certificate names `ROUTER_HOSTS` plus `router_hosts`. Raises ConfigError for a
    bad name or validity, or a CA that cannot be read."""
    if not 1 <= validity_days <= 3650:
        raise ConfigError(f"certificate validity must be 1..3650 days, got {validity_days}")
    for name in names:
        tls.check_name(name)
    now = now or datetime.datetime.now(datetime.UTC)
    until = now + datetime.timedelta(days=validity_days)
    ca_cert_path, ca_key_path = tls_dir / tls.CA_CERT, tls_dir / CA_KEY
    fresh_ca = not (ca_cert_path.is_file() and ca_key_path.is_file())
    if fresh_ca:
        ca_key, ca_cert = _new_ca(mission_id, now, until)
        _write_key(ca_key_path, ca_key)
        write_bytes_atomic(ca_cert_path, _pem(ca_cert), mode=PUBLIC_MODE)
    else:
        ca_key, ca_cert = _load_ca(ca_key_path, ca_cert_path)
        _check_ca(tls_dir, mission_id)
        until = min(until, ca_cert.not_valid_after_utc)  # a certificate outlives no CA
    created = []
    for name in names:
        cert_path, key_path = tls.cert_path(tls_dir, name), tls.key_path(tls_dir, name)
        if not fresh_ca and key_path.is_file() and _in_date(cert_path, now):
            continue  # kept; one that has expired (or cannot be read) is issued again
        hosts = (*ROUTER_HOSTS, *router_hosts) if name == tls.ROUTER else ()
        key = ec.generate_private_key(ec.SECP256R1())
        cert = _leaf(
            name,
            key.public_key(),
            ca_key=ca_key,
            ca_cert=ca_cert,
            hosts=hosts,
            now=now,
            until=until,
        )
        _write_key(key_path, key)  # the key first: a certificate always has its key
        write_bytes_atomic(cert_path, _pem(cert), mode=PUBLIC_MODE)
        created.append(name)
    return Issued(tuple(names), tuple(created))


def _new_ca(
    mission_id: str, now: datetime.datetime, until: datetime.datetime
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, tls.CA_PREFIX + mission_id)])
    cert = (
        _builder(name, name, key.public_key(), now, until)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_usage(ca=True), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    return key, cert


def _leaf(
    name: str,
    public: ec.EllipticCurvePublicKey,
    *,
    ca_key: ec.EllipticCurvePrivateKey,
    ca_cert: x509.Certificate,
    hosts: Sequence[str],
    now: datetime.datetime,
    until: datetime.datetime,
) -> x509.Certificate:
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    usages = [ExtendedKeyUsageOID.CLIENT_AUTH]
    if hosts:  # the router serves TLS, and joins other routers as a client
        usages.append(ExtendedKeyUsageOID.SERVER_AUTH)
    builder = (
        _builder(subject, ca_cert.subject, public, now, until)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_usage(ca=False), critical=True)
        .add_extension(x509.ExtendedKeyUsage(usages), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False
        )
    )
    if hosts:
        builder = builder.add_extension(x509.SubjectAlternativeName(_sans(hosts)), critical=False)
    return builder.sign(ca_key, hashes.SHA256())


def _builder(
    subject: x509.Name,
    issuer: x509.Name,
    public: ec.EllipticCurvePublicKey,
    now: datetime.datetime,
    until: datetime.datetime,
) -> x509.CertificateBuilder:
    return (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(issuer)
        .public_key(public)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - BACKDATE)
        .not_valid_after(until)
    )


def _usage(*, ca: bool) -> x509.KeyUsage:
    return x509.KeyUsage(
        digital_signature=not ca,
        content_commitment=False,
        key_encipherment=False,
        data_encipherment=False,
        key_agreement=False,
        key_cert_sign=ca,
        crl_sign=ca,
        encipher_only=False,
        decipher_only=False,
    )


def _sans(hosts: Sequence[str]) -> list[x509.GeneralName]:
    names: list[x509.GeneralName] = []
    for host in dict.fromkeys(hosts):  # in order, once each
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    return names


def _in_date(cert_path: Path, now: datetime.datetime) -> bool:
    try:
        cert = tls.read_certificate(cert_path)
    except ConfigError:
        return False
    return cert.not_before <= now <= cert.not_after


def _check_ca(tls_dir: Path, mission_id: str) -> None:
    """The CA in `tls_dir` is this mission's and in date today; ConfigError otherwise."""
    try:
        tls.check(tls.TLSFiles(tls_dir / tls.CA_CERT, None, None), mission_id=mission_id)
    except ConfigError as err:
        raise ConfigError(f"{err} (remove {tls_dir} to issue this mission's PKI)") from None


def _load_ca(
    key_path: Path, cert_path: Path
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    try:
        key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    except (OSError, ValueError) as err:
        raise ConfigError(f"{key_path.parent}: cannot read the mission CA ({err})") from None
    if not isinstance(key, ec.EllipticCurvePrivateKey) or key.public_key() != cert.public_key():
        raise ConfigError(f"{key_path.parent}: {CA_KEY} is not the key of {tls.CA_CERT}")
    return key, cert


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    pem = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    write_bytes_atomic(path, pem, mode=SECRET_MODE)


def _pem(cert: x509.Certificate) -> bytes:
    return cert.public_bytes(serialization.Encoding.PEM)
