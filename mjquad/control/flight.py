"""Onboard flight stacks: what a real vehicle runs between a fleet law and its rotors. Pure numpy.

Real fleets do not send torques over the network: a formation or consensus law runs as an outer
loop that produces setpoints (position, velocity, acceleration, yaw), and each vehicle tracks them
with its own controller, at its own rate, on its own undelayed (sensed) state. A stack here is a
stage over ``(..., N)`` vehicles from setpoints to the wrench ``[T, tau]`` the allocation takes
(the wrench, or the mixer and the rotor limits).

``se3``: Lee, Leok and McClamroch's geometric tracking controller on SE(3) (CDC 2010), in the form
of the Crazyflie firmware's ``controller_lee.c`` (bitcraze/crazyflie-firmware, commit 0640f1c)::

    F_d = a_sp + g e3 + K_v (v_sp - v) + K_p (p_sp - p) + K_i int (p_sp - p) dt     [m/s^2]
    T   = m F_d . R e3                                                             [N]
    R_d = [x_d, y_d, z_d]: z_d = F_d / |F_d|, y_d = z_d x [cos psi_sp, sin psi_sp, 0] normalised
    e_R = (R_d^T R - R^T R_d)^vee / 2,  e_w = w (no desired body rate: jerk and yaw rate zero)
    tau = -K_R e_R - K_w e_w - K_I int e_R dt + w x J w                              [N m]

with the integrals advanced once per stack update (``dt = 1 / rate``), as the firmware does at its
ATTITUDE_RATE. Gains per vehicle (:func:`se3_gains`): the Crazyflie's from ``controller_lee.c``
(Kpos_P 9, Kpos_D 7, Kpos_I 5 1/s^n; KR 0.0055, 0.0055, 0.01 N m/rad; Komega 0.0013, 0.0013,
0.002 N m s/rad; KI 0.012, 0.018, 0.015 N m/(rad s)); the Hummingbird's from RotorPy's
``SE3Control`` (rotorpy/controllers/quadrotor_control.py: kp_pos 6.5, 6.5, 15; kd_pos 4, 4, 9;
kp_att 544 1/s^2 and kd_att 46.64 1/s times the inertia; no integral). Differences from the
firmware, on purpose: the vehicle's own mass and inertia (the model's, not the file's 0.034 kg),
and the position integral clamped at Kpos_I_limit (2 m s: declared in the file, not applied there).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.control.protocol import Wrench
from mjquad.core.errors import ConfigError
from mjquad.core.rotation import euler_to_matrix

STACKS = ("none", "se3")


@dataclasses.dataclass(frozen=True)
class SE3Gains:
    """The se3 stack's gains (module docstring), per axis ``(x, y, z)``.

    Attributes:
        position: K_p [1/s^2]; velocity: K_v [1/s]; integral: K_i [1/s^3]; integral_limit: the
        position integral's clamp [m s]; attitude: K_R [N m/rad]; rate: K_w [N m s/rad];
        attitude_integral: K_I [N m/(rad s)]; source: where the values come from.
    """

    position: tuple
    velocity: tuple
    integral: tuple
    integral_limit: float
    attitude: tuple
    rate: tuple
    attitude_integral: tuple
    source: str


def se3_gains(vehicle: str, inertia) -> SE3Gains:
    """The published gains for ``vehicle`` (module docstring); ``inertia`` (3,) [kg m^2] scales
    RotorPy's inertia-normalised attitude gains."""
    if vehicle == "crazyflie2":
        return SE3Gains((9.0,) * 3, (7.0,) * 3, (5.0,) * 3, 2.0, (0.0055, 0.0055, 0.01), (0.0013, 0.0013, 0.002),
                        (0.012, 0.018, 0.015), "crazyflie-firmware src/modules/src/controller/controller_lee.c")
    j = np.asarray(inertia, dtype=float)
    return SE3Gains((6.5, 6.5, 15.0), (4.0, 4.0, 9.0), (0.0,) * 3, 0.0, tuple(544.0 * j), tuple(46.64 * j), (0.0,) * 3,
                    "RotorPy rotorpy/controllers/quadrotor_control.py SE3Control")


