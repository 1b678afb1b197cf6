"""Onboard flight stacks: what a real vehicle runs between a fleet law and its rotors. Pure numpy.

Real fleets do not send torques over the network: a formation or consensus law runs as an outer
loop that produces setpoints (position, velocity, acceleration, yaw), and each vehicle tracks them
with its own controller, at its own rate, on its own undelayed (sensed) state. A stack here is a
stage over ``(..., N)`` vehicles from setpoints to the wrench ``[T, tau]`` the allocation takes
(the wrench, or the mixer and the rotor limits).

Both stacks are geometric controllers on SE(3), one implementation (:class:`GeometricStack`) with
their published gains (:func:`stack_gains`)::

    F_d = a_sp + g e3 + K_v (v_sp - v) + K_p (p_sp - p) + K_i int (p_sp - p) dt     [m/s^2]
    T   = m F_d . R e3                                                             [N]
    R_d = [x_d, y_d, z_d]: z_d = F_d / |F_d|, y_d = z_d x [cos psi_sp, sin psi_sp, 0] normalised
    e_R = (R_d^T R - R^T R_d)^vee / 2,  e_w = w (no desired body rate: jerk and yaw rate zero)
    tau = -K_R e_R - K_w e_w - K_I int e_R dt - K_d de_w/dt [+ w x J w]              [N m]

with the integrals (clamped) and the rate derivative advanced once per stack update
(``dt = 1 / rate``), as the firmware does at its ATTITUDE_RATE (500 Hz).

``se3``: Lee, Leok and McClamroch (CDC 2010), in the form of the Crazyflie firmware's
``controller_lee.c`` (bitcraze/crazyflie-firmware, commit 0640f1c): the Crazyflie's gains from
that file (Kpos_P 9, Kpos_D 7, Kpos_I 5; KR 0.0055, 0.0055, 0.01 N m/rad; Komega 0.0013, 0.0013,
0.002 N m s/rad; KI 0.012, 0.018, 0.015 N m/(rad s)); the Hummingbird's from RotorPy's
``SE3Control`` (rotorpy/controllers/quadrotor_control.py: kp_pos 6.5, 6.5, 15; kd_pos 4, 4, 9;
kp_att 544 1/s^2 and kd_att 46.64 1/s times the inertia; no integral). With the gyroscopic term.
Differences on purpose: the vehicle's own mass and inertia (the model's, not the file's 0.034 kg),
and the position integral clamped at Kpos_I_limit (2 m s: declared in the file, not applied there).

``mellinger``: Mellinger and Kumar (ICRA 2011), the firmware's ``controller_mellinger.c`` (commit
2174562), Crazyflie only. The file's gains are in its own units: the position gains are forces
(kp_xy 0.4 N/m, kd_xy 0.2, ki_xy 0.05, i_range_xy 2; kp_z 1.25, kd_z 0.4, ki_z 0.05, i_range_z 0.4),
divided here by the vehicle's mass; the attitude gains are motor commands (kR_xy 70000, kw_xy 20000,
kd_omega_rp 200; kR_z 60000, kw_z 12000, ki_m_z 500, i_range_m_z 1500; outputs clamped at 32000),
turned into N m by the legacy power distribution (power_distribution_quadrotor.c: roll and pitch
split in halves over the motor pairs, yaw added to one diagonal) and the Crazyflie 2.1's
platform_defaults_cf2.h (ARM_LENGTH 0.046 m, THRUST_MAX 0.1125 N a motor at 65535,
THRUST2TORQUE 0.005964552 m), and doubled where the file's e_R has no 1/2. No gyroscopic term.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.control.protocol import Wrench
from mjquad.core.errors import ConfigError
from mjquad.core.rotation import euler_to_matrix

STACKS = ("none", "se3", "mellinger")

# Crazyflie 2.1 (platform_defaults_cf2.h) and its legacy power distribution: N m per motor command
_CF_THRUST_MAX, _CF_ARM, _CF_THRUST2TORQUE, _PWM = 0.1125, 0.046, 0.005964552, 65535.0
_ROLL_PER_CMD = 2.0 * (np.sqrt(0.5) * _CF_ARM) * _CF_THRUST_MAX / _PWM  # +-cmd/2 on two motor pairs
_YAW_PER_CMD = 4.0 * _CF_THRUST2TORQUE * _CF_THRUST_MAX / _PWM  # +-cmd on the two diagonals


@dataclasses.dataclass(frozen=True)
class StackGains:
    """A geometric stack's gains (module docstring), per axis ``(x, y, z)``.

    Attributes:
        position: K_p [1/s^2]; velocity: K_v [1/s]; integral: K_i [1/s^3]; integral_limit: the
        position integral's clamp per axis [m s] (0: none); attitude: K_R [N m/rad]; rate: K_w
        [N m s/rad]; attitude_integral: K_I [N m/(rad s)]; attitude_integral_limit: its clamp
        [rad s] (0: none); rate_derivative: K_d [N m s^2/rad]; torque_limit: each torque's clamp
        [N m] (None: none); gyroscopic: add w x J w; source: where the values come from.
    """

    position: tuple
    velocity: tuple
    integral: tuple
    integral_limit: tuple
    attitude: tuple
    rate: tuple
    attitude_integral: tuple
    source: str
    attitude_integral_limit: tuple = (0.0, 0.0, 0.0)
    rate_derivative: tuple = (0.0, 0.0, 0.0)
    torque_limit: tuple | None = None
    gyroscopic: bool = True


def check_vehicle(kind: str, vehicle: str) -> None:
    """A one-line ConfigError where stack ``kind`` has no published gains for ``vehicle``."""
    if kind == "mellinger" and vehicle != "crazyflie2":
        raise ConfigError(f"flight_stack.kind = 'mellinger': the firmware's gains are the Crazyflie's; "
                          f"fleet.vehicle = {vehicle!r}: use kind = 'se3' (or vehicle = 'crazyflie2')")
    if kind == "se3" and vehicle not in ("crazyflie2", "hummingbird"):
        raise ConfigError(f"flight_stack.kind = 'se3': no published gains for fleet.vehicle = {vehicle!r}; "
                          "expected hummingbird or crazyflie2")
    if kind not in STACKS[1:]:
        raise ConfigError(f"flight_stack.kind = {kind!r}: expected one of {', '.join(STACKS[1:])}")


def stack_gains(kind: str, vehicle: str, mass: float, inertia) -> StackGains:
    """The published gains of stack ``kind`` for ``vehicle`` (module docstring); ``mass`` [kg] and
    ``inertia`` (3,) [kg m^2] turn force gains and inertia-normalised gains into these units."""
    check_vehicle(kind, vehicle)
    if kind == "mellinger":
        r, y = _ROLL_PER_CMD, _YAW_PER_CMD
        return StackGains(
            (0.4 / mass, 0.4 / mass, 1.25 / mass), (0.2 / mass, 0.2 / mass, 0.4 / mass),
            (0.05 / mass, 0.05 / mass, 0.05 / mass), (2.0, 2.0, 0.4),
            (2 * 70000 * r, 2 * 70000 * r, 2 * 60000 * y), (20000 * r, 20000 * r, 12000 * y),
            (0.0, 0.0, 2 * 500 * y), "crazyflie-firmware src/modules/src/controller/controller_mellinger.c",
            attitude_integral_limit=(0.5, 0.5, 750.0), rate_derivative=(200 * r, 200 * r, 0.0),
            torque_limit=(32000 * r, 32000 * r, 32000 * y), gyroscopic=False)
    if vehicle == "crazyflie2":
        return StackGains((9.0,) * 3, (7.0,) * 3, (5.0,) * 3, (2.0,) * 3, (0.0055, 0.0055, 0.01),
                          (0.0013, 0.0013, 0.002), (0.012, 0.018, 0.015),
                          "crazyflie-firmware src/modules/src/controller/controller_lee.c")
    j = np.asarray(inertia, dtype=float)
    # no integral in RotorPy; one given (flight_stack.integral_gain) is clamped as the firmware's
    return StackGains((6.5, 6.5, 15.0), (4.0, 4.0, 9.0), (0.0,) * 3, (2.0,) * 3, tuple(544.0 * j), tuple(46.64 * j),
                      (0.0,) * 3, "RotorPy rotorpy/controllers/quadrotor_control.py SE3Control")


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


def _clamp(x: np.ndarray, limit) -> None:
    """``x`` clamped in place to +-limit per axis where the limit is positive."""
    lim = np.asarray(limit, dtype=float)
    np.clip(x, np.where(lim > 0, -lim, -np.inf), np.where(lim > 0, lim, np.inf), out=x)


class GeometricStack:
    """A geometric stack (module docstring) for ``(..., N)`` vehicles, updated every ``dt``
    seconds; its integrals and last rates are its state (arrays updated in place)."""

    def __init__(self, gains: StackGains, mass: float, inertia, g: float, dt: float, shape: tuple):
        self.gains, self.mass, self.g, self.dt = gains, float(mass), float(g), float(dt)
        self.inertia = np.asarray(inertia, dtype=float)
        self._k = {name: np.asarray(getattr(gains, name), dtype=float) for name in
                   ("position", "velocity", "integral", "attitude", "rate", "attitude_integral", "rate_derivative")}
        self.i_position = np.zeros(shape + (3,))
        self.i_attitude = np.zeros(shape + (3,))
        self.last_rates = np.full(shape + (3,), np.nan)  # the rate derivative's previous rates (none yet)

    def __call__(self, state: np.ndarray, body_rates: np.ndarray, sp: Setpoints) -> tuple[np.ndarray, np.ndarray]:
        """Thrust ``(..., N)`` [N] and body torques ``(..., N, 3)`` [N m] from thesis-order states
        ``(..., N, 12)`` and body rates ``(..., N, 3)`` [rad/s], both as the vehicle senses them."""
        k = self._k
        on = sp.tracked[..., None]
        e_p = np.where(on, sp.position - state[..., 0:3], 0.0)
        self.i_position += self.dt * e_p
        _clamp(self.i_position, self.gains.integral_limit)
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
        _clamp(self.i_attitude, self.gains.attitude_integral_limit)
        w = body_rates
        rate_change = np.nan_to_num((w - self.last_rates) / self.dt, nan=0.0)  # 0 at the first update
        self.last_rates[...] = w
        torque = -k["attitude"] * e_r - k["rate"] * w - k["attitude_integral"] * self.i_attitude \
            - k["rate_derivative"] * rate_change
        if self.gains.gyroscopic:
            torque = torque + np.cross(w, self.inertia * w)
        if self.gains.torque_limit is not None:
            _clamp(torque, self.gains.torque_limit)
        return thrust, torque


def check_rates(rate: float, outer_rate: float, control_rate: float) -> None:
    """A stack updates every whole number of ticks, and its setpoints at most as often."""
    for key, value, top in (("flight_stack.rate", rate, control_rate), ("flight_stack.outer_rate", outer_rate, rate)):
        ticks = control_rate / value
        if value > top or abs(ticks - round(ticks)) > 1e-9 * ticks:
            raise ConfigError(f"{key} = {value:g} Hz: expected a rate that divides control_rate ({control_rate:g} Hz) "
                              f"and is at most {top:g} Hz")


def _defined_in(cls: type, name: str) -> type | None:
    return next((c for c in cls.__mro__ if name in c.__dict__), None)


def _inherited_setpoints(cls: type) -> bool:
    """Whether ``cls`` changes its law (``__call__`` or ``command``) below the class whose
    ``setpoints`` it inherits: that setpoint form would fly the parent's law, not this one."""
    home = _defined_in(cls, "setpoints")
    return home is not None and any(c is not None and c is not home and issubclass(c, home)
                                    for c in (_defined_in(cls, "__call__"), _defined_in(cls, "command")))


class StackController:
    """The controller stage of a run with an onboard stack: the outer law's :class:`Setpoints`
    (its ``setpoints(t, state, delivery, position_gain)``, the stack's K_p given so that an
    acceleration demand can be sent as the position offset it makes) every ``outer`` ticks, the
    stack's wrench every ``every`` ticks, each held in between (a
    :class:`~mjquad.control.protocol.Controller`)."""

    def __init__(self, outer, stack: GeometricStack, control_rate: float, rate: float, outer_rate: float):
        if not callable(getattr(outer, "setpoints", None)) or _inherited_setpoints(type(outer)):
            raise ConfigError(f"flight_stack.kind: the controller {type(outer).__name__} has no setpoint form of its "
                              "own (a setpoints(t, state, delivery, position_gain) method beside its __call__); use "
                              "controller = 'thesis'")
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
