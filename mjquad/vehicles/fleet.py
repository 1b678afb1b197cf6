"""The MuJoCo fleet: N vehicles (a :class:`~mjquad.vehicles.spec.VehicleSpec`, by default the
Hummingbird of ``assets/quadrotor``) composed with dm_control.mjcf.

Agent ``i`` is ``hummingbird.xml`` attached under the namescope ``quad_{i}`` (0 = the leader, in
its own colour) into the arena of ``scene.xml``; the free joint sits on the attachment frame
(dm_control cannot compile a free joint inside an attached body).

Layout guarantees (checked by :func:`build`, relied on by the closed loop for speed):

- ``data.qpos.reshape(N, 7)[i]`` = agent i's free joint ``[x y z qw qx qy qz]`` (world frame, m);
- ``data.qvel.reshape(N, 6)[i]`` = ``[world linear velocity (m/s), body angular velocity (rad/s)]``;
- ``actuation="site"``: ``data.ctrl.reshape(N, 4)[i]`` = ``[T (N) along body z, tau_x, tau_y,
  tau_z (N m) about body axes]``;
  ``actuation="rotors"``: ``data.ctrl.reshape(N, 4)[i]`` = agent i's four rotor thrusts [N] (the
  vehicle's ``rotor_actuators``, at its rotor sites); with a motor lag (``motor_tau > 0``)
  ``data.act.reshape(N, 4)[i]`` = the actual rotor thrusts;
  ``actuation="xfrc"``: no actuators (``nu == 0``); write the same wrench with
  :func:`apply_body_wrench` into ``data.xfrc_applied``. Site-transmission actuators make MuJoCo
  build a dense site Jacobian per actuator, which grows as N^2; ``xfrc_applied`` stays linear in N.

Contacts (bits of contype / conaffinity): the floor is contype 1, conaffinity 2; vehicle collision
geoms are contype 2, conaffinity 0, so they touch the floor but not each other. With
``vehicle_contacts=True`` the vehicles' conaffinity becomes 2 and they collide with each other too.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import xml.etree.ElementTree as ET

# No environment set here (an import has no side effects): the entry points (the CLI, mjquad.run,
# the renderer) choose MUJOCO_GL=egl before mujoco and dm_control are imported, when the user has not.
import mujoco
import numpy as np
from dm_control import mjcf

from mjquad.vehicles import names
from mjquad.vehicles.catalog import vehicle as _vehicle_spec
from mjquad.vehicles.spec import VehicleSpec, check_hover
from mjquad.core.rotation import euler_to_quat
from mjquad.core.errors import ConfigError

INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")
ACTUATIONS = ("site", "xfrc", "rotors")
# The lag's dyntype per integrator: under RK4, MuJoCo's "filterexact" is not exact (it applies the
# exact one-step update inside each Runge-Kutta stage: a step of tau = 12.5 steps reaches 60.2 %
# instead of 61.7 % after 12 steps), while "filter" (act' = (ctrl - act)/tau) is integrated by RK4
# with the state, to 1e-7 per step; under Euler and the implicit integrators "filterexact" is exact.
LAG_DYNTYPE = {"RK4": "filter", "Euler": "filterexact", "implicit": "filterexact", "implicitfast": "filterexact"}
LEADER_RGBA = (0.95, 0.55, 0.10, 1.0)  # orange hull: agent 0
FOLLOWER_RGBA = (0.20, 0.22, 0.25, 1.0)  # the asset's own hull colour
_VEHICLE_CONTYPE, _VEHICLE_CONAFFINITY_ON = 2, 2  # see the module docstring


def _matrix(name: str, value, n_cols: int) -> tuple[tuple[float, ...], ...]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} = {value!r}: expected an (N, {n_cols}) array of finite numbers") from None
    if arr.ndim != 2 or arr.shape[1] != n_cols or arr.shape[0] < 1:
        raise ConfigError(f"{name} has shape {arr.shape}: expected (N, {n_cols}) with N >= 1")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} contains a non-finite value: expected finite numbers")
    return tuple(tuple(float(x) for x in row) for row in arr)


@dataclasses.dataclass(frozen=True)
class FleetSpec:
    """What fleet to build.

    Attributes:
        positions: (N, 3) initial positions [m] in the thesis frame (origin = thesis origin; the
            floor is at z = -2 m). Row 0 is the leader.
        euler: (N, 3) initial roll, pitch, yaw (phi, theta, psi) [rad], ZYX:
            R = Rz(psi) Ry(theta) Rx(phi). ``None``: level, yaw 0.
        actuator_limits: clamp ctrl to the rotor-limit box of hummingbird.xml when True; the
            thesis presets run unlimited (False).
        vehicle_contacts: vehicles collide with each other (the thesis ignores collisions: False).
        gravity: |g| [m/s^2] (thesis 9.8).
        timestep: physics step [s].
        integrator: one of ``INTEGRATORS``.
        actuation: ``"site"`` (four body-wrench site motors per agent), ``"xfrc"`` (no actuators;
            the loop writes ``data.xfrc_applied`` with :func:`apply_body_wrench`) or ``"rotors"``
            (one actuator per rotor at its rotor site; ``actuator_limits`` is then the box
            ``[0, f_max]`` of each rotor).
        motor_tau: rotors: first-order motor lag (spin-up) time constant [s]; 0 = instant.
        motor_tau_down: rotors: spin-down time constant [s]; None = motor_tau. (The plant switches
            each rotor's constant by the sign of command minus actual thrust every control tick.)
        rotor_max_thrust: rotors: the rotor limit f_max [N]; None = the vehicle's (its MJCF).
        vehicle: a :class:`~mjquad.vehicles.spec.VehicleSpec` or the name of a registered one
            (``VEHICLES``); stored resolved.
    """

    positions: tuple
    euler: tuple | None = None
    actuator_limits: bool = False
    vehicle_contacts: bool = False
    gravity: float = 9.8
    timestep: float = 0.001
    integrator: str = "RK4"
    actuation: str = "site"
    vehicle: VehicleSpec | str = "hummingbird"
    motor_tau: float = 0.0
    motor_tau_down: float | None = None
    rotor_max_thrust: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "vehicle", _vehicle_spec(self.vehicle))
        pos = _matrix("positions", self.positions, 3)
        eul = ((0.0, 0.0, 0.0),) * len(pos) if self.euler is None else _matrix("euler", self.euler, 3)
        if len(eul) != len(pos):
            raise ConfigError(f"euler has {len(eul)} rows but positions has {len(pos)}: expected one row per agent")
        for field in ("gravity", "timestep"):
            x = getattr(self, field)
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
                raise ConfigError(f"{field} = {x!r}: expected a finite number > 0")
        if self.integrator not in INTEGRATORS:
            raise ConfigError(f"integrator = {self.integrator!r}: expected one of {', '.join(INTEGRATORS)}")
        if self.actuation not in ACTUATIONS:
            raise ConfigError(f"actuation = {self.actuation!r}: expected one of {', '.join(ACTUATIONS)}")
        self._check_rotors()
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "euler", eul)
        object.__setattr__(self, "gravity", float(self.gravity))
        object.__setattr__(self, "timestep", float(self.timestep))

    def _check_rotors(self) -> None:
        """The rotor options: non-negative lags, a rotor limit that can hold the vehicle up."""
        for key in ("motor_tau", "motor_tau_down", "rotor_max_thrust"):
            x = getattr(self, key)
            if x is None:
                continue
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0:
                raise ConfigError(f"fleet.{key} = {x!r}: expected a finite number >= 0 [s]"
                                  if key != "rotor_max_thrust" else f"fleet.{key} = {x!r}: expected a finite number > 0 [N]")
        rotor_only = {"motor_tau": self.motor_tau > 0, "motor_tau_down": self.motor_tau_down is not None,
                      "rotor_max_thrust": self.rotor_max_thrust is not None}
        for key, used in rotor_only.items():
            if used and self.actuation != "rotors":
                raise ConfigError(f"fleet.{key} = {getattr(self, key)!r}: needs fleet.actuation = 'rotors' "
                                  f"(this fleet has {self.actuation!r} actuation)")
        if self.motor_tau_down is not None and (self.motor_tau_down > 0) != (self.motor_tau > 0):
            raise ConfigError(f"fleet.motor_tau_down = {self.motor_tau_down!r}: expected > 0 exactly when "
                              f"fleet.motor_tau > 0 (it is {self.motor_tau!r}); a lag has both constants or neither")
        for key in ("motor_tau", "motor_tau_down"):  # RK4 on act' = (ctrl - act)/tau needs tau >= the step
            x = getattr(self, key)
            if self.integrator == "RK4" and x is not None and 0 < x < self.timestep:
                raise ConfigError(f"fleet.{key} = {x!r} s: shorter than the physics step {self.timestep:g} s, which RK4 "
                                  "cannot integrate accurately; expected 0 (instant) or >= the step (raise physics_rate)")
        if self.actuation == "rotors":
            check_hover(self.vehicle, self.gravity, self.rotor_max_thrust)

    @property
    def n_agents(self) -> int:
        return len(self.positions)

    @property
    def f_max(self) -> np.ndarray:
        """``(4,)`` the rotor limits [N]: ``rotor_max_thrust``, else the vehicle's."""
        r = self.vehicle.rotors
        return r.f_max.copy() if self.rotor_max_thrust is None else np.full(len(r.names), float(self.rotor_max_thrust))

    @property
    def lagged(self) -> bool:
        return self.actuation == "rotors" and self.motor_tau > 0


def quat_from_euler_zyx(euler: np.ndarray) -> np.ndarray:
    """(..., 3) roll, pitch, yaw [rad] -> (..., 4) unit quaternion (w, x, y, z) of Rz Ry Rx."""
    return euler_to_quat(euler)


def initial_qpos(spec: FleetSpec) -> np.ndarray:
    """(N, 7) free-joint qpos: position [m] and quaternion (w, x, y, z) from the ZYX Euler angles."""
    return np.concatenate([np.asarray(spec.positions), quat_from_euler_zyx(np.asarray(spec.euler))], axis=1)


def default_layout(n_agents: int) -> tuple[np.ndarray, np.ndarray]:
    """Thesis initial conditions: Table 5.1 for N = 4, else (5.6).

    (5.6): leader at the origin, followers on a circle of radius 10 m at z = 10 m (a sphere of
    radius 10 sqrt 2 at 45 degrees), azimuth 360 i / (N - 1) degrees, level, yaw 0.
    Returns (positions (N, 3) [m], euler (N, 3) [rad]).
    """
    if isinstance(n_agents, bool) or not isinstance(n_agents, (int, np.integer)) or n_agents < 1:
        raise ConfigError(f"agents = {n_agents!r}: expected an integer >= 1")
    if n_agents == 4:  # Table 5.1: X, Y, Z (m), yaw 0/60/90/120 deg, pitch and roll 0
        pos = np.array([[0, 0, 0], [10, 0, 10], [0, 10, 10], [0, -10, 10]], dtype=float)
        eul = np.zeros((4, 3))
        eul[:, 2] = np.radians([0, 60, 90, 120])
        return pos, eul
    pos = np.zeros((n_agents, 3))
    if n_agents > 1:
        az = np.radians(360.0 / (n_agents - 1) * np.arange(1, n_agents))
        rho, polar = 10.0 * math.sqrt(2.0), math.radians(45.0)
        pos[1:] = np.stack([rho * math.sin(polar) * np.cos(az), rho * math.sin(polar) * np.sin(az),
                            np.full(n_agents - 1, rho * math.cos(polar))], axis=1)
    return pos, np.zeros((n_agents, 3))


def _arena(spec: FleetSpec) -> mjcf.RootElement:
    """scene.xml without its standalone vehicle (the <model> asset, its body, its keyframes)."""
    root = ET.parse(spec.vehicle.scene_xml).getroot()
    for parent, tag, name in (("asset", "model", spec.vehicle.standalone_model),
                              ("worldbody", "body", names.STANDALONE_BODY)):
        container = root.find(parent)
        for el in container.findall(tag):
            if el.get("name") == name:
                container.remove(el)
    for key in root.findall("keyframe"):
        root.remove(key)
    arena = mjcf.from_xml_string(ET.tostring(root, encoding="unicode"), model_dir=str(spec.vehicle.asset_dir))
    arena.model = "mjquad_fleet"
    # Follows the mass-weighted centre of the whole fleet (trackcom on the world body).
    arena.worldbody.add("camera", name=names.FLEET_TRACK_CAMERA, pos="-12 -12 10",
                        xyaxes="1 -1 0 0.4 0.4 0.82", mode="trackcom")
    return arena


def _set_option(root: mjcf.RootElement, spec: FleetSpec) -> None:
    root.option.timestep = spec.timestep
    root.option.integrator = spec.integrator
    root.option.gravity = (0.0, 0.0, -spec.gravity)


def _vehicle(spec: FleetSpec, i: int) -> mjcf.RootElement:
    quad = mjcf.from_path(str(spec.vehicle.vehicle_xml))
    quad.model = names.agent(i)
    # An attached model's <option> overrides the arena's in dm_control: make them agree.
    _set_option(quad, spec)
    for key in quad.find_all("key"):  # the fleet gets its own hover key (with qpos)
        key.remove()
    for sensor in list(quad.sensor.all_children()):  # not used by the loop; they cost per step
        sensor.remove()
    keep = {"xfrc": (), "site": spec.vehicle.actuators, "rotors": spec.vehicle.rotor_actuators}[spec.actuation]
    for act in list(quad.actuator.all_children()):  # one actuator set (or none) per fleet
        if act.name not in keep:
            act.remove()
        else:
            act.ctrllimited = bool(spec.actuator_limits)
    if spec.actuation == "rotors":
        _rotor_actuators(spec, quad)
    if spec.vehicle_contacts:
        quad.find("default", spec.vehicle.collision_class).geom.conaffinity = _VEHICLE_CONAFFINITY_ON
    if i == 0:
        quad.find("material", spec.vehicle.hull_material).rgba = LEADER_RGBA
    return quad


def _rotor_actuators(spec: FleetSpec, quad: mjcf.RootElement) -> None:
    """Rotor limits and motor lag of one vehicle's rotor actuators (the spin-up constant; the
    plant switches to the spin-down one per tick)."""
    for act, f_max in zip((quad.find("actuator", a) for a in spec.vehicle.rotor_actuators), spec.f_max):
        act.ctrlrange = (0.0, float(f_max) / float(act.gear[2]) if act.gear is not None else float(f_max))
        if spec.lagged:
            act.dyntype, act.dynprm = LAG_DYNTYPE[spec.integrator], (spec.motor_tau,)
        else:
            act.dyntype, act.dynprm = "none", None


def hover_rotor_thrusts(spec: FleetSpec) -> np.ndarray:
    """``(4,)`` the rotor thrusts [N] that hold the vehicle: A^-1 [m g, 0, 0, 0]."""
    return np.linalg.solve(spec.vehicle.rotors.allocation(), [spec.vehicle.mass * spec.gravity, 0.0, 0.0, 0.0])


def build_mjcf(spec: FleetSpec) -> mjcf.RootElement:
    """The fleet as a dm_control.mjcf model: the scene arena and N attached vehicles, with a
    ``hover`` keyframe (initial poses, ctrl = m g per agent in site mode, the hover rotor thrusts
    in rotor mode)."""
    arena = _arena(spec)
    _set_option(arena, spec)
    qpos0 = initial_qpos(spec)
    for i in range(spec.n_agents):
        frame = arena.attach(_vehicle(spec, i))
        frame.pos = qpos0[i, :3]
        frame.quat = qpos0[i, 3:]
        frame.add("freejoint")
    ctrl = act = None
    if spec.actuation == "site":
        mass = spec.vehicle.mass
        ctrl = np.tile([mass * spec.gravity, 0.0, 0.0, 0.0], spec.n_agents)
    elif spec.actuation == "rotors":  # hovering rotors, spun up already when they lag
        ctrl = np.tile(hover_rotor_thrusts(spec), spec.n_agents)
        act = ctrl if spec.lagged else None
    arena.keyframe.add("key", name=names.HOVER_KEY, qpos=qpos0.ravel(), ctrl=ctrl, act=act)
    # how many contacts there are, in sensordata, where compiled code can read it (no measured
    # cost per step: 27.1 us with and without it, 4 vehicles, RK4)
    arena.sensor.add("contact", name=names.CONTACT_SENSOR, data="found")
    return arena


def write_xml(spec: FleetSpec, path: str | os.PathLike, inertials=None) -> None:
    """Write the fleet as one self-contained MJCF file that plain ``mujoco`` compiles.

    The asset uses only builtin textures, so no asset file has to travel with it. ``inertials``:
    ``(mass (N,), inertia (N, 3), com (N, 3))`` written into each vehicle body's explicit inertial
    (a plant that differs from the nominal vehicle, ``[mismatch]``); None keeps the asset's.
    """
    root = build_mjcf(spec)
    if inertials is not None:
        mass, inertia, com = (np.asarray(a, dtype=float) for a in inertials)
        for i in range(spec.n_agents):
            el = root.find("body", names.scoped(i, spec.vehicle.body)).inertial
            el.mass, el.diaginertia, el.pos = mass[i], inertia[i], com[i]
    if root.get_assets():  # pragma: no cover - guards a future asset with files
        raise ConfigError("the fleet references asset files; write it with mjcf.export_with_assets")
    with open(path, "w", encoding="utf-8") as f:
        f.write(root.to_xml_string())


@dataclasses.dataclass(frozen=True)
class Fleet:
    """A compiled fleet and the indices the closed loop needs (arrays are read-only).

    Attributes:
        model: the compiled MjModel (layout: module docstring).
        spec: what it was built from.
        n_agents: N.
        mass: (N,) vehicle mass [kg] (the subtree of each free body).
        inertia: (N, 3) principal inertia diag(Ixx, Iyy, Izz) [kg m^2] about the centre of mass.
        body_id: (N,) id of each agent's ``quad_{i}/hummingbird`` body (mass, pose, xfrc target).
        frame_body_id: (N,) id of each agent's attachment frame ``quad_{i}/`` (the free body).
        body_rows: ``body_id`` as a strided slice (the ids are evenly spaced, checked): indexing
            ``data.xmat`` or ``data.xfrc_applied`` with it gives views, not copies.
        hover_key: id of the ``hover`` keyframe (initial poses; ctrl = m g in site mode).
        hover_ctrl: (N, 4) hover command: [T N, tau N m] = m g and zero torque (site and xfrc
            modes), or the four hover rotor thrusts [N] (rotor mode).
        actuated: True in site and rotor modes (ctrl drives the fleet), False in xfrc mode.
    """

    model: mujoco.MjModel
    spec: FleetSpec
    n_agents: int
    mass: np.ndarray
    inertia: np.ndarray
    body_id: np.ndarray
    frame_body_id: np.ndarray
    body_rows: slice
    hover_key: int
    hover_ctrl: np.ndarray
    actuated: bool

    def make_data(self) -> mujoco.MjData:
        """A fresh MjData at the hover keyframe, with ``mj_forward`` applied."""
        data = mujoco.MjData(self.model)
        mujoco.mj_resetDataKeyframe(self.model, data, self.hover_key)
        mujoco.mj_forward(self.model, data)
        return data


def _readonly(a) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def _check_layout(model: mujoco.MjModel, n: int, actuated: bool, actuators: tuple[str, ...], lagged: bool = False) -> None:
    """Fail loudly if the compiled model breaks the layout of the module docstring."""
    free = mujoco.mjtJoint.mjJNT_FREE
    ok = (model.njnt == n and model.nq == 7 * n and model.nv == 6 * n
          and all(model.jnt_type[i] == free and model.jnt_qposadr[i] == 7 * i and model.jnt_dofadr[i] == 6 * i
                  for i in range(n)))
    ok = ok and model.nu == (4 * n if actuated else 0) and model.na == (4 * n if lagged else 0)
    for i in range(n if actuated else 0):
        for k, act in enumerate(actuators):
            ok = ok and model.actuator(names.scoped(i, act)).id == 4 * i + k
    if not ok:  # pragma: no cover - a change to the asset or to dm_control would trip it
        raise RuntimeError("compiled fleet does not have the (N,7)/(N,6)/(N,4) layout fleet.py guarantees")


def build(spec: FleetSpec) -> Fleet:
    """Compile the fleet of ``spec`` and return it with its indices."""
    root = build_mjcf(spec)
    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), assets=root.get_assets())
    n, actuated = spec.n_agents, spec.actuation != "xfrc"
    acts = spec.vehicle.rotor_actuators if spec.actuation == "rotors" else spec.vehicle.actuators
    _check_layout(model, n, actuated, acts, spec.lagged)
    body_id = np.array([model.body(names.scoped(i, spec.vehicle.body)).id for i in range(n)])
    frame_id = np.array([model.body(names.frame_body(i)).id for i in range(n)])
    if not np.allclose(model.body_iquat[body_id], [1, 0, 0, 0]):  # pragma: no cover
        raise RuntimeError("vehicle inertia is not diagonal in the body frame")
    step = int(body_id[1] - body_id[0]) if n > 1 else 1
    body_rows = slice(int(body_id[0]), int(body_id[-1]) + 1, step)
    if not np.array_equal(np.arange(model.nbody)[body_rows], body_id):  # pragma: no cover
        raise RuntimeError("vehicle body ids are not evenly spaced")
    mass = model.body_subtreemass[frame_id].copy()
    hover = np.zeros((n, 4))
    hover[:, 0] = mass * spec.gravity
    if spec.actuation == "rotors":
        hover[:] = hover_rotor_thrusts(spec)
    return Fleet(
        model=model,
        spec=spec,
        n_agents=n,
        mass=_readonly(mass),
        inertia=_readonly(model.body_inertia[body_id]),
        body_id=_readonly(body_id),
        frame_body_id=_readonly(frame_id),
        body_rows=body_rows,
        hover_key=model.key(names.HOVER_KEY).id,
        hover_ctrl=_readonly(hover),
        actuated=actuated,
    )


