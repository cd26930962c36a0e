"""The image's base without a registry: Debian bookworm by `debootstrap`, `docker import`ed.

`swarm deploy build` uses an ordinary Python base image where a registry answers.
Where none does (an offline host), it builds `geoswarm-base:bookworm` once: a
minbase bookworm with python3, python3-venv, iproute2 (`tc`, for netem) and
iptables (for the netem fallback, `launcher.deploy.netem`), imported as an image
and kept until `--rebuild`. The Debian mirror is read from the host's own apt
sources at run time (one-line `.list` files or deb822 `.sources`), so no mirror's
name is written anywhere in the project. debootstrap itself is installed with apt
when it is missing (which needs root, as debootstrap does).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

from launcher.deploy.docker import DeployError, docker, image_exists, run_tool

BASE_TAG = "geoswarm-base:bookworm"
SUITE = "bookworm"
PACKAGES = ("python3", "python3-venv", "iproute2", "iptables")
APT_SOURCES = (Path("/etc/apt/sources.list"), Path("/etc/apt/sources.list.d"))
DEBOOTSTRAP_TIMEOUT_S = 1800.0
APT_TIMEOUT_S = 600.0
# Left out of the image: package caches and lists (no apt inside a drone) and man pages.
PRUNED = ("var/cache/apt/archives", "var/lib/apt/lists", "usr/share/man")

Log = Callable[[str], None]


def host_mirror(sources: Iterable[Path] = APT_SOURCES) -> str:
    """The Debian archive the host's apt uses (the first main-suite `deb` source)."""
    for path in _source_files(sources):
        text = path.read_text(encoding="utf-8", errors="replace")
        entries = _deb822(text) if path.suffix == ".sources" else _one_line(text)
        for uri, suites in entries:
            if any("-" not in suite for suite in suites) and uri.startswith(("http", "file:")):
                return uri
    where = ", ".join(str(p) for p in sources)
    raise DeployError(f"no Debian archive in the host's apt sources ({where})")


def _source_files(sources: Iterable[Path]) -> list[Path]:
    found: list[Path] = []
    for source in sources:
        if source.is_dir():
            found += sorted(p for p in source.iterdir() if p.suffix in (".list", ".sources"))
        elif source.is_file():
            found.append(source)
    return found


def _one_line(text: str) -> list[tuple[str, list[str]]]:
    """`deb [options] URI SUITE COMPONENTS...` lines."""
    entries = []
    for raw in text.splitlines():
        line = re.sub(r"\[[^]]*\]", " ", raw.split("#", 1)[0]).split()
        if len(line) >= 3 and line[0] == "deb":
            entries.append((line[1], [line[2]]))
    return entries


def _deb822(text: str) -> list[tuple[str, list[str]]]:
    """deb822 stanzas with `Types: deb`, their URIs and Suites."""
    entries = []
    for stanza in re.split(r"\n\s*\n", text):
        fields: dict[str, list[str]] = {}
        for line in stanza.splitlines():
            if line.startswith("#") or ":" not in line:
                continue
            key, value = line.split(":", 1)
            fields[key.strip().lower()] = value.split()
        if "deb" in fields.get("types", []) and fields.get("enabled", ["yes"]) != ["no"]:
            entries += [(uri, fields.get("suites", [])) for uri in fields.get("uris", [])]
    return entries


def ensure_debootstrap(log: Log) -> str:
    """The debootstrap executable, installed with apt-get first if it is missing."""
    found = shutil.which("debootstrap") or shutil.which("/usr/sbin/debootstrap")
    if found:
        return found
    if os.geteuid() != 0:
        raise DeployError("debootstrap is not installed, and installing it needs root")
    if shutil.which("apt-get") is None:
        raise DeployError("debootstrap is not installed, and there is no apt-get to install it")
    log("installing debootstrap (apt-get update, apt-get install debootstrap)")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    for argv in (["apt-get", "update"], ["apt-get", "install", "-y", "debootstrap"]):
        done = subprocess.run(
            argv, env=env, capture_output=True, text=True, timeout=APT_TIMEOUT_S, check=False
        )
        if done.returncode != 0:
            raise DeployError(f"`{' '.join(argv)}` failed: {done.stderr.strip()[-400:]}")
    return shutil.which("debootstrap") or "/usr/sbin/debootstrap"


def ensure_base(log: Log, *, rebuild: bool = False, tag: str = BASE_TAG) -> str:
    """`tag`, debootstrapped and imported unless it exists already (or `rebuild`)."""
    if image_exists(tag) and not rebuild:
        log(f"base {tag}: cached (pass --rebuild to build it again)")
        return tag
    debootstrap = ensure_debootstrap(log)
    mirror = host_mirror()
    log(f"base {tag}: debootstrap {SUITE} minbase from the host's mirror {mirror}")
    with tempfile.TemporaryDirectory(prefix="geoswarm-rootfs-", dir="/var/tmp") as work:
        rootfs = Path(work) / "rootfs"
        argv = [debootstrap, "--variant=minbase", f"--include={','.join(PACKAGES)}"]
        run_tool([*argv, SUITE, str(rootfs), mirror], timeout_s=DEBOOTSTRAP_TIMEOUT_S)
        for pruned in PRUNED:
            _empty(rootfs / pruned)
        _import(rootfs, tag)
    log(f"base {tag}: imported")
    return tag


def _empty(directory: Path) -> None:
    if directory.is_dir():
        for entry in directory.iterdir():
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()


def _import(rootfs: Path, tag: str) -> None:
    """`tar -C rootfs -c . | docker import - tag`, failing if either side fails."""
    tar = subprocess.Popen(
        ["tar", "--numeric-owner", "-C", str(rootfs), "-cf", "-", "."], stdout=subprocess.PIPE
    )
    changes = ["--change", "ENV LANG=C.UTF-8", "--change", 'CMD ["/bin/bash"]']
    try:
        done = subprocess.run(
            ["docker", "import", *changes, "-", tag],
            stdin=tar.stdout,
            capture_output=True,
            text=True,
            timeout=DEBOOTSTRAP_TIMEOUT_S,
            check=False,
        )
    finally:
        if tar.stdout is not None:
            tar.stdout.close()
        tar_code = tar.wait()
    if tar_code != 0 or done.returncode != 0:
        raise DeployError(f"docker import of {rootfs} failed: {done.stderr.strip()[-400:]}")
    docker("image", "inspect", tag)  # DeployError if the import left no image after all
