"""`geoswarm:<version>`: the one image every router, drone, zombie and emitter runs.

The image is built from `deploy/Dockerfile` and a wheelhouse built on this host, so
the image build itself needs no network: the Dockerfile installs with
`pip install --no-index`. The wheelhouse holds the project's own wheel (with the
compiled solver kernels) and its runtime dependencies, pinned to the versions this
interpreter has installed, minus what no drone needs (matplotlib: drones do not
plot; the test extras are never included). Dependency wheels are cached by their
pinned list, the project's wheel by a digest of the source; the image carries that
digest as a label, so `ensure_image` rebuilds exactly when the code has changed.

The base is the first that works (`choose_base`): `--base` if given; the
Dockerfile's default registry image if it is here or a registry serves it; else the
debootstrapped `launcher.deploy.base.BASE_TAG`.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import re
import shutil
import sys
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from launcher.deploy import base as debian
from launcher.deploy.docker import (
    DeployError,
    docker,
    image_exists,
    image_label,
    image_size_bytes,
    run_tool,
)

ROOT = Path(__file__).resolve().parents[2]
REGISTRY_BASE = "python:3.11-slim-bookworm"  # the Dockerfile's default ARG BASE
# Not in the image: plots are drawn, and certificates issued, by the launcher on the host.
LEFT_OUT = frozenset({"matplotlib", "cryptography"})
SOURCE_LABEL = "org.geoswarm.source"
BASE_LABEL = "org.geoswarm.base"
SOURCES = ("swarmd", "launcher", "adversary")
SOURCE_SUFFIXES = (".py", ".c")
PULL_TIMEOUT_S = 120.0
WHEEL_TIMEOUT_S = 900.0
BUILD_TIMEOUT_S = 900.0
CACHE_ENV = "GEOSWARM_CACHE"

Log = Callable[[str], None]


@dataclass(frozen=True)
class ImageReport:
    """What `ensure_image` did: the tag, the base it used, whether it built, how long."""

    tag: str
    base: str
    built: bool
    build_s: float
    size_bytes: int
    source_digest: str

    @property
    def source_tag(self) -> str:
        """The tag of this very source (`geoswarm:<version>-<digest>`), which no later
        build re-points: a test session or a benchmark can hold on to it."""
        return f"{self.tag}-{self.source_digest}"


def deploy_dir(root: Path = ROOT) -> Path:
    """The source checkout's deploy/ folder (DeployError if this is not a checkout)."""
    folder = root / "deploy"
    if not (folder / "Dockerfile").is_file():
        raise DeployError(f"{folder}/Dockerfile not found: `swarm deploy` runs from a checkout")
    return folder


def project_version(root: Path = ROOT) -> str:
    return str(_pyproject(root)["project"]["version"])


def image_tag(root: Path = ROOT) -> str:
    return f"geoswarm:{project_version(root)}"


def cache_dir() -> Path:
    configured = os.environ.get(CACHE_ENV)
    if configured:
        return Path(configured)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "geoswarm"


