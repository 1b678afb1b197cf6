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

from mjquad.core.errors import ConfigError
from mjquad.vehicles import names


@dataclasses.dataclass(frozen=True)
class RotorParams:
    """A vehicle's rotors, read from its compiled MJCF (the rotor actuators and their sites).

    Attributes:
        names: rotor actuator names, in ctrl order.
        positions: ``(R, 3)`` rotor hubs [m] in the body frame, relative to the centre of mass.
        axes: ``(R, 3)`` unit thrust directions in the body frame (each rotor site's z axis).
        yaw_moment: ``(R,)`` reaction torque about the axis per newton of thrust [m]: the spin
            direction times the moment constant k_M (the sixth gear entry; + = torque along +axis).
        f_max: ``(R,)`` rotor thrust limit [N] (the actuator's ctrlrange upper end; lower end 0).
        tau_up: spin-up motor time constant [s] (the actuators' dynprm; 0 without dynamics).
        tau_down: spin-down time constant [s] (the ``motor_tau_down`` numeric; else tau_up).
    """

    names: tuple[str, ...]
    positions: np.ndarray
    axes: np.ndarray
    yaw_moment: np.ndarray
    f_max: np.ndarray
    tau_up: float
    tau_down: float

    @property
    def k_M(self) -> float:
        """Moment constant [m] (the largest |yaw_moment|; all rotors share it in both assets)."""
        return float(np.abs(self.yaw_moment).max())

    @property
    def spin(self) -> np.ndarray:
        """``(R,)`` +1 / -1: the sign of each rotor's reaction torque about its axis."""
        return np.sign(self.yaw_moment)

    def allocation(self) -> np.ndarray:
        """``(4, R)`` allocation matrix A: ``[T, tau_x, tau_y, tau_z] = A f`` (T along body z).

        Rotor i pushes ``f_i a_i`` at ``p_i``: body-z force ``f_i a_i.z`` and torque
        ``f_i (p_i x a_i + c_i a_i)`` (thrust lever arm plus reaction torque)."""
        torque = np.cross(self.positions, self.axes) + self.yaw_moment[:, None] * self.axes
        return np.vstack([self.axes[:, 2], torque.T])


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
        rotor_actuators: the rotor actuators (``fleet.actuation = "rotors"``), in ctrl order;
            each acts at a site of its own (:attr:`rotors` reads them).
        standalone_model: the ``<model>`` asset of ``scene_xml`` that the fleet drops.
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
    rotor_actuators: tuple[str, ...] = names.ROTOR_ACTUATORS
    standalone_model: str = names.STANDALONE_MODEL_ASSET

    @property
    def rotors(self) -> RotorParams:
        """The rotor data, from the compiled MJCF (cached)."""
        return _rotors(self.vehicle_xml, self.body, self.rotor_actuators)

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


def check_hover(vehicle: VehicleSpec, gravity: float, rotor_max_thrust: float | None) -> None:
    """ConfigError when the rotors at their limit cannot lift the vehicle (sum of f_max < m g)."""
    r = vehicle.rotors
    f_max = r.f_max if rotor_max_thrust is None else np.full(len(r.names), float(rotor_max_thrust))
    weight = vehicle.mass * gravity
    lift = float(f_max @ r.axes[:, 2])
    if lift < weight:
        key = "fleet.rotor_max_thrust" if rotor_max_thrust is not None else "fleet.vehicle"
        value = rotor_max_thrust if rotor_max_thrust is not None else vehicle.name
        raise ConfigError(f"{key} = {value!r}: the rotors give at most {lift:.6g} N, below the hover thrust "
                          f"m g = {weight:.6g} N; expected a rotor limit >= {weight / len(r.names):.6g} N")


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


@functools.lru_cache(maxsize=None)
def _rotors(xml: Path, body: str, actuators: tuple[str, ...]) -> RotorParams:
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(xml))
    b = model.body(body).id
    acts = [model.actuator(a) for a in actuators]
    sites = [int(a.trnid[0]) for a in acts]
    if any(a.trntype[0] != mujoco.mjtTrn.mjTRN_SITE for a in acts) or any(model.site_bodyid[s] != b for s in sites):
        raise RuntimeError(f"{xml.name}: rotor actuators must act on sites of body {body!r}")  # pragma: no cover
    axes = np.empty((len(sites), 3))
    for k, s in enumerate(sites):
        mat = np.empty(9)
        mujoco.mju_quat2Mat(mat, model.site_quat[s])
        axes[k] = mat.reshape(3, 3)[:, 2]
    gear = np.array([a.gear for a in acts])
    ratio = gear[:, 5] / gear[:, 2]  # reaction torque per unit thrust along the axis [m]
    dyn = np.array([a.dynprm[0] if a.dyntype[0] != mujoco.mjtDyn.mjDYN_NONE else 0.0 for a in acts])
    tau_up = float(dyn.max())
    try:
        tau_down = float(model.numeric(names.MOTOR_TAU_DOWN).data[0])
    except KeyError:
        tau_down = tau_up
    out = RotorParams(
        names=tuple(actuators), positions=model.site_pos[sites] - model.body_ipos[b], axes=axes,
        yaw_moment=ratio, f_max=np.array([a.ctrlrange[1] * gear[k, 2] for k, a in enumerate(acts)]),
        tau_up=tau_up, tau_down=tau_down,
    )
    for arr in (out.positions, out.axes, out.yaw_moment, out.f_max):
        arr.setflags(write=False)
    return out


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

CRAZYFLIE2 = VehicleSpec(
    name="crazyflie2",
    vehicle_xml=names.CRAZYFLIE_XML,
    scene_xml=names.CRAZYFLIE_SCENE_XML,
    asset_dir=names.CRAZYFLIE_DIR,
    body=names.CRAZYFLIE_BODY,
    site=names.IMU_SITE,
    rotor_actuators=names.CRAZYFLIE_ROTOR_ACTUATORS,
    standalone_model=names.CRAZYFLIE_MODEL_ASSET,
)
