"""`rf.decode` refuses, with its own error, whatever is on the RF topic (regressions
found by fuzz/, docs/fuzzing.md): anyone on the bus can publish there."""

from __future__ import annotations

import msgpack
import pytest

from swarmd.vehicle import rf


@pytest.mark.parametrize(
    "body",
    [
        {b"v": 1, "id": "jam-1"},  # keys of two types: sorting them raised TypeError
        {"v": 1, b"id": "jam-1", "kind": "jam"},
    ],
)
def test_a_map_with_keys_of_mixed_types_is_an_rf_format_error(body: dict[object, object]) -> None:
    raw = msgpack.packb(body, use_bin_type=True, strict_types=False)
    with pytest.raises(rf.RFFormatError, match="bad_keys"):
        rf.decode(raw)
