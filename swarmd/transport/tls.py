"""A process's TLS identity: which files, checked before any link is opened.

Every geoswarm process that joins a mission under TLS holds three files from the
mission's `tls/` directory (written by `launcher.deploy.pki`): the mission CA's
certificate `ca.pem`, and its own `<cn>.pem` and `<cn>.key`, where the common name
says who it is: `router`, `launcher`, `drone-<i>`, `emitter-<id>`, `observer-<name>`.

`identity` checks them with one clear line each (a ConfigError) instead of a link that
fails later with a handshake error: present and readable; the key not readable by
group or others; the certificates in date; the certificate naming who we think we
are and issued by this CA; the CA naming this mission. The signatures themselves are
checked by the TLS stack at every handshake. The checks read the certificates' DER
with the standard library alone: a drone process stays free of OpenSSL
(`swarmd.without_openssl`), which `cryptography` would load, at 12 MB per process.

`settings` turns the files into zenoh config keys (mutual TLS, the peer's name
verified on connect); `swarmd.transport.session_config` applies them.
"""

from __future__ import annotations

import base64
import datetime
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmd.errors import ConfigError

CA_CERT = "ca.pem"
ROUTER = "router"
LAUNCHER = "launcher"
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,62}")
_PEM = re.compile(rb"-----BEGIN CERTIFICATE-----\s*([A-Za-z0-9+/=\s]+?)-----END CERTIFICATE-----")
_CN_OID = bytes.fromhex("550403")  # 2.5.4.3, commonName
_SEQUENCE, _SET, _OID = 0x30, 0x31, 0x06
_UTC_TIME, _GENERALIZED_TIME = 0x17, 0x18
CA_PREFIX = "geoswarm CA "  # launcher.deploy.pki names the CA after its mission


def drone_name(drone: int) -> str:
    return f"drone-{int(drone)}"


def emitter_name(emitter_id: str) -> str:
    return f"emitter-{emitter_id}"


def observer_name(observer: str) -> str:
    return f"observer-{observer}"


def check_name(name: str) -> str:
    """`name` if it can be a common name and a file name here; else ConfigError."""
    if not _NAME.fullmatch(name):
        raise ConfigError(f"certificate name {name!r}: use letters, digits, '-', '_' or '.'")
    return name


def cert_path(tls_dir: Path, name: str) -> Path:
    return tls_dir / f"{check_name(name)}.pem"


def key_path(tls_dir: Path, name: str) -> Path:
    return tls_dir / f"{check_name(name)}.key"


@dataclass(frozen=True)
class TLSFiles:
    """The three files of one TLS identity. `cert` and `key` are None for a process
    that only checks the router (an outsider without a certificate)."""

    ca: Path
    cert: Path | None
    key: Path | None


@dataclass(frozen=True)
class Certificate:
    """What `identity` reads from a certificate's DER."""

    subject_cn: str
    issuer_cn: str
    not_before: datetime.datetime
    not_after: datetime.datetime


def identity(
    tls_dir: Path,
    name: str,
    *,
    mission_id: str | None = None,
    now: datetime.datetime | None = None,
) -> TLSFiles:
    """The checked files of identity `name` in `tls_dir` (see the module docstring);
    `mission_id` also requires the CA to be this mission's. ConfigError otherwise."""
    if not tls_dir.is_dir():
        raise ConfigError(f"--tls {tls_dir}: no such directory")
    files = TLSFiles(tls_dir / CA_CERT, cert_path(tls_dir, name), key_path(tls_dir, name))
    return check(files, name=name, mission_id=mission_id, now=now)


def check(
    files: TLSFiles,
    *,
    name: str | None = None,
    mission_id: str | None = None,
    now: datetime.datetime | None = None,
) -> TLSFiles:
    """`files`, once each is readable, in date and consistent; ConfigError otherwise.
    With `name`, the certificate must be issued to it."""
    now = now or datetime.datetime.now(datetime.UTC)
    ca = _in_date(files.ca, read_certificate(files.ca), now)
    if mission_id is not None and ca.subject_cn != CA_PREFIX + mission_id:
        raise ConfigError(f"{files.ca}: the CA of {ca.subject_cn!r}, not of mission {mission_id}")
    if files.cert is None or files.key is None:
        return files
    check_key_file(files.key)
    mine = _in_date(files.cert, read_certificate(files.cert), now)
    if name is not None and mine.subject_cn != name:
        raise ConfigError(f"{files.cert}: issued to {mine.subject_cn!r}, not {name!r}")
    if mine.issuer_cn != ca.subject_cn:
        raise ConfigError(f"{files.cert}: issued by {mine.issuer_cn!r}, not by {files.ca}")
    return files


