"""The Zenoh config builder (`swarmd.transport.session_config.zenoh_config`): flags and a file.

An input is a line of flags, then the user's config file (`--zenoh-config`):

    mode=client connect=tcp/127.0.0.1:7447 lease=1.0 multicast=0 ext=json5 tls=1
    { mode: "peer", listen: { endpoints: ["tcp/127.0.0.1:0"] } }

`connect` and `listen` may repeat; `ext` is the file's suffix (zenoh picks its parser
by it: json5, json or yaml); `tls=1` passes the mission's TLS files (when the builder
takes them); no file after the line means no `--zenoh-config`. The only error allowed
is `ConfigError`: a bad flag or file must be one clear line, not a zenoh traceback.
"""

from __future__ import annotations

import contextlib
import inspect
from pathlib import Path
from typing import Any

from fuzz.common import PARSED, Harness, Scratch
from swarmd.errors import ConfigError
from swarmd.transport import session_config

EXTS = ("json5", "json", "yaml")


class _Builder:
    def __init__(self, workdir: Path) -> None:
        self.scratch = Scratch("zenoh")
        self.tls_files = _tls_files(workdir)

    def one_input(self, data: bytes) -> str:
        line, newline, body = data.partition(b"\n")
        flags = _flags(line.decode("utf-8", errors="replace"))
        ext = flags.pop("ext", "json5")
        kwargs: dict[str, Any] = flags
        if newline and body:
            kwargs["config_file"] = self.scratch.write(body, f".{ext}")
        if kwargs.pop("tls", False) and self.tls_files is not None:
            kwargs["tls_files"] = self.tls_files
        mode = kwargs.pop("mode", "client")
        try:
            session_config.zenoh_config(mode, **kwargs)
        except ConfigError:
            return "ConfigError"
        return PARSED


def _flags(line: str) -> dict[str, Any]:
    """The flags of a line; a token that is not one of them is ignored."""
    out: dict[str, Any] = {"connect": [], "listen": []}
    for token in line.split(" "):
        name, _, value = token.partition("=")
        if name in ("connect", "listen"):
            out[name].append(value)
        elif name == "mode":
            out["mode"] = value
        elif name == "lease":
            with contextlib.suppress(ValueError):
                out["lease_s"] = float(value)
        elif name == "multicast":
            out["multicast"] = None if value == "" else value == "1"
        elif name == "ext" and value in EXTS:
            out["ext"] = value
        elif name == "tls":
            out["tls"] = value == "1"
    return out


def _tls_files(workdir: Path) -> object | None:
    """The TLS files argument, if `zenoh_config` takes one (issue 19 adds it)."""
    if "tls_files" not in inspect.signature(session_config.zenoh_config).parameters:
        return None
    from swarmd.transport import tls

    names = [p for p in inspect.signature(tls.TLSFiles).parameters]
    directory = workdir / "tls"
    directory.mkdir(parents=True, exist_ok=True)
    return tls.TLSFiles(*(directory / f"{name}.pem" for name in names))


SEEDS = (
    b"mode=client connect=tcp/127.0.0.1:7447 lease=1.0\n",
    b"mode=router listen=tcp/127.0.0.1:7447 multicast=0\n",
    b"mode=peer listen=tcp/127.0.0.1:0 connect=tcp/127.0.0.1:7447 multicast=1 lease=0.5\n",
    b"mode=client connect=tcp/127.0.0.1:7447 ext=json5\n"
    b'{ mode: "peer", connect: { endpoints: ["tcp/10.0.0.1:7447"] },'
    b" transport: { link: { tx: { lease: 3000 } } } }\n",
    b"mode=router listen=tcp/0.0.0.0:7447 ext=json\n"
    b'{"listen": {"endpoints": ["tcp/0.0.0.0:7447"]}, "scouting": {"multicast": '
    b'{"enabled": false}}}\n',
    b"mode=client ext=yaml\nmode: client\nconnect:\n  endpoints:\n    - tcp/127.0.0.1:7447\n",
    b"mode=client connect=tcp/127.0.0.1:7447 tls=1\n",
    b"mode=router listen=tcp/127.0.0.1:7447 tls=1 ext=json5\n"
    b"{ transport: { link: { tls: { enable_mtls: true } } } }\n",
)


def build(workdir: Path, target: str = "zenoh_config") -> Harness:
    return Harness(_Builder(workdir).one_input, SEEDS)
