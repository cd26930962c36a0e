"""How the drones of a `swarm run` fly: the vehicle backend and each drone's autopilot.

`VehicleSetup` is what `launcher.runner.local` adds to every drone's (and zombie's)
`swarmd` command line: `--vehicle ardupilot --mavlink URL --on-finish ...` for an
autopilot, and `--gcs URL` for telemetry out, with any vehicle. Drone i's URL comes
from one of three places:

  SITL started here   tcp:127.0.0.1:5760 + 10·i (`launcher.runner.sitl`)
  --mavlink-base URL  the base's port + 10·i, the step of `sim_vehicle.py -n N`
  --mavlink-map FILE  a JSON object {"<drone id>": "URL", ...}: real vehicles, odd layouts

Every URL is checked with the backend's own rule (`check_mavlink_url`) before anything
starts; a bad one is a ConfigError naming it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from launcher.runner.sitl import PORT_STEP, SITLPlan, link_port
from swarmd.core.messages import DroneId
from swarmd.errors import ConfigError
from swarmd.vehicle.autopilot import ON_FINISH, check_mavlink_url

BASE_SCHEMES = ("tcp", "udpin", "udpout")
READY_TIMEOUT_S = 180.0  # wall: SITL's EKF takes about 40 s at speedup 1 to allow arming
MAX_PORT = 65535


@dataclass(frozen=True)
class VehicleSetup:
    """The vehicle flags of every drone (module docstring)."""

    vehicle: str = "kinematic"
    urls: tuple[str, ...] = ()  # drone i -> its autopilot's MAVLink URL
    on_finish: str = "land"
    altitude_m: float | None = None  # above home: a 2-D mission's altitude (None: swarmd's)
    ready_timeout_s: float = READY_TIMEOUT_S  # wall s for each vehicle to get airborne
    gcs: str | None = None  # udpout:HOST:PORT: every drone's own telemetry
    sitl: SITLPlan | None = None  # SITL instances this run starts

    def __post_init__(self) -> None:
        if (self.vehicle == "ardupilot") != bool(self.urls):
            raise ConfigError("--vehicle ardupilot needs a MAVLink URL for every drone")
        if self.on_finish not in ON_FINISH:
            raise ConfigError(f"--on-finish must be one of {', '.join(ON_FINISH)}")

    @property
    def autopilot(self) -> bool:
        return bool(self.urls)

    def describe(self) -> dict[str, Any]:
        """This setup, for summary.json's config."""
        if not self.autopilot:
            return {"vehicle": self.vehicle, "gcs": self.gcs}
        return {
            "vehicle": self.vehicle,
            "mavlink": list(self.urls),
            "sitl": None if self.sitl is None else str(self.sitl.binary),
            "on_finish": self.on_finish,
            "gcs": self.gcs,
        }

    def flags(self, drone: DroneId) -> list[str]:
        """The `swarmd` flags for `drone`."""
        flags = [] if self.gcs is None else ["--gcs", self.gcs]
        if not self.autopilot:
            return flags
        flags += ["--vehicle", self.vehicle, "--mavlink", self.urls[int(drone)]]
        flags += ["--on-finish", self.on_finish]
        if self.altitude_m is not None:
            flags += ["--altitude-m", repr(self.altitude_m)]
        return [*flags, "--ready-timeout", repr(self.ready_timeout_s)]


def sitl_urls(drones: int) -> tuple[str, ...]:
    """Drone i's link to the SITL instance i this run starts."""
    return tuple(f"tcp:127.0.0.1:{link_port(DroneId(i))}" for i in range(drones))


def base_urls(base: str, drones: int) -> tuple[str, ...]:
    """SCHEME:HOST:PORT + 10·i for every drone; ConfigError for a bad base."""
    scheme, _, rest = base.partition(":")
    host, _, port_text = rest.rpartition(":")
    if scheme not in BASE_SCHEMES or not host or not port_text.isdigit():
        raise ConfigError(
            f"--mavlink-base {base}: expected tcp:HOST:PORT (or udpin:/udpout:HOST:PORT)"
        )
    port, last = int(port_text), int(port_text) + PORT_STEP * (drones - 1)
    if port <= 0 or last > MAX_PORT:
        raise ConfigError(
            f"--mavlink-base {base}: {drones} drones need ports {port}..{last} "
            f"(step {PORT_STEP}), beyond {MAX_PORT}"
        )
    urls = tuple(f"{scheme}:{host}:{port + PORT_STEP * i}" for i in range(drones))
    for url in urls:
        check_mavlink_url(url)
    return urls


def load_mavlink_map(path: Path, drones: int) -> tuple[str, ...]:
    """Drone i's URL from a JSON object {"0": "tcp:...", ...} naming every drone once."""
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ConfigError(f"--mavlink-map {path}: cannot read ({err.strerror})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"--mavlink-map {path}: not JSON ({err})") from None
    if not isinstance(raw, dict):
        raise ConfigError(f'--mavlink-map {path}: expected an object {{"0": "URL", ...}}')
    wanted = {str(i) for i in range(drones)}
    unknown, missing = sorted(set(raw) - wanted), sorted(wanted - set(raw), key=int)
    if unknown:
        raise ConfigError(f"--mavlink-map {path}: no drone {unknown[0]!r} (ids 0..{drones - 1})")
    if missing:
        raise ConfigError(f"--mavlink-map {path}: no URL for drone {missing[0]}")
    urls = tuple(raw[str(i)] for i in range(drones))
    for i, url in enumerate(urls):
        if not isinstance(url, str):
            raise ConfigError(f"--mavlink-map {path}: drone {i}'s URL is not a string")
        try:
            check_mavlink_url(url)
        except ConfigError as err:
            raise ConfigError(f"--mavlink-map {path}: drone {i}: {err}") from None
    shared = sorted({u for u in urls if urls.count(u) > 1})
    if shared:
        raise ConfigError(f"--mavlink-map {path}: {shared[0]} is given to more than one drone")
    return urls


__all__ = ["READY_TIMEOUT_S", "VehicleSetup", "base_urls", "load_mavlink_map", "sitl_urls"]
