"""Aerodynamic forces on each vehicle, in numpy, for the closed loop to add as an external wrench.

Every term reads the airspeed ``v_air = v - wind`` (world frame; body axes ``v_b = R^T v_air``):

- **rotor drag** (the H-force; RotorS ``rotor_drag_coefficient``, RotorPy ``k_d``): each rotor
  ``i`` spinning at ``w_i = sqrt(f_i / k_T)`` feels ``-c_rd w_i v_perp`` with ``v_perp`` the
  in-rotor-plane part of ``v_b`` (the vehicle's airspeed at its centre of mass: the ``w x r``
  part of each hub's airspeed is neglected), acting at the hub, so it also gives a torque
  ``sum_i r_i x F_i``.
- **body drag** (RotorPy's parasitic drag): ``F_b = -|v_b| diag(c_D) v_b`` at the centre of mass.
  With ``c_Dx = c_Dy = c_Dz`` it is ``-c_D |v_air| v_air`` in any attitude.
- **ground effect** (Cheeseman and Bennett 1955, the in-ground-effect thrust of a rotor at height
  ``h`` above the floor): rotor ``i``'s thrust grows by ``f_i ((1 - (R / 4 h_i)^2)^-1 - 1)``,
  along the body z axis at its hub. ``h`` is held at ``R / 2`` and above (the model's
  singularity at ``h = R / 4``; measured gains level off near ``h = R / 2``).
- **downwash** (gym-pybullet-drones ``BaseAviary._downwash``, the fit of SiQi Zhou, Dynamic
  Systems Lab): a vehicle ``dz > 0`` below another, ``dxy`` away horizontally, is pushed down
  (world -z) by ``c1 (R / 4 dz)^2 exp(-(dxy / beta)^2 / 2)``, ``beta = c2 dz + c3``, up to 10 m
  apart horizontally. Below ``dz_min`` (where ``beta = 1 cm``; the fit's jet width is negative
  under ``-c3 / c2``) ``dz`` is held at ``dz_min``, and the force never exceeds the upper vehicle's
  weight (the momentum its wake carries). The fit applies the force in the lower vehicle's link
  frame; here it is world -z (the same for a level vehicle). All pairs are compared (``N^2``
  per tick): it is meant for the small fleets where stacking happens.

Forces are world-frame, at each vehicle's frame origin (the nominal centre of mass, about which
the rotor hubs are given), with torques in world (:meth:`Aerodynamics.wrench`) or body axes
(:meth:`Aerodynamics.joint_wrench`, what the loop hands the free joints). The drags follow every
control tick; the position-dependent factors (ground-effect gains, downwash) are re-evaluated
every :data:`HOLD` = 10 ms and held (positions move millimetres in that time; it halves the cost
of the four terms). The floor is at ``z = -2 m`` in the thesis frame (``scene.xml``'s ``floor``
geom; tested).
"""

from __future__ import annotations

import dataclasses

import numpy as np

FLOOR_Z = -2.0  # m: scene.xml's floor plane in the thesis frame (tests/test_aero.py checks the asset)
DOWNWASH_RANGE = 10.0  # m: pairs farther apart horizontally are ignored (the fit's cut-off)
HOLD = 0.01  # s: the loop re-evaluates the position-dependent factors this often (see Aerodynamics)


@dataclasses.dataclass(frozen=True)
class AeroParams:
    """A vehicle's aerodynamic constants (sources in the asset's README).

    Attributes:
        thrust_constant: k_T [N/(rad/s)^2]: rotor speed ``w = sqrt(f / k_T)``.
        rotor_drag: c_rd [kg/rad] (N per rad/s per m/s).
        body_drag: c_D per body axis [N/(m/s)^2].
        rotor_radius: R [m].
        rotor_positions: ``(4, 3)`` rotor hubs in the body frame [m].
        downwash: (c1 [N], c2 [-], c3 [m]) of the downwash fit.
    """

    thrust_constant: float
    rotor_drag: float
    body_drag: tuple[float, float, float]
    rotor_radius: float
    rotor_positions: tuple
    downwash: tuple[float, float, float]


def _h_force_maps(r: np.ndarray, c: float) -> np.ndarray:
    """``(4, 18)``: per rotor, the (6, 3) map from body airspeed to [force; torque] of its H-force
    per rad/s of rotor speed: ``[-c P; -c [r_i]x P]``, ``P = diag(1, 1, 0)``."""
    P = np.diag([1.0, 1.0, 0.0])
    out = np.empty((len(r), 6, 3))
    for i, ri in enumerate(r):  # four rotors, once at construction
        skew = np.array([[0.0, -ri[2], ri[1]], [ri[2], 0.0, -ri[0]], [-ri[1], ri[0], 0.0]])
        out[i, 0:3], out[i, 3:6] = -c * P, -c * skew @ P
    return out.reshape(len(r), 18)


