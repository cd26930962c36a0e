"""What an outsider puts on the bus: pure builders of keys and payloads.

Nothing here opens a socket or reads a clock; `adversary.outsider` paces and sends.
Every builder takes a `random.Random` the caller seeded, so a run can be repeated.

- `forged`: a well-formed message of any phase, claiming a real drone's id, signed
  with the outsider's own key and tagged with MACs derived from it (`PairwiseMacs`
  over the outsider's key): every check up to the tag passes, the tag does not.
  Given a stolen clue, the same builder signs and tags as the drone itself.
- `lookalike`: msgpack that looks like a frame (the 8-item envelope, right version and
  mission, plausible counters) with a random body, signature and tags; sometimes
  mutated (a float step, a huge sender, an extra item, a wrong version).
- `noise`: random bytes, from one byte to beyond the envelope cap.
- `emitter`: a fake GNSS emitter for the RF topic (a wide jammer, a spoofer or a
  harmless distinct one), and `rf_lookalike`, a near-valid RF map.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import Literal

import msgpack

from swarmd import codec
from swarmd.core.messages import (
    DIGEST_BYTES,
    NONCE_BYTES,
    SEEN_DIGEST_BYTES,
    Abstain,
    Commit,
    Decide,
    DroneId,
    Evidence,
    Header,
    Message,
    MessageKind,
    Reveal,
    Withdraw,
    seen_entry,
)
from swarmd.crypto import MAC_BYTES, SIGNATURE_BYTES, PairwiseMacs, Signer
from swarmd.transport import keys
from swarmd.vehicle import rf

# The kinds this module can forge (a kind added to the protocol later is not forged
# until a builder for it is written here).
PHASES = (
    MessageKind.COMMIT,
    MessageKind.REVEAL,
    MessageKind.WITHDRAW,
    MessageKind.DECIDE,
    MessageKind.ABSTAIN,
    MessageKind.EVIDENCE,
)
MAX_NOISE_BYTES = codec.MAX_ENVELOPE_BYTES + 64  # a few past the cap: the cap is a target
SPREAD_M = 500.0  # forged positions land within this of the origin
WIDE_RANGE_M = 1e9  # the one-message jammer of the issue that found it
Sample = tuple[str, bytes]


@dataclass(frozen=True)
class Target:
    """What an outsider knows of the mission: all of it public (the manifest, the keys)."""

    mission: str
    roster: int
    dim: int
    drone_keys: tuple[str, ...]
    commit_reveal: bool = True

    def drone(self, rng: random.Random) -> DroneId:
        return DroneId(rng.randrange(self.roster))

    def protocol_key(self, rng: random.Random, step: int) -> str:
        phase = rng.choice(PHASES)
        return keys.message(self.mission, step, phase, self.drone(rng))


@dataclass
class Forger:
    """Builds forged frames claiming drone ids, signed with `signer`.

    `stolen` is the id whose real key `signer` is (a stolen clue), or None: then
    the signer is the outsider's own key and every claimed id is a lie."""

    target: Target
    signer: Signer
    stolen: DroneId | None = None
    _macs: dict[int, PairwiseMacs] = field(default_factory=dict)

    def claim(self, rng: random.Random) -> DroneId:
        return self.stolen if self.stolen is not None else self.target.drone(rng)

    def frame(self, message: Message) -> bytes:
        """`message` encoded, signed and tagged as `message.header.sender` would."""
        sender = int(message.header.sender)
        macs = self._macs.get(sender)
        if macs is None:
            t = self.target
            macs = PairwiseMacs(self.signer, t.drone_keys, sender, t.mission)
            self._macs[sender] = macs
        return codec.frame(codec.encode(message, self.signer), macs)

    def forged(self, rng: random.Random, step: int, attempt: int = 0) -> Sample:
        """One forged frame for `step`, of a random phase, and its key."""
        header = Header(self.target.mission, step, attempt, self.claim(rng))
        phase = rng.choice(PHASES)
        try:
            frame = self.frame(self.message(rng, header, phase))
        except ValueError:  # a kind whose fields grew since this builder was written
            phase = MessageKind.COMMIT
            frame = self.frame(self.message(rng, header, phase))
        return keys.message(self.target.mission, step, phase, header.sender), frame

    def message(self, rng: random.Random, header: Header, phase: MessageKind) -> Message:
        """A message of `phase` that any decoder of the mission would parse."""
        t = self.target
        match phase:
            case MessageKind.COMMIT:
                return Commit(header, rng.randbytes(DIGEST_BYTES))
            case MessageKind.REVEAL:
                nonce = rng.randbytes(NONCE_BYTES) if t.commit_reveal else b""
                return Reveal(header, self._point(rng), nonce)
            case MessageKind.WITHDRAW:
                return Withdraw(header, "no_fix")
            case MessageKind.DECIDE:
                ids = list(range(t.roster))
                rng.shuffle(ids)
                cut = rng.randrange(len(ids) + 1)
                inliers = tuple(DroneId(i) for i in sorted(ids[:cut]))
                outliers = tuple(DroneId(i) for i in sorted(ids[cut:]))
                seen = b"".join(seen_entry(d, rng.randbytes(SEEN_DIGEST_BYTES)) for d in inliers)
                return Decide(header, self._point(rng), inliers, outliers, seen)
            case MessageKind.ABSTAIN:
                return Abstain(header, "no_quorum")
            case MessageKind.EVIDENCE:
                # Two envelopes "from" an honest drone: a false equivocation proof.
                accused = t.drone(rng)
                inner = Header(t.mission, header.step, header.attempt, accused)
                quoted = tuple(
                    codec.encode(Commit(inner, rng.randbytes(DIGEST_BYTES)), self.signer)
                    for _ in range(2)
                )
                return Evidence(header, accused, quoted)
        raise AssertionError(phase)  # every MessageKind is handled above

    def _point(self, rng: random.Random) -> tuple[float, ...]:
        return tuple(rng.uniform(-SPREAD_M, SPREAD_M) for _ in range(self.target.dim))