def check_key_file(path: Path) -> None:
    """A private key we may read and nobody else may: ConfigError otherwise."""
    try:
        mode = path.stat().st_mode
        with path.open("rb") as handle:
            head = handle.read(64)
    except OSError as err:
        raise ConfigError(f"{path}: cannot read the private key ({err.strerror})") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(f"{path}: private key is readable by others (mode {mode & 0o777:o})")
    if b"PRIVATE KEY-----" not in head:
        raise ConfigError(f"{path}: not a PEM private key")


def read_certificate(path: Path) -> Certificate:
    """The names and dates of the first PEM certificate in `path`; ConfigError if it
    cannot be read or parsed."""
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ConfigError(f"{path}: cannot read the certificate ({err.strerror})") from None
    match = _PEM.search(data)
    try:
        if match is None:
            raise ValueError("no PEM certificate")
        return _parse(base64.b64decode(b"".join(match.group(1).split()), validate=True))
    except (ValueError, IndexError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not a readable certificate ({err})") from None


def settings(files: TLSFiles, *, listen: bool, connect: bool) -> dict[str, Any]:
    """zenoh config keys for `files`: mutual TLS, and on connect the router's name
    checked against the endpoint's host."""
    link = "transport/link/tls/"
    out: dict[str, Any] = {link + "root_ca_certificate": str(files.ca)}
    if files.cert is not None and files.key is not None:
        out[link + "enable_mtls"] = True
        if connect:
            out[link + "connect_certificate"] = str(files.cert)
            out[link + "connect_private_key"] = str(files.key)
        if listen:
            out[link + "listen_certificate"] = str(files.cert)
            out[link + "listen_private_key"] = str(files.key)
    if connect:
        out[link + "verify_name_on_connect"] = True
    return out


def endpoint(endpoint_text: str) -> str:
    """`tcp/host:port` as `tls/host:port` (tls/ stays); ConfigError for any other."""
    protocol, _, address = endpoint_text.partition("/")
    if protocol not in ("tcp", "tls") or not address:
        raise ConfigError(
            f"under TLS an endpoint is tls/HOST:PORT (or tcp/), not {endpoint_text!r}"
        )
    return f"tls/{address}"


# ---- a minimal DER reader: just what `Certificate` needs --------------------------------


def _parse(der: bytes) -> Certificate:
    certificate = _only(der, _SEQUENCE)  # SEQUENCE {tbsCertificate, algorithm, signature}
    fields = _children(_children(certificate)[0][1])
    if fields[0][0] == 0xA0:  # the optional [0] version
        fields = fields[1:]
    # serialNumber, signature, issuer, validity, subject, ...
    issuer, validity, subject = fields[2][1], fields[3][1], fields[4][1]
    start, end = (_time(tag, value) for tag, value in _children(validity)[:2])
    return Certificate(_common_name(subject), _common_name(issuer), start, end)


def _only(der: bytes, tag: int) -> bytes:
    """The content of `der`, which must be a single element with tag `tag`."""
    items = _children(der)
    if len(items) != 1 or items[0][0] != tag:
        raise ValueError("unexpected DER structure")
    return items[0][1]


def _children(der: bytes) -> list[tuple[int, bytes]]:
    """The (tag, content) of each DER element in `der`, in order."""
    items, i = [], 0
    while i < len(der):
        tag, length, i = der[i], der[i + 1], i + 2
        if length & 0x80:
            count = length & 0x7F
            if not 1 <= count <= 4:
                raise ValueError("bad DER length")
            length, i = int.from_bytes(der[i : i + count]), i + count
        if i + length > len(der):
            raise ValueError("truncated DER")
        items.append((tag, der[i : i + length]))
        i += length
    return items


def _common_name(name: bytes) -> str:
    for rdn_tag, rdn in _children(name):
        for _, attribute in _children(rdn) if rdn_tag == _SET else ():
            (oid_tag, oid), (_, value) = _children(attribute)[:2]
            if oid_tag == _OID and oid == _CN_OID:
                return value.decode("utf-8")
    raise ValueError("no common name")


def _time(tag: int, value: bytes) -> datetime.datetime:
    text = value.decode("ascii")
    if tag == _UTC_TIME:  # YYMMDDHHMMSSZ, years 1950-2049
        text = ("19" if int(text[:2]) >= 50 else "20") + text
    elif tag != _GENERALIZED_TIME:
        raise ValueError("bad validity time")
    parsed = datetime.datetime.strptime(text, "%Y%m%d%H%M%SZ")
    return parsed.replace(tzinfo=datetime.UTC)


def _in_date(path: Path, cert: Certificate, now: datetime.datetime) -> Certificate:
    if now < cert.not_before:
        raise ConfigError(f"{path}: not valid before {cert.not_before:%Y-%m-%d %H:%M} UTC")
    if now > cert.not_after:
        raise ConfigError(f"{path}: expired on {cert.not_after:%Y-%m-%d %H:%M} UTC")
    return cert