def _plus(arm: float, height: float) -> tuple:
    return ((arm, 0.0, height), (0.0, arm, height), (-arm, 0.0, height), (0.0, -arm, height))


def _cross(arm: float, height: float) -> tuple:
    a = arm / np.sqrt(2.0)
    return ((a, -a, height), (-a, -a, height), (-a, a, height), (a, a, height))


# gym-pybullet-drones' cf2x.urdf: DW_COEFF_1, DW_COEFF_2, DW_COEFF_3, PROP_RADIUS; m = 0.027 kg.
_CF_DOWNWASH = (2267.18, 0.16, -0.11)
_CF_RADIUS, _CF_MASS = 2.31348e-2, 0.027
_HB_RADIUS, _HB_MASS = 0.1, 0.716

# By vehicle name (fleet.vehicle). The Hummingbird's downwash is the Crazyflie fit scaled to its
# size: c1 by the weight ratio (the wake's momentum flux is the upper vehicle's thrust), c3 by the
# rotor-radius ratio (the jet's width scales with the rotor); no published fit exists for it.
PARAMS = {
    "hummingbird": AeroParams(
        thrust_constant=8.54858e-6, rotor_drag=8.06e-5, body_drag=(0.5e-2, 0.5e-2, 1e-2), rotor_radius=_HB_RADIUS,
        rotor_positions=_plus(0.17, 0.01),
        downwash=(_CF_DOWNWASH[0] * _HB_MASS / _CF_MASS, _CF_DOWNWASH[1], _CF_DOWNWASH[2] * _HB_RADIUS / _CF_RADIUS),
    ),
    "crazyflie2": AeroParams(
        # cf2x.urdf: kf = 3.16e-10 N/rpm^2 = 3.16e-10 (60 / 2 pi)^2 N/(rad/s)^2; drag_coeff_xy = 9.1785e-7
        # (Foerster 2015's K_aero, per rad/s of the summed rotor speeds); no published body drag.
        thrust_constant=3.16e-10 * (60.0 / (2.0 * np.pi)) ** 2, rotor_drag=9.1785e-7, body_drag=(0.0, 0.0, 0.0),
        rotor_radius=_CF_RADIUS, rotor_positions=_cross(0.046, 0.01), downwash=_CF_DOWNWASH,
    ),
}


def params_for(vehicle: str, cfg, rotor_positions=None) -> AeroParams:
    """The vehicle's :class:`AeroParams` with the ``[aero]`` table's overrides applied;
    ``rotor_positions`` ``(4, 3)`` [m] (the compiled asset's, :attr:`VehicleSpec.rotors`) replace the table's."""
    from mjquad.core.errors import ConfigError

    if vehicle not in PARAMS:
        raise ConfigError(f"aero: no aerodynamic constants for vehicle {vehicle!r}; known: {', '.join(PARAMS)}")
    p = PARAMS[vehicle]
    changes = {}
    if rotor_positions is not None:
        changes["rotor_positions"] = tuple(map(tuple, np.asarray(rotor_positions, dtype=float)))
    if cfg.rotor_drag_coefficient is not None:
        changes["rotor_drag"] = float(cfg.rotor_drag_coefficient)
    if cfg.body_drag_coefficients is not None:
        changes["body_drag"] = tuple(map(float, cfg.body_drag_coefficients))
    if cfg.downwash_coefficients is not None:
        changes["downwash"] = tuple(map(float, cfg.downwash_coefficients))
    return dataclasses.replace(p, **changes)


