"""Vehicle backends behind one Protocol (`base.Vehicle`), registered by name."""

from swarmd.vehicle.base import VEHICLES, Vehicle, VehicleSpec, make_vehicle, register

__all__ = ["VEHICLES", "Vehicle", "VehicleSpec", "make_vehicle", "register"]
