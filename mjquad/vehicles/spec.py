"""Vehicle specs: which MJCF a vehicle is, the names the code uses inside it, and the physical
figures the rest of mjquad takes from it (read from the compiled model, never restated).

A spec is registered by name in :data:`mjquad.vehicles.registry.VEHICLES` (``fleet.vehicle`` in a
scenario). Mass, inertia and rotor-tip radius compile the vehicle's MJCF on first use (cached), so
naming a vehicle costs nothing until a run needs it.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np

from mjquad.vehicles import names


@dataclasses.dataclass(frozen=True)
class VehicleSpec:
    """One vehicle model.

    Attributes:
        name: registry name.
        vehicle_xml: the vehicle's MJCF (one rigid body, no joint; the fleet adds the free joint).
        scene_xml: the arena (``scene.xml``) that holds a standalone copy of the vehicle.
        asset_dir: folder the MJCF files resolve their assets from.
        body: the body carrying the explicit inertial (mass [kg], diagonal inertia [kg m^2]).
        site: the site at the centre of mass the actuators act on.
        actuators: actuator names in ctrl order: ``[T (N) along body z, tau_x, tau_y, tau_z (N m)]``.
        hull_material: material recoloured for the leader.
        collision_class: default class of the collision geoms (contacts are set through it).
        visual_group: geom group of the visual geoms (the rotor-tip radius is measured over them).
    """

    name: str
    vehicle_xml: Path
    scene_xml: Path
    asset_dir: Path
    body: str
    site: str
    actuators: tuple[str, ...] = names.ACTUATORS
    hull_material: str = names.HULL_MATERIAL
    collision_class: str = names.COLLISION_CLASS
    visual_group: int = 2

    @property
    def mass(self) -> float:
        """Mass [kg] of the vehicle body's subtree, as compiled."""
        return self._figures()[0]

    @property
    def inertia(self) -> np.ndarray:
        """``(3,)`` principal inertia [kg m^2] about the centre of mass, as compiled (read-only)."""
        return self._figures()[1]

    @property
    def radius(self) -> float:
        """Rotor-tip radius [m]: the largest horizontal reach of a visual geom from the body origin."""
        return self._figures()[2]

    @property
    def actuator_ranges(self) -> np.ndarray:
        """``(4, 2)`` ctrl ranges of :attr:`actuators` [N, N m] (the rotor-limit box)."""
        ranges = self._figures()[3]
        return np.array([ranges[a] for a in self.actuators])

    def _figures(self):
        return _compiled(self.vehicle_xml, self.body, self.visual_group)


@functools.lru_cache(maxsize=None)
def _compiled(xml: Path, body: str, visual_group: int = 2):
    import mujoco  # only when a figure is first asked for

    model = mujoco.MjModel.from_xml_path(str(xml))
    b = model.body(body)
    if not np.allclose(model.body_iquat[b.id], [1, 0, 0, 0]):  # pragma: no cover
        raise RuntimeError(f"{xml.name}: the inertia of body {body!r} is not diagonal in the body frame")
    inertia = model.body_inertia[b.id].copy()
    inertia.setflags(write=False)
    vis = model.geom_group == visual_group
    reach = np.hypot(model.geom_pos[vis, 0], model.geom_pos[vis, 1]) + _horizontal_extent(model, vis)
    ranges = {model.actuator(i).name: tuple(model.actuator_ctrlrange[i]) for i in range(model.nu)}
    return float(b.subtreemass[0]), inertia, float(reach.max()), ranges


def _horizontal_extent(model, mask: np.ndarray) -> np.ndarray:
    """Horizontal half-size [m] of each selected geom: the radius of a cylinder/sphere/capsule/
    ellipsoid, the half-diagonal of a box, else the bounding-sphere radius."""
    import mujoco

    size, kind = model.geom_size[mask], model.geom_type[mask]
    out = model.geom_rbound[mask].copy()
    gt = mujoco.mjtGeom
    round_ = np.isin(kind, [gt.mjGEOM_CYLINDER, gt.mjGEOM_SPHERE, gt.mjGEOM_CAPSULE])
    out[round_] = size[round_, 0]
    ell = kind == gt.mjGEOM_ELLIPSOID
    out[ell] = np.maximum(size[ell, 0], size[ell, 1])
    box = kind == gt.mjGEOM_BOX
    out[box] = np.hypot(size[box, 0], size[box, 1])
    return out


HUMMINGBIRD = VehicleSpec(
    name="hummingbird",
    vehicle_xml=names.VEHICLE_XML,
    scene_xml=names.SCENE_XML,
    asset_dir=names.ASSET_DIR,
    body=names.VEHICLE_BODY,
    site=names.IMU_SITE,
)