class Aerodynamics:
    """The enabled terms of an ``[aero]`` table for N vehicles of mass ``mass`` [kg] each.

    :meth:`wrench` returns views of two preallocated ``(N, 3)`` arrays (force [N], torque [N m],
    world frame), overwritten by the next call. The position-dependent factors (each rotor's
    ground-effect gain, the downwash force) are re-evaluated when ``refresh`` is true (the loop:
    every :data:`HOLD` seconds) and held in between; the drags follow every call.
    """

    def __init__(self, cfg, params: AeroParams, n_agents: int, mass: np.ndarray | float, gravity: float,
                 floor_z: float = FLOOR_Z):
        self.cfg, self.p, self.n = cfg, params, n_agents
        self._body, self._rotor = bool(cfg.body_drag), bool(cfg.rotor_drag)
        self._ground, self._down = bool(cfg.ground_effect), bool(cfg.downwash)
        self._r = np.asarray(params.rotor_positions, dtype=float)  # (4, 3)
        self._neg_cd = -np.asarray(params.body_drag, dtype=float)
        self._floor = floor_z
        self._weight = np.broadcast_to(np.asarray(mass, dtype=float) * gravity, (n_agents,)).copy()
        c1, c2, c3 = params.downwash
        self._dz_min = max((0.01 - c3) / c2, 1e-3)  # m: beta = 1 cm there
        self._c1r2 = c1 * (params.rotor_radius / 4.0) ** 2
        self._torques = self._rotor or self._ground
        self._rz = np.stack([self._r[:, 1], -self._r[:, 0], np.ones(4)], axis=1)  # (4, 3)
        self._Ms = _h_force_maps(self._r, params.rotor_drag)  # (4, 18): rotor i's (6, 3) map per rad/s
        self._inv_kT = 1.0 / params.thrust_constant
        self._gain = np.zeros((n_agents, 4))  # held ground-effect gains
        self._dw = np.zeros(n_agents)  # held downwash forces [N]
        self._k = np.zeros((n_agents, 3))  # minus the per-axis body-drag coefficient [N/(m/s)]
        self._fb = np.zeros((n_agents, 3))  # body-frame force
        self._tb = np.zeros((n_agents, 3))  # body-frame torque (zero with body drag alone)
        self._force = np.zeros((n_agents, 3))
        self._torque = np.zeros((n_agents, 3))

    def constants(self) -> dict:
        """The model's terms and constants as plain numbers and arrays (a compiled tick's copy):
        the enabled terms, 1 / k_T, the floor, R, c1 (R / 4)^2, c2, c3, dz_min, minus the body
        drag per axis, the (4, 18) H-force maps, the hubs (4, 3), their ground-effect moment arms
        (4, 3) and each vehicle's weight (N,)."""
        _, c2, c3 = self.p.downwash
        return {"body": self._body, "rotor": self._rotor, "ground": self._ground, "down": self._down,
                "inv_kT": self._inv_kT, "floor": self._floor, "radius": self.p.rotor_radius, "c1r2": self._c1r2,
                "c2": c2, "c3": c3, "dz_min": self._dz_min, "neg_cd": self._neg_cd.copy(), "Ms": self._Ms.copy(),
                "hubs": self._r.copy(), "rz": self._rz.copy(), "weight": self._weight.copy()}

    def wrench(self, pos: np.ndarray, vel: np.ndarray, R: np.ndarray, thrusts: np.ndarray,
               wind: np.ndarray | None, refresh: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """World force and torque ``(N, 3)`` from positions, world velocities [m/s], body-to-world
        rotations ``(N, 3, 3)``, rotor thrusts ``(N, 4)`` [N] and the wind at each vehicle ``(N, 3)``."""
        force, tb = self.joint_wrench(pos, vel, R, thrusts, wind, refresh)
        np.matmul(R, tb[:, :, None], out=self._torque[:, :, None])
        return force, self._torque

    def joint_wrench(self, pos: np.ndarray, vel: np.ndarray, R: np.ndarray, thrusts: np.ndarray,
                     wind: np.ndarray | None, refresh: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`wrench`, with the torque in body axes (what a free joint's rotational dofs take)."""
        v_air = vel if wind is None else vel - wind
        v_b = np.matmul(v_air[:, None, :], R)[:, 0, :]  # R^T v per vehicle
        fb, tb = self._fb, self._tb
        if self._body:  # -|v_b| c_D (per axis) v_b
            np.multiply(np.sqrt(np.add.reduce(v_b * v_b, axis=1))[:, None], self._neg_cd, out=self._k)
            np.multiply(self._k, v_b, out=fb)
        else:
            fb.fill(0.0)
        if self._rotor:
            self._rotor_drag(v_b, thrusts)
        elif self._torques:
            tb.fill(0.0)
        if self._ground:
            self._ground_effect(pos, R, thrusts, refresh)
        np.matmul(R, fb[:, :, None], out=self._force[:, :, None])
        if self._down:
            if refresh:
                self._dw[:] = self.downwash(pos)
            self._force[:, 2] += self._dw
        return self._force, tb

    def _rotor_drag(self, v_b: np.ndarray, thrusts: np.ndarray) -> None:
        """Rotor i's H-force -c w_i P v_b (P drops the body z part) at its hub r_i, summed: force and
        torque are linear in v_b, with the (6, 3) map sum_i w_i [-c P; -c [r_i]x P]."""
        w = np.sqrt(np.maximum(thrusts, 0.0) * self._inv_kT)  # (N, 4) rad/s
        ft = np.matmul((w @ self._Ms).reshape(-1, 6, 3), v_b[:, :, None])  # (N, 6, 1)
        self._fb += ft[:, 0:3, 0]
        self._tb[:] = ft[:, 3:6, 0]

    def ground_gain(self, pos: np.ndarray, R: np.ndarray) -> np.ndarray:
        """``(N, 4)`` relative thrust gain ``(1 - (R / 4 h_i)^2)^-1 - 1`` of each rotor."""
        hub_z = pos[:, 2:3] + R[:, 2, :] @ self._r.T  # (N, 4) world z of each hub
        h = np.maximum(hub_z - self._floor, 0.5 * self.p.rotor_radius)
        q = (self.p.rotor_radius / (4.0 * h)) ** 2
        return q / (1.0 - q)

    def _ground_effect(self, pos: np.ndarray, R: np.ndarray, thrusts: np.ndarray, refresh: bool) -> None:
        if refresh:
            self._gain[:] = self.ground_gain(pos, R)
        # extra thrust f_i gain_i along body z at each hub: sum_i r_i x (0, 0, f_i) =
        # (sum r_y f, -sum r_x f, 0), and the force sum_i f_i: one product
        m = (thrusts * self._gain) @ self._rz  # (N, 3)
        self._tb[:, 0:2] += m[:, 0:2]
        self._fb[:, 2] += m[:, 2]

    def downwash(self, pos: np.ndarray) -> np.ndarray:
        """``(N,)`` world z force [N] (<= 0) on each vehicle from the wakes of those above it."""
        c1, c2, c3 = self.p.downwash
        d = pos[None, :, :] - pos[:, None, :]  # [i, j] = p_j - p_i: j above i when dz > 0
        dz = d[:, :, 2]
        dxy2 = d[:, :, 0] ** 2 + d[:, :, 1] ** 2
        near = (dz > 0) & (dxy2 < DOWNWASH_RANGE**2)
        dz = np.maximum(dz, self._dz_min)
        beta = c2 * dz + c3
        f = self._c1r2 / (dz * dz) * np.exp(-0.5 * dxy2 / (beta * beta))
        np.minimum(f, self._weight, out=f)  # at most the upper vehicle's weight (column j)
        f *= near
        return -f.sum(axis=1)


def hover_damping(aero: Aerodynamics, mass: float, gravity: float) -> np.ndarray:
    """``(3,)`` [1/s]: the linear drag per world axis of a level vehicle hovering in still air, the
    force per unit velocity over the mass (the model's forces are linear in a small velocity: the
    rotors' H-force; body drag, quadratic, adds nothing at zero speed)."""
    one = Aerodynamics(aero.cfg, aero.p, 1, mass, gravity)
    R, thrusts = np.eye(3)[None], np.full((1, 4), mass * gravity / 4.0)
    at = np.array([[0.0, 0.0, 10.0]])  # far from the floor: no ground effect
    dv = 1e-6
    out = np.empty(3)
    for axis in range(3):
        v = np.zeros((1, 3))
        v[0, axis] = dv
        ahead = one.wrench(at, v, R, thrusts, None)[0].copy()  # (the model's own buffer: copied)
        behind = one.wrench(at, -v, R, thrusts, None)[0]  # the central difference: velocity-free forces cancel
        out[axis] = -(ahead[0, axis] - behind[0, axis]) / (2.0 * dv) / mass
    return out


def hover_tilt(aero: Aerodynamics, wind_speed: float, mass: float, gravity: float) -> float:
    """The tilt [rad] at which a vehicle at rest in a horizontal wind of ``wind_speed`` [m/s]
    balances the model's forces: ``F_aero(theta, T) + T R(theta) e3 = m g e3`` (the vehicle pitches
    into the wind; ground effect and downwash left out: far from the floor, alone)."""
    import scipy.optimize

    one = Aerodynamics(aero.cfg, aero.p, 1, mass, gravity)
    wind = np.array([[wind_speed, 0.0, 0.0]])

    def residual(x):
        theta, thrust = x
        c, s = np.cos(theta), np.sin(theta)
        R = np.array([[[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]])  # pitch about y: body z = (s, 0, c)
        f, _ = one.wrench(np.zeros((1, 3)), np.zeros((1, 3)), R, np.full((1, 4), thrust / 4), wind)
        return [f[0, 0] + thrust * s, f[0, 2] + thrust * c - mass * gravity]

    sol, info, ok, msg = scipy.optimize.fsolve(residual, [0.0, mass * gravity], full_output=True, xtol=1e-13)
    if ok != 1:  # pragma: no cover
        raise RuntimeError(f"hover_tilt: {msg}")
    return abs(float(sol[0]))