def runtime_requirements(root: Path = ROOT) -> list[str]:
    """The project's dependencies a drone needs, pinned to the versions installed here."""
    pinned = []
    for requirement in _pyproject(root)["project"]["dependencies"]:
        match = re.match(r"[A-Za-z0-9_.\-]+", requirement)
        name = match.group(0) if match else requirement
        if name.lower() in LEFT_OUT:
            continue
        try:
            pinned.append(f"{name}=={importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            pinned.append(requirement)
    return pinned


def source_digest(root: Path = ROOT) -> str:
    """A digest of everything that goes into the image: code, build files, Dockerfile."""
    digest = hashlib.sha256()
    files = [root / "pyproject.toml", root / "setup.py", deploy_dir(root) / "Dockerfile"]
    for package in SOURCES:
        files += sorted(p for p in (root / package).rglob("*") if p.suffix in SOURCE_SUFFIXES)
    for path in files:
        digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def ensure_image(
    log: Log, *, rebuild: bool = False, base: str | None = None, root: Path = ROOT
) -> ImageReport:
    """The project's image, built unless an image of this very source exists already."""
    tag, digest = image_tag(root), source_digest(root)
    exact = f"{tag}-{digest}"
    if not rebuild and base is None and image_label(exact, SOURCE_LABEL) == digest:
        used = image_label(exact, BASE_LABEL) or "unknown"
        docker("tag", exact, tag)  # another checkout may have built the version tag since
        log(f"image {tag}: up to date (source {digest}, base {used})")
        return ImageReport(tag, used, False, 0.0, image_size_bytes(tag), digest)
    started = time.monotonic()
    chosen = choose_base(log, rebuild=rebuild, explicit=base)
    context = _context(root, digest, log)
    argv = ["build", "--tag", tag, "--tag", exact, "--build-arg", f"BASE={chosen}"]
    argv += ["--label", f"{SOURCE_LABEL}={digest}", "--label", f"{BASE_LABEL}={chosen}"]
    log(f"image {tag}: docker build on base {chosen}")
    try:
        run_tool(["docker", *argv, str(context)], timeout_s=BUILD_TIMEOUT_S, env=_build_env())
    finally:
        shutil.rmtree(context, ignore_errors=True)
    elapsed = time.monotonic() - started
    _remove_untagged()
    size = image_size_bytes(tag)
    log(f"image {tag}: built in {elapsed:.0f} s, {size / 1e6:.0f} MB, base {chosen}")
    return ImageReport(tag, chosen, True, elapsed, size, digest)


def choose_base(log: Log, *, rebuild: bool = False, explicit: str | None = None) -> str:
    """The base image to build on, saying which one and why."""
    if explicit is not None:
        if not image_exists(explicit):
            docker("pull", explicit, timeout_s=PULL_TIMEOUT_S)
        log(f"base {explicit}: given with --base")
        return explicit
    if image_exists(REGISTRY_BASE):
        log(f"base {REGISTRY_BASE}: found locally")
        return REGISTRY_BASE
    pulled = docker("pull", REGISTRY_BASE, timeout_s=PULL_TIMEOUT_S, check=False)
    if pulled.returncode == 0:
        log(f"base {REGISTRY_BASE}: pulled from the registry")
        return REGISTRY_BASE
    reason = (pulled.stderr.strip().splitlines() or ["no answer"])[-1]
    log(f"base {REGISTRY_BASE}: no registry answers ({reason[:120]}); using {debian.BASE_TAG}")
    return debian.ensure_base(log, rebuild=rebuild)


def _context(root: Path, digest: str, log: Log) -> Path:
    """A build context: the Dockerfile and wheels/deps, wheels/app (nothing else)."""
    deps = _dependency_wheels(log)
    app = _project_wheel(root, digest, log)
    context = cache_dir() / f"context-{digest}-{os.getpid()}"
    shutil.rmtree(context, ignore_errors=True)
    (context / "wheels").mkdir(parents=True)
    shutil.copy2(deploy_dir(root) / "Dockerfile", context / "Dockerfile")
    shutil.copytree(deps, context / "wheels" / "deps")
    shutil.copytree(app, context / "wheels" / "app")
    return context


def _dependency_wheels(log: Log) -> Path:
    requirements = runtime_requirements()
    key = hashlib.sha256("\n".join([sys.version, *requirements]).encode()).hexdigest()[:16]
    folder = cache_dir() / f"wheels-deps-{key}"
    if (folder / ".complete").is_file():
        log(f"wheelhouse: dependencies cached ({folder})")
        return folder
    log(f"wheelhouse: pip wheel {' '.join(requirements)}")
    return _wheel(folder, requirements)


def _project_wheel(root: Path, digest: str, log: Log) -> Path:
    folder = cache_dir() / f"wheels-app-{digest}"
    if (folder / ".complete").is_file():
        return folder
    log(f"wheelhouse: the project's wheel from {root}")
    return _wheel(folder, ["--no-deps", str(root)])


def _wheel(folder: Path, argv: list[str]) -> Path:
    """`pip wheel` into `folder`, marked complete only once pip has succeeded."""
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    command = [sys.executable, "-m", "pip", "wheel", "--quiet", "--wheel-dir", str(folder)]
    run_tool([*command, *argv], timeout_s=WHEEL_TIMEOUT_S)
    (folder / ".complete").touch()
    return folder


def _remove_untagged() -> None:
    """Earlier builds of ours that no tag names any more (not the build cache's stages)."""
    listed = docker("images", "--quiet", "--filter", "dangling=true", "--filter",
                    f"label={SOURCE_LABEL}", check=False)  # fmt: skip
    for image in set(listed.stdout.split()):
        docker("image", "rm", image, check=False)  # in use by a container: it stays


def _build_env() -> dict[str, str]:
    """The legacy builder where BuildKit's buildx plugin is absent (it would refuse)."""
    has_buildx = run_tool(["docker", "buildx", "version"], check=False).returncode == 0
    return {**os.environ, **({} if has_buildx else {"DOCKER_BUILDKIT": "0"})}


def _pyproject(root: Path) -> dict[str, Any]:
    with (root / "pyproject.toml").open("rb") as handle:
        return tomllib.load(handle)
