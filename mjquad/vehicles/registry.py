"""The vehicles (``fleet.vehicle``) and plants (``plant``) a scenario can name.

``VEHICLES`` holds :class:`~mjquad.vehicles.spec.VehicleSpec` objects; ``PLANTS`` holds factories
``(PlantContext) -> Plant`` (see :mod:`mjquad.vehicles.plant`). The built-in plant factories import
their modules on first call, so validating a name never imports mujoco.
"""

from __future__ import annotations

from mjquad.core.registry import Registry
from mjquad.vehicles.plant import PlantContext, PlantFactory
from mjquad.vehicles.spec import CRAZYFLIE2, HUMMINGBIRD, VehicleSpec

VEHICLES: Registry[VehicleSpec] = Registry("fleet.vehicle", "vehicle")
PLANTS: Registry[PlantFactory] = Registry("plant", "plant")

VEHICLES.register("hummingbird", HUMMINGBIRD)
VEHICLES.register("crazyflie2", CRAZYFLIE2)


@PLANTS.register("mujoco")
def _mujoco(ctx: PlantContext):
    from mjquad.vehicles.mujoco_plant import MujocoPlant

    return MujocoPlant.from_context(ctx)


@PLANTS.register("reference")
def _reference(ctx: PlantContext):
    from mjquad.vehicles.reference import ReferencePlant

    return ReferencePlant.from_context(ctx)


def vehicle(name_or_spec: str | VehicleSpec) -> VehicleSpec:
    """A spec as given, or the registered one of that name (ConfigError naming the accepted ones)."""
    return name_or_spec if isinstance(name_or_spec, VehicleSpec) else VEHICLES.get(name_or_spec)
