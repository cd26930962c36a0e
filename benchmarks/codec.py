"""Wire codec cost: encode+sign and decode+verify per message, in microseconds, as JSON.

    python benchmarks/codec.py [--drones 101] [--repeat 2000]

Figures are the best of five runs of `--repeat` calls each (the least disturbed by
the rest of the machine). Reveal is the message every drone sends each step; Decide
is the largest routine message (its inliers, outliers and `seen` grow with the roster).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import timeit
from collections.abc import Callable, Sequence
from functools import partial

from swarmd.codec import MAX_DRONES, Decoder, encode
from swarmd.core.messages import (
    Decide,
    DroneId,
    Header,
    Message,
    Reveal,
    envelope_digest,
    pack_seen,
)
from swarmd.crypto import Signer

MISSION = "bench-mission"
SENDER = DroneId(0)


def messages(drones: int) -> dict[str, Message]:
    """A 3-D Reveal, and a Decide that names every drone (a tenth of them outliers)."""
    header = Header(MISSION, 12, 0, SENDER)
    ids = [DroneId(i) for i in range(drones)]
    cut = drones - drones // 10
    seen = pack_seen((i, envelope_digest(i.to_bytes(2, "big"))) for i in ids)
    return {
        "reveal": Reveal(header, (1234.5, -678.25, 90.125), bytes(range(16))),
        "decide": Decide(header, (1.0, 2.0, 3.0), tuple(ids[:cut]), tuple(ids[cut:]), seen),
    }


def best_us(call: Callable[[], object], repeat: int) -> float:
    runs = timeit.repeat(call, number=repeat, repeat=5)
    return round(min(runs) / repeat * 1e6, 2)


def measure(drones: int, repeat: int) -> dict[str, object]:
    signers = [Signer.from_hex(hashlib.sha256(b"%d" % i).hexdigest()) for i in range(drones)]
    decoder = Decoder(MISSION, 3, [s.public_hex for s in signers], commit_reveal=True)
    figures: dict[str, object] = {}
    for name, message in messages(drones).items():
        raw = encode(message, signers[SENDER])
        assert decoder.decode(raw) == message
        figures[name] = {
            "bytes": len(raw),
            "encode_sign_us": best_us(partial(encode, message, signers[SENDER]), repeat),
            "decode_verify_us": best_us(partial(decoder.decode, raw), repeat),
        }
    return figures


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--drones", type=int, default=101)
    parser.add_argument("--repeat", type=int, default=2000)
    args = parser.parse_args(argv)
    if not 1 <= args.drones <= MAX_DRONES or args.repeat < 1:
        parser.error(f"--drones must be 1 to {MAX_DRONES} and --repeat at least 1")
    result = {
        "benchmark": "codec",
        "drones": args.drones,
        "dim": 3,
        "python": platform.python_version(),
        "messages": measure(args.drones, args.repeat),
    }
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
