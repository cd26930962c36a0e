"""What the core draws at random: commitment nonces and RANSAC's subsets.

The core never reaches for global randomness; whoever builds a `Node` hands it a
`Randomness`. numpy's `Generator` is one, and the simulator, the replay and the tests
seed theirs so that runs repeat. A drone process passes `swarmd.daemon.SystemRandomness`
instead, the kernel's generator: a nonce must be unpredictable to the peers it hides a
position from, which a seeded PCG64 does not promise, and the drone then never imports
`numpy.random` (2.2-6.6 MiB of its resident set, depending on the page cache:
docs/figures.md "Memory").
"""

from __future__ import annotations

from typing import Protocol

from swarmd.core.spheres import IntArray


class Randomness(Protocol):
    def bytes(self, length: int) -> bytes:
        """`length` random bytes."""
        ...

    def integers(self, low: int, high: int, size: tuple[int, int]) -> IntArray:
        """An array of shape `size` of integers drawn uniformly from [low, high)."""
        ...
