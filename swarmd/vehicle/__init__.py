"""Vehicle backends behind one Protocol (`base.Vehicle`), registered by name."""

import random

from swarmd.vehicle.base import VEHICLES, Vehicle, VehicleSpec, make_vehicle, register


def _ardupilot(spec: VehicleSpec, rng: random.Random) -> Vehicle:
    # Imported only when asked for: pymavlink costs a drone about 15 MiB of memory.
    from swarmd.vehicle.ardupilot import ArduPilotVehicle

    return ArduPilotVehicle(spec, rng)


register("ardupilot", _ardupilot)

__all__ = ["VEHICLES", "Vehicle", "VehicleSpec", "make_vehicle", "register"]