def noise(rng: random.Random) -> bytes:
    """Random bytes: mostly short, sometimes up to just past the envelope cap."""
    size = rng.randrange(1, 256) if rng.random() < 0.8 else rng.randrange(256, MAX_NOISE_BYTES)
    return rng.randbytes(size)


def lookalike(rng: random.Random, target: Target, step: int) -> bytes:
    """msgpack shaped like a frame, with random contents (see the module docstring)."""
    phase = int(rng.choice(PHASES))
    body: dict[str, object] = {
        rng.choice("hpnrqisae"): rng.choice(
            [rng.random(), rng.randbytes(rng.randrange(40)), rng.randrange(2**16), "x", [1.0] * 3]
        )
        for _ in range(rng.randrange(1, 5))
    }
    items: list[object] = [codec.VERSION, target.mission, step, 0, phase, int(target.drone(rng))]
    items += [body, rng.randbytes(SIGNATURE_BYTES)]
    mutation = rng.randrange(6)
    if mutation == 1:
        items[2] = float(step)  # a float step
    elif mutation == 2:
        items[5] = 10_000  # a sender far outside the roster
    elif mutation == 3:
        items.append(None)  # a ninth item
    elif mutation == 4:
        items[0] = codec.VERSION + 1
    envelope: bytes = msgpack.packb(items, use_bin_type=True)
    return envelope + rng.randbytes(MAC_BYTES * target.roster)


EmitterKind = Literal["wide_jam", "spoof", "harmless"]


def emitter(
    rng: random.Random, target: Target, kind: EmitterKind, serial: int, sent_s: float
) -> Sample:
    """A fake emitter on the RF topic (see the module docstring); `serial` makes a
    harmless one's id distinct, for the emitter-table flood. Sent at `sent_s` (Unix s),
    with a made-up launcher authorisation and a random signature: it has neither."""
    origin = (0.0,) * target.dim
    if kind == "wide_jam":
        e = rf.Emitter("outsider-jam", "jam", origin, WIDE_RANGE_M)
    elif kind == "spoof":
        drift = tuple(rng.uniform(-5.0, 5.0) for _ in range(target.dim))
        e = rf.Emitter("outsider-spoof", "spoof", origin, WIDE_RANGE_M, drift_enu_m_s=drift)
    else:
        far = tuple(1e6 + rng.uniform(0.0, 1e3) for _ in range(target.dim))
        e = rf.Emitter(f"o{serial}", "jam", far, 1.0)
    return keys.gnss_emitter(target.mission, e.emitter_id), _encode(e, rng, sent_s)


def _encode(e: rf.Emitter, rng: random.Random, sent_s: float) -> bytes:
    """`rf.encode` with a made-up launcher authorisation and a random signature."""

    def sign(data: bytes) -> bytes:
        return rng.randbytes(SIGNATURE_BYTES)

    return rf.encode(e, sent_s=sent_s, authorisation=rng.randbytes(96), sign=sign)


def rf_lookalike(rng: random.Random, target: Target, sent_s: float) -> Sample:
    """A near-valid RF message: a well-formed one with one value made wrong (a NaN, a
    huge id, a bad kind, a list where a number goes, a missing signature...)."""
    name = f"g{rng.randrange(10**6)}"
    good = _encode(rf.Emitter(name, "jam", (0.0,) * target.dim, 10.0), rng, sent_s)
    body = msgpack.unpackb(good, raw=False)
    broken = rng.choice(sorted(body))
    body[broken] = rng.choice([float("nan"), "x" * 100, [1e308] * 9, -1.0, None, b""])
    raw: bytes = msgpack.packb(body, use_bin_type=True)
    return keys.gnss_emitter(target.mission, name), raw
