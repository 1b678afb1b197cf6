"""The vehicles (``fleet.vehicle``) and plants (``plant``) a scenario can name.

``VEHICLES`` (from :mod:`mjquad.vehicles.catalog`) holds :class:`~mjquad.vehicles.spec.VehicleSpec`
objects; ``PLANTS`` holds factories ``(PlantContext) -> Plant`` (see :mod:`mjquad.vehicles.plant`). The built-in plant factories import
their modules on first call, so validating a name never imports mujoco.
"""

from __future__ import annotations

from mjquad.core.registry import Registry
from mjquad.vehicles.catalog import VEHICLES, vehicle
from mjquad.vehicles.plant import PlantContext, PlantFactory

__all__ = ["PLANTS", "VEHICLES", "vehicle"]

PLANTS: Registry[PlantFactory] = Registry("plant", "plant")


@PLANTS.register("mujoco")
def _mujoco(ctx: PlantContext):
    from mjquad.vehicles.mujoco_plant import MujocoPlant

    return MujocoPlant.from_context(ctx)


@PLANTS.register("reference")
def _reference(ctx: PlantContext):
    from mjquad.vehicles.reference import ReferencePlant

    return ReferencePlant.from_context(ctx)
