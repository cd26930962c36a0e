"""Not a real target: it crashes on purpose, on an input its seed leads straight to, so
that a test can check that the runner reports a crash as a finding (and a test that
runs a real harness can fail)."""

from __future__ import annotations

from pathlib import Path

from fuzz.common import PARSED, Harness


def one_input(data: bytes) -> str:
    if data.startswith(b"boom"):
        raise RuntimeError("the canary sang")
    return PARSED


def build(workdir: Path, target: str = "canary") -> Harness:
    return Harness(one_input, (b"boo", b"boom"))