@dataclasses.dataclass
class Setpoints:
    """What a stack tracks, ``(..., N, 3)`` world axes: position [m], velocity [m/s], acceleration
    [m/s^2]; ``yaw`` ``(..., N)`` [rad]; ``tracked`` ``(..., N)``: where the position and velocity
    loops (and the position integral) act, as the firmware's ``modeAbs``; elsewhere the stack
    realises the acceleration alone (the position and velocity setpoints are then not used)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: np.ndarray
    tracked: np.ndarray


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0.0, n, 1.0)


def _vee(m: np.ndarray) -> np.ndarray:
    return np.stack([m[..., 2, 1], m[..., 0, 2], m[..., 1, 0]], axis=-1)


class SE3Stack:
    """The se3 stack (module docstring) for ``(..., N)`` vehicles, updated every ``dt`` seconds;
    its integrals are its state (arrays updated in place: checkpoints capture them)."""

    def __init__(self, gains: SE3Gains, mass: float, inertia, g: float, dt: float, shape: tuple):
        self.gains, self.mass, self.g, self.dt = gains, float(mass), float(g), float(dt)
        self.inertia = np.asarray(inertia, dtype=float)
        self._k = {name: np.asarray(getattr(gains, name), dtype=float) for name in
                   ("position", "velocity", "integral", "attitude", "rate", "attitude_integral")}
        self.i_position = np.zeros(shape + (3,))
        self.i_attitude = np.zeros(shape + (3,))

    def __call__(self, state: np.ndarray, body_rates: np.ndarray, sp: Setpoints) -> tuple[np.ndarray, np.ndarray]:
        """Thrust ``(..., N)`` [N] and body torques ``(..., N, 3)`` [N m] from thesis-order states
        ``(..., N, 12)`` and body rates ``(..., N, 3)`` [rad/s], both as the vehicle senses them."""
        k, lim = self._k, self.gains.integral_limit
        on = sp.tracked[..., None]
        e_p = np.where(on, sp.position - state[..., 0:3], 0.0)
        self.i_position += self.dt * e_p
        if lim > 0.0:
            np.clip(self.i_position, -lim, lim, out=self.i_position)
        f_d = sp.acceleration + np.where(on, k["velocity"] * (sp.velocity - state[..., 6:9]), 0.0) \
            + k["position"] * e_p + k["integral"] * self.i_position
        f_d[..., 2] += self.g
        r = euler_to_matrix(state[..., 3:6])
        thrust = self.mass * np.einsum("...i,...i->...", f_d, r[..., :, 2])
        z_d = _unit(f_d)
        c = np.stack([np.cos(sp.yaw), np.sin(sp.yaw), np.zeros_like(sp.yaw)], axis=-1)
        y_d = _unit(np.cross(z_d, c))
        r_d = np.stack([np.cross(y_d, z_d), y_d, z_d], axis=-1)
        rt_rd = np.swapaxes(r, -1, -2) @ r_d
        e_r = 0.5 * _vee(np.swapaxes(rt_rd, -1, -2) - rt_rd)
        self.i_attitude += self.dt * e_r
        w = body_rates
        torque = -k["attitude"] * e_r - k["rate"] * w - k["attitude_integral"] * self.i_attitude \
            + np.cross(w, self.inertia * w)
        return thrust, torque


def check_rates(rate: float, outer_rate: float, control_rate: float) -> None:
    """A stack updates every whole number of ticks, and its setpoints at most as often."""
    for key, value, top in (("flight_stack.rate", rate, control_rate), ("flight_stack.outer_rate", outer_rate, rate)):
        ticks = control_rate / value
        if value > top or abs(ticks - round(ticks)) > 1e-9 * ticks:
            raise ConfigError(f"{key} = {value:g} Hz: expected a rate that divides control_rate ({control_rate:g} Hz) "
                              f"and is at most {top:g} Hz")


class StackController:
    """The controller stage of a run with an onboard stack: the outer law's :class:`Setpoints`
    (its ``setpoints(t, state, delivery, position_gain)``, the stack's K_p given so that an
    acceleration demand can be sent as the position offset it makes) every ``outer`` ticks, the stack's wrench every
    ``every`` ticks, each held in between (a :class:`~mjquad.control.protocol.Controller`)."""

    def __init__(self, outer, stack: SE3Stack, control_rate: float, rate: float, outer_rate: float):
        if not callable(getattr(outer, "setpoints", None)):
            raise ConfigError(f"flight_stack.kind: the controller {type(outer).__name__} has no setpoint form (a "
                              "setpoints(t, state, delivery, position_gain) method); use controller = 'thesis'")
        self.outer, self.stack, self.rate = outer, stack, float(control_rate)
        self.every, self.outer_every = int(round(control_rate / rate)), int(round(control_rate / outer_rate))
        self.setpoint: Setpoints | None = None
        self._held = None

    def __call__(self, t: float, state: np.ndarray, delivery, body_rates: np.ndarray) -> Wrench:
        k = int(round(t * self.rate))
        if self.setpoint is None or k % self.outer_every == 0:
            self.setpoint = self.outer.setpoints(t, state, delivery, self.stack.gains.position)
        if self._held is None or k % self.every == 0:
            self._held = Wrench.of(*self.stack(state, body_rates, self.setpoint))
        return Wrench(self._held.actuators.copy())