@functools.lru_cache(maxsize=2)
def build_cached(spec: FleetSpec) -> Fleet:
    """:func:`build`, remembered for the two most recent specs (a FleetSpec is frozen and hashed by
    value): runs that differ only in delays, gains, topology or seed share one compiled model
    (MuJoCo never writes to an MjModel while stepping; each plant gets its own MjData). Why:
    dm_control composes 1024 vehicles in about 30 s, and a sweep would pay that per run."""
    return build(spec)


def apply_body_wrench(data: mujoco.MjData, fleet: Fleet, thrust: np.ndarray, torque_body: np.ndarray,
                      R: np.ndarray) -> None:
    """Write the thrust and body torques of all agents into ``data.xfrc_applied`` (xfrc mode).

    Args:
        thrust: (N,) thrust T [N] along each body's z axis.
        torque_body: (N, 3) torque tau_B [N m] in body axes.
        R: (N, 3, 3) or (N, 9) body-to-world rotation matrices, e.g. ``data.xmat[fleet.body_rows]``
            (a view; ``data.xmat[fleet.body_id]`` works too but copies).

    Writes the world-frame force ``R e3 T`` and torque ``R tau_B`` at each body's centre of mass:
    the same wrench the site motors apply for ``ctrl = [T, tau_B]``. Writes in place through a
    strided view (about 2.5 us for 4 agents, against 5.5 us with fancy indexing and einsum).
    """
    R = np.asarray(R).reshape(-1, 3, 3)
    xfrc = data.xfrc_applied[fleet.body_rows]
    np.multiply(R[:, :, 2], np.asarray(thrust, dtype=float)[:, None], out=xfrc[:, :3])
    np.matmul(R, np.asarray(torque_body, dtype=float)[:, :, None], out=xfrc[:, 3:, None])
