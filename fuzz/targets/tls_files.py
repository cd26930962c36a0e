"""The TLS files a process is given (`swarmd.transport.tls.check`): CA, certificate, key.

Before `zenoh_config` puts them in a Zenoh config, every process with `--tls DIR`
reads them with `tls.check`, whose certificate reader is a small DER parser of its
own (so a drone never loads OpenSSL). An input is one of the three files, after a
byte that picks which (0: the CA's `ca.pem`, 1: the drone's certificate, 2: its key,
mode 0600); the other two are the real files `launcher.deploy.pki` issued. The only
error allowed is `ConfigError`: a bad file is one clear line, not a traceback.
"""

from __future__ import annotations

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
        which, text = (data[0] % 3, data[1:]) if data else (0, b"")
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


def build(workdir: Path, target: str = "tls_files") -> Harness:
    from launcher.deploy import pki

    tls_dir = workdir / "tls"
    pki.issue(tls_dir, MISSION_ID, [NAME], now=ISSUED)
    harness = _Files(tls_dir)
    seeds = tuple(bytes([i]) + path.read_bytes() for i, path in enumerate(harness.real))
    return Harness(harness.one_input, seeds)
