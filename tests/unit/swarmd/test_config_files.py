"""Regression tests for `swarmd.config.load_file` from fuzzing (fuzz/, docs/fuzzing.md)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from swarmd.config import load_file
from swarmd.errors import ConfigError


@dataclass(frozen=True)
class _Doc:
    name: str


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_a_file_that_is_not_utf8_is_a_config_error(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"doc{suffix}"
    path.write_bytes(b'{"name": "caf\xd4"}' if suffix == ".json" else b'name = "caf\xd4"')
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_file(_Doc, path)
