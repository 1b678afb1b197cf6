"""The vehicles a scenario can name (``fleet.vehicle``): :class:`~mjquad.vehicles.spec.VehicleSpec`
objects by name. Kept apart from the plant registry (:mod:`mjquad.vehicles.registry`), whose
factories build fleets that look vehicles up here: one direction of import only."""

from __future__ import annotations

from mjquad.core.registry import Registry
from mjquad.vehicles.spec import CRAZYFLIE2, HUMMINGBIRD, VehicleSpec

VEHICLES: Registry[VehicleSpec] = Registry("fleet.vehicle", "vehicle")

VEHICLES.register("hummingbird", HUMMINGBIRD)
VEHICLES.register("crazyflie2", CRAZYFLIE2)


def vehicle(name_or_spec: str | VehicleSpec) -> VehicleSpec:
    """A spec as given, or the registered one of that name (ConfigError naming the accepted ones)."""
    return name_or_spec if isinstance(name_or_spec, VehicleSpec) else VEHICLES.get(name_or_spec)
