"""The Debian mirror for the base image comes from the host's apt sources
(launcher.deploy.base.host_mirror): one-line lists and deb822 files alike."""

from __future__ import annotations

from pathlib import Path

import pytest

from launcher.deploy.base import host_mirror
from launcher.deploy.docker import DeployError

MIRROR = "http://mirror.invalid/debian"


def test_a_one_line_list_gives_its_main_suite(tmp_path: Path) -> None:
    listed = tmp_path / "sources.list"
    listed.write_text(
        "# comment\n"
        "deb-src http://src.invalid/debian bookworm main\n"
        "deb http://security.invalid/debian-security bookworm-security main\n"
        f"deb [arch=amd64 signed-by=/k.gpg] {MIRROR} bookworm main contrib\n"
    )
    assert host_mirror([listed]) == MIRROR


def test_deb822_sources_skip_disabled_and_update_only_stanzas(tmp_path: Path) -> None:
    folder = tmp_path / "sources.list.d"
    folder.mkdir()
    (folder / "debian.sources").write_text(
        "Types: deb\nURIs: http://off.invalid/debian\nSuites: bookworm\nEnabled: no\n\n"
        "Types: deb\nURIs: http://security.invalid/debian-security\nSuites: bookworm-security\n\n"
        f"Types: deb deb-src\n# a comment\nURIs: {MIRROR}\nSuites: bookworm bookworm-updates\n"
        "Components: main\n"
    )
    (folder / "ignored.list.disabled").write_text("deb http://other.invalid/debian bookworm main\n")
    assert host_mirror([tmp_path / "sources.list", folder]) == MIRROR


def test_no_archive_is_a_clear_error(tmp_path: Path) -> None:
    (tmp_path / "only-security.list").write_text(
        "deb http://security.invalid/debian-security bookworm-security main\n"
    )
    with pytest.raises(DeployError, match="no Debian archive in the host's apt sources"):
        host_mirror([tmp_path / "only-security.list", tmp_path / "missing.list"])
