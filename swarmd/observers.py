"""What watches one drone from outside the protocol: its vehicle recorder and, with
`--gcs URL`, its MAVLink telemetry to a ground station.

`DroneObservers` is what `swarmd` hands the daemon (`on_action`, `on_telemetry`) and
the autopilot's preparation (`watch`). The MAVLink encoder (`swarmd.gcs`) is imported
only when a ground station is asked for: a kinematic drone does not load pymavlink.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from swarmd.core import events as ev
from swarmd.core.messages import DroneId
from swarmd.disclosure import PositionDisclosure
from swarmd.errors import ConfigError
from swarmd.eventlog import EventLog
from swarmd.mission import Origin
from swarmd.track import VehicleRecorder
from swarmd.vehicle.base import Vehicle

if TYPE_CHECKING:
    from swarmd.gcs import GCSTelemetry, UDPSender


def check_gcs_url(url: str) -> None:
    """ConfigError unless `url` is `udpout:HOST:PORT` (checked without pymavlink)."""
    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme != "udpout" or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"--gcs {url}: expected udpout:HOST:PORT, where the GCS listens")


class DroneObservers:
    """The recorder, and the ground station's telemetry if there is one."""

    def __init__(
        self,
        recorder: VehicleRecorder,
        gcs: GCSTelemetry | None = None,
        sender: UDPSender | None = None,
    ) -> None:
        self.recorder, self.gcs, self.sender = recorder, gcs, sender

    @classmethod
    def open(
        cls,
        drone: DroneId,
        vehicle: Vehicle,
        log: EventLog,
        origin: Origin,
        gcs_url: str | None,
        *,
        disclosure: PositionDisclosure | None = None,
    ) -> DroneObservers:
        """The observers of `drone`; with `gcs_url`, a socket towards the ground station,
        which shows the position `disclosure` allows (`swarmd.disclosure`)."""
        recorder = VehicleRecorder(vehicle, log)
        if gcs_url is None:
            return cls(recorder)
        from swarmd.gcs import GCSTelemetry, UDPSender

        sender = UDPSender(gcs_url)
        gcs = GCSTelemetry(drone, vehicle, origin, sender.send, disclosure=disclosure)
        return cls(recorder, gcs, sender)

    def watch(self, should_stop: Callable[[], bool]) -> Callable[[], bool]:
        """`should_stop` for the autopilot's preparation, ticking every observer."""

        def check() -> bool:
            self.on_telemetry(None)
            return should_stop()

        return check

    def on_action(self, action: ev.Action, now_s: float) -> None:
        if self.gcs is not None:
            self.gcs.on_action(action, now_s)

    def on_telemetry(self, now_s: float | None) -> None:
        """A telemetry tick at mission time `now_s` (None: the mission clock is not running)."""
        self.recorder.on_telemetry(now_s)
        if self.gcs is not None:
            self.gcs.on_telemetry(now_s)

    def close(self) -> None:
        if self.sender is not None:
            self.sender.close()


__all__ = ["DroneObservers", "check_gcs_url"]
