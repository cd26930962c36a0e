"""The TLS files a process is given (`swarmd.transport.tls.check`): CA, certificate, key.

Before `zenoh_config` puts them in a Zenoh config, every process with `--tls DIR`
reads them with `tls.check`, whose certificate reader is a small DER parser of its
own (so a drone never loads OpenSSL). An input is one of the three files, after a
byte that picks which (0: the CA's `ca.pem`, 1: the drone's certificate, 2: its key,
mode 0600; 3 and 4: the CA's or the drone's certificate as DER, which the harness
wraps in PEM, so that mutations reach the DER reader instead of breaking the
base64 around it); the other two are the real files `launcher.deploy.pki` issued.
The only error allowed is `ConfigError`: a bad file is one clear line, not a
traceback.
"""

from __future__ import annotations

import base64
import datetime
from pathlib import Path

from fuzz.common import MISSION_ID, PARSED, Harness, Scratch
from swarmd.errors import ConfigError
from swarmd.transport import tls

NAME = "drone-1"
ISSUED = datetime.datetime(2026, 12, 19, tzinfo=datetime.UTC)
CHECKED = ISSUED + datetime.timedelta(days=1)


class _Files:
    def __init__(self, tls_dir: Path) -> None:
        self.real = (
            tls_dir / tls.CA_CERT,
            tls.cert_path(tls_dir, NAME),
            tls.key_path(tls_dir, NAME),
        )
        self.scratch = Scratch("tls")

    def one_input(self, data: bytes) -> str:
        mode, text = (data[0] % 5, data[1:]) if data else (0, b"")
        if mode >= 3:  # a certificate's DER, in PEM
            which, text = mode - 3, pem_of(text)
        else:
            which = mode
        path = self.scratch.write(text, (".ca.pem", ".pem", ".key")[which])
        path.chmod(0o600)
        files = list(self.real)
        files[which] = path
        try:
            tls.check(
                tls.TLSFiles(files[0], files[1], files[2]),
                name=NAME,
                mission_id=MISSION_ID,
                now=CHECKED,
            )
        except ConfigError:
            return "ConfigError"
        return PARSED


def pem_of(der: bytes) -> bytes:
    body = base64.encodebytes(der)
    return b"-----BEGIN CERTIFICATE-----\n" + body + b"-----END CERTIFICATE-----\n"


def der_of(pem: bytes) -> bytes:
    lines = pem.split(b"-----")[2]  # between BEGIN CERTIFICATE and END CERTIFICATE
    return base64.b64decode(b"".join(lines.split()))


def build(workdir: Path, target: str = "tls_files") -> Harness:
    from launcher.deploy import pki

    tls_dir = workdir / "tls"
    pki.issue(tls_dir, MISSION_ID, [NAME], now=ISSUED)
    harness = _Files(tls_dir)
    seeds = tuple(bytes([i]) + path.read_bytes() for i, path in enumerate(harness.real))
    seeds += tuple(bytes([3 + i]) + der_of(harness.real[i].read_bytes()) for i in (0, 1))
    return Harness(harness.one_input, seeds)
