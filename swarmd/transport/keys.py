"""Every Zenoh key expression geoswarm uses, in one place.

geoswarm/<mission>/s/<step>/<phase>/<drone>   protocol messages (signed envelopes)
geoswarm/<mission>/alive/<drone>              liveliness token (membership)
geoswarm/<mission>/telemetry/<drone>          position and phase, for ground tools
geoswarm/<mission>/env/gnss/<emitter>         simulated RF environment (jammers, spoofers)
geoswarm/<mission>/ctl/<command>              control signals (the fan-in benchmark's "go")
geoswarm/<mission>/adv/<channel>              colluding zombies' private channel
"""

from __future__ import annotations

from swarmd.core.messages import DroneId, MessageKind

ROOT = "geoswarm"
MAX_ID_DIGITS = 10  # a step or drone id in a key, in decimal, at most (codec.MAX_COUNTER fits)


def message(mission: str, step: int, phase: MessageKind, drone: DroneId) -> str:
    return f"{phase_prefix(mission, step, phase)}{int(drone)}"


def phase_prefix(mission: str, step: int, phase: MessageKind) -> str:
    """What every `message` key of one step and phase starts with."""
    return f"{ROOT}/{mission}/s/{step}/{phase_segment(phase)}/"


def phase_segment(phase: MessageKind) -> str:
    """How `phase` is spelled in a `message` key."""
    return phase.name.lower()


def all_messages(mission: str) -> str:
    return f"{ROOT}/{mission}/s/**"


def step_and_phase(mission: str, key: str) -> tuple[int, str] | None:
    """(step, phase name) from a `message` key of `mission`; None if it is not one."""
    prefix = f"{ROOT}/{mission}/s/"
    if not key.startswith(prefix):
        return None
    step, _, rest = key[len(prefix) :].partition("/")
    phase = rest.partition("/")[0]
    ok = step.isascii() and step.isdecimal() and len(step) <= MAX_ID_DIGITS
    return (int(step), phase) if ok and phase else None


def alive(mission: str, drone: DroneId) -> str:
    return f"{ROOT}/{mission}/alive/{int(drone)}"


def all_alive(mission: str) -> str:
    return f"{ROOT}/{mission}/alive/*"


def drone_of_alive_key(key: str) -> DroneId | None:
    """The drone id at the end of a liveliness key, or None if it is not one (anyone
    can declare a token: '²' passes isdigit and fails int, and so do 5,000 digits)."""
    tail = key.rsplit("/", 1)[-1]
    ok = tail.isascii() and tail.isdecimal() and len(tail) <= MAX_ID_DIGITS
    return DroneId(int(tail)) if ok else None


def telemetry(mission: str, drone: DroneId) -> str:
    return f"{ROOT}/{mission}/telemetry/{int(drone)}"


def gnss_emitter(mission: str, emitter: str) -> str:
    return f"{ROOT}/{mission}/env/gnss/{emitter}"


def all_gnss_emitters(mission: str) -> str:
    return f"{ROOT}/{mission}/env/gnss/*"


def control(mission: str, command: str) -> str:
    return f"{ROOT}/{mission}/ctl/{command}"


def adversary(mission: str, channel: str) -> str:
    return f"{ROOT}/{mission}/adv/{channel}"


def raw_message(mission: str, step: int, drone: DroneId) -> str:
    """Where a relayed or undecodable envelope goes (still under `all_messages`)."""
    return f"{ROOT}/{mission}/s/{step}/raw/{int(drone)}"
