"""Onboard flight stacks: what a real vehicle runs between a fleet law and its rotors. Pure numpy.

Real fleets do not send torques over the network: a formation or consensus law runs as an outer
loop that produces setpoints (position, velocity, acceleration, yaw), and each vehicle tracks them
with its own controller, at its own rate, on its own undelayed (sensed) state. A stack here is a
stage over ``(..., N)`` vehicles from setpoints to the wrench ``[T, tau]`` the allocation takes
(the wrench, or the mixer and the rotor limits).

``se3`` and ``mellinger`` are geometric controllers on SE(3), one implementation
(:class:`GeometricStack`) with their published gains (:func:`stack_gains`); ``pid`` is the
firmware's cascade of PIDs (:class:`PidStack`, below); :func:`make_stack` builds each::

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

``pid``: the firmware's default cascade (controller_pid.c over position_controller_pid.c and
attitude_pid_controller.c, commit 2a18fc2), Crazyflie only, in the firmware's own units, one
:class:`PidStack`: at 100 Hz (POSITION_RATE) a position PID in the yaw-aligned frame (kp 2 1/s; z
ki 0.5; output 1.1 m/s) and a velocity PID (kp 25 deg per m/s, ki 1; output 22 deg, then the tilt
limit 20 deg; z: kp 25, ki 15 in 1000 PWM per m/s, the thrust its output times 1000 plus the base
36000 PWM, at least 20000); at the stack's rate (ATTITUDE_RATE, 500 Hz) an attitude PID
(roll/pitch kp 6, ki 3 deg/s per deg, integral 20; yaw kp 6, ki 1, kd 0.35, integral 360) and a
body-rate PID (roll/pitch kp 250, ki 500, kd 2.5 per deg/s, integral 33.3; yaw kp 120, ki 16.7,
integral 166.7; the command saturated at +-32767), each pid.c's pidUpdate (the derivative on the
measurement, the integral clamped, then the output). The thrust and motor commands are turned into N
and N m by the same legacy power distribution and constants as Mellinger's. A law's acceleration
demand is sent as the position offset ``a / K_p`` of :meth:`PidGains.position_gain` with the
vehicle's own velocity as the velocity setpoint. In position mode the firmware drops the velocity
setpoint, and then its velocity loop damps the demand (``a - 4.3 v`` on x and y; at low
frequencies the stack is a velocity servo): the law over it converges slowly (crazyflie-f: 0.027 m
at 120 s against its 0.01 m cutoff). So by default (``velocity_feedforward``) the velocity setpoint
is added to the position PID's velocity command, and the demand is realised as it is on the
geometric stacks (crazyflie-f: t_c 47.2 s); ``flight_stack.velocity_feedforward = false`` flies
the firmware's own position mode. Other differences on purpose: right-handed angles and rates (the firmware's legacy pitch sign and negated y gyro cancel in its
code) and the motor command not truncated to an integer (at most one unit). As the firmware after
it reinitialises its PIDs (its first tick is a change of setpoint mode), the first update has no
derivative term. An untracked vehicle (``Setpoints.tracked`` false) flies the firmware's velocity
mode with the velocity command ``v + a / D`` that realises the acceleration setpoint.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjquad.control.protocol import Wrench
from mjquad.core.errors import ConfigError

STACKS = ("none", "se3", "mellinger", "pid")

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
    if kind == "pid" and vehicle != "crazyflie2":
        raise ConfigError(f"flight_stack.kind = 'pid': the firmware's gains are the Crazyflie's; "
                          f"fleet.vehicle = {vehicle!r}: use kind = 'se3' (or vehicle = 'crazyflie2')")
    if kind not in STACKS[1:]:
        raise ConfigError(f"flight_stack.kind = {kind!r}: expected one of {', '.join(STACKS[1:])}")


def stack_gains(kind: str, vehicle: str, mass: float, inertia) -> StackGains:
    """The published gains of stack ``kind`` for ``vehicle`` (module docstring); ``mass`` [kg] and
    ``inertia`` (3,) [kg m^2] turn force gains and inertia-normalised gains into these units."""
    check_vehicle(kind, vehicle)
    if kind == "pid":
        return PID_GAINS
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


# rows of a geometric stack's gains table (GeometricStack.table): (3,) per axis each
(_KP, _KV, _KI, _ILIM, _KR, _KW, _KIR, _IRLIM, _KD, _TLIM) = range(10)
SP_COLS = 11  # a setpoint row: position (3), velocity (3), acceleration (3), yaw, tracked (1 or 0)


def geometric_update(k, mass, g, dt, inertia, gyroscopic, state, rates, sp, i_pos, i_att, last, act):
    """One update of a geometric stack (module docstring) for each of M vehicles, in loops over
    them: ``k`` (10, 3) the gains (:attr:`GeometricStack.table`); ``state`` (M, 12) thesis-order and
    ``rates`` (M, 3) body rates [rad/s], as sensed; ``sp`` (M, 11) setpoint rows (:data:`SP_COLS`).
    The integrals ``i_pos``, ``i_att`` and the previous rates ``last`` (M, 3; NaN: none yet) are
    updated in place; ``act`` (M, 4) gets [T, tau]. The tick compiles this function
    (:mod:`mjquad.sim.kernel`); ``MJQUAD_NO_COMPILE=1`` runs it as written."""
    for i in range(state.shape[0]):
        on = sp[i, 10] != 0.0
        for a in range(3):  # F_d less gravity, in act's torque columns until the torques are due
            e_p = sp[i, a] - state[i, a] if on else 0.0
            ip, lim = i_pos[i, a] + dt * e_p, k[_ILIM, a]
            i_pos[i, a] = min(max(ip, -lim), lim) if lim > 0.0 else ip
            v_term = k[_KV, a] * (sp[i, 3 + a] - state[i, 6 + a]) if on else 0.0
            act[i, 1 + a] = sp[i, 6 + a] + v_term + k[_KP, a] * e_p + k[_KI, a] * i_pos[i, a]
        fx, fy, fz = act[i, 1], act[i, 2], act[i, 3] + g
        cp, ct, cs = math.cos(state[i, 3]), math.cos(state[i, 4]), math.cos(state[i, 5])
        sn, st, ss = math.sin(state[i, 3]), math.sin(state[i, 4]), math.sin(state[i, 5])
        # R (body to world, core.rotation.euler_to_matrix) by columns
        r00, r10, r20 = cs * ct, ss * ct, -st
        r01, r11, r21 = cs * st * sn - ss * cp, ss * st * sn + cs * cp, ct * sn
        r02, r12, r22 = cs * st * cp + ss * sn, ss * st * cp - cs * sn, ct * cp
        act[i, 0] = mass * (fx * r02 + fy * r12 + fz * r22)
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        norm = norm if norm > 0.0 else 1.0
        zx, zy, zz = fx / norm, fy / norm, fz / norm
        c, s = math.cos(sp[i, 9]), math.sin(sp[i, 9])
        yx, yy, yz = -zz * s, zz * c, zx * s - zy * c  # z_d x [cos psi, sin psi, 0]
        norm = math.sqrt(yx * yx + yy * yy + yz * yz)
        norm = norm if norm > 0.0 else 1.0
        yx, yy, yz = yx / norm, yy / norm, yz / norm
        xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx
        # M = R^T R_d (R_d's columns x_d, y_d, z_d); e_R = (M^T - M)^vee / 2
        m12, m21 = r01 * zx + r11 * zy + r21 * zz, r02 * yx + r12 * yy + r22 * yz
        m20, m02 = r02 * xx + r12 * xy + r22 * xz, r00 * zx + r10 * zy + r20 * zz
        m01, m10 = r00 * yx + r10 * yy + r20 * yz, r01 * xx + r11 * xy + r21 * xz
        e0, e1, e2 = 0.5 * (m12 - m21), 0.5 * (m20 - m02), 0.5 * (m01 - m10)
        for a in range(3):
            e = e0 if a == 0 else e1 if a == 1 else e2
            ia, lim = i_att[i, a] + dt * e, k[_IRLIM, a]
            ia = min(max(ia, -lim), lim) if lim > 0.0 else ia
            i_att[i, a] = ia
            w = rates[i, a]
            change = 0.0 if math.isnan(last[i, a]) else (w - last[i, a]) / dt  # none at the first update
            last[i, a] = w
            act[i, 1 + a] = -k[_KR, a] * e - k[_KW, a] * w - k[_KIR, a] * ia - k[_KD, a] * change
        if gyroscopic:
            w0, w1, w2 = rates[i, 0], rates[i, 1], rates[i, 2]
            h0, h1, h2 = inertia[0] * w0, inertia[1] * w1, inertia[2] * w2
            act[i, 1] += w1 * h2 - w2 * h1
            act[i, 2] += w2 * h0 - w0 * h2
            act[i, 3] += w0 * h1 - w1 * h0
        for a in range(3):
            lim = k[_TLIM, a]
            if lim > 0.0:
                act[i, 1 + a] = min(max(act[i, 1 + a], -lim), lim)


def reference_advance(ref, h):
    """The onboard references ``ref`` (M, 9) ``[r, r', a]`` one tick of ``h`` seconds on, in place
    (exact under the held acceleration)."""
    for i in range(ref.shape[0]):
        for a in range(3):
            r, rd, acc = ref[i, a], ref[i, 3 + a], ref[i, 6 + a]
            ref[i, a] = r + rd * h + acc * (0.5 * h * h)
            ref[i, 3 + a] = rd + acc * h


def reference_demand(kp, sp, ref):
    """The references' accelerations (``ref`` (M, 9), column 6 on, in place) from the law's setpoint
    rows ``sp`` (M, 11) at the reference: ``K_p (p_sp - r) + 2 sqrt(K_p) (v_sp - r') + a_sp`` where
    tracked, else ``a_sp`` (:class:`StackController`)."""
    for i in range(ref.shape[0]):
        for a in range(3):
            acc = kp[a] * (sp[i, a] - ref[i, a]) + 2.0 * math.sqrt(kp[a]) * (sp[i, 3 + a] - ref[i, 3 + a]) + sp[i, 6 + a]
            ref[i, 6 + a] = acc if sp[i, 10] != 0.0 else sp[i, 6 + a]


def setpoint_rows(sp: Setpoints, n: int) -> np.ndarray:
    """``sp`` as ``(M, 11)`` rows (:data:`SP_COLS`) of its ``M = n`` vehicles (all leading axes)."""
    rows = np.empty((n, SP_COLS))
    rows[:, 0:3], rows[:, 3:6] = np.reshape(sp.position, (n, 3)), np.reshape(sp.velocity, (n, 3))
    rows[:, 6:9] = np.reshape(sp.acceleration, (n, 3))
    rows[:, 9], rows[:, 10] = np.reshape(sp.yaw, n), np.reshape(sp.tracked, n)
    return rows


class _RowStack:
    """A stack's call over ``(..., N)`` vehicles: its ``rows`` update on the inputs as ``M`` rows."""

    def __call__(self, state: np.ndarray, body_rates: np.ndarray, sp: Setpoints) -> tuple[np.ndarray, np.ndarray]:
        """Thrust ``(..., N)`` [N] and body torques ``(..., N, 3)`` [N m] from thesis-order states
        ``(..., N, 12)`` and body rates ``(..., N, 3)`` [rad/s], both as the vehicle senses them."""
        shape = state.shape[:-1]
        m = int(np.prod(shape))
        act = np.empty((m, 4))
        self.rows(np.ascontiguousarray(state, dtype=float).reshape(m, 12),
                  np.ascontiguousarray(body_rates, dtype=float).reshape(m, 3), setpoint_rows(sp, m), act)
        return act[:, 0].reshape(shape), act[:, 1:4].reshape(shape + (3,))


class GeometricStack(_RowStack):
    """A geometric stack (module docstring) for ``(..., N)`` vehicles, updated every ``dt``
    seconds; its integrals and last rates are its state (arrays updated in place), its arithmetic
    :func:`geometric_update` (``update``), which the compiled tick compiles and calls itself."""

    def __init__(self, gains: StackGains, mass: float, inertia, g: float, dt: float, shape: tuple):
        self.gains, self.mass, self.g, self.dt = gains, float(mass), float(g), float(dt)
        self.inertia, self.shape = np.asarray(inertia, dtype=float), tuple(shape)
        limit = (0.0, 0.0, 0.0) if gains.torque_limit is None else gains.torque_limit
        self.table = np.array([getattr(gains, name) for name in (
            "position", "velocity", "integral", "integral_limit", "attitude", "rate", "attitude_integral",
            "attitude_integral_limit", "rate_derivative")] + [limit], dtype=float)  # (10, 3): the _KP.. rows
        self.i_position = np.zeros(shape + (3,))
        self.i_attitude = np.zeros(shape + (3,))
        self.last_rates = np.full(shape + (3,), np.nan)  # the rate derivative's previous rates (none yet)
        self.update = geometric_update

    @property
    def position_gain(self) -> np.ndarray:
        """K_p (3,) [1/s^2]: a demand ``a`` is sent as the position setpoint ``p + a / K_p``."""
        return self.table[_KP]

    def rows(self, state: np.ndarray, body_rates: np.ndarray, sp: np.ndarray, act: np.ndarray) -> None:
        """One update from ``(M, 12)`` states, ``(M, 3)`` rates and ``(M, 11)`` setpoint rows into
        ``act`` ``(M, 4)`` (the stack's state viewed as M rows)."""
        m = state.shape[0]
        self.update(self.table, self.mass, self.g, self.dt, self.inertia, self.gains.gyroscopic, state, body_rates,
                    sp, self.i_position.reshape(m, 3), self.i_attitude.reshape(m, 3), self.last_rates.reshape(m, 3),
                    act)


@dataclasses.dataclass(frozen=True)
class PidAxes:
    """One level of the firmware's cascade: a PID per axis (pid.c), ``(3,)`` each, in the
    firmware's units (module docstring). ``i_limit``: the integral's clamp (0: none);
    ``output_limit``: the output's clamp (0: none)."""

    kp: tuple
    ki: tuple
    kd: tuple
    i_limit: tuple
    output_limit: tuple


@dataclasses.dataclass(frozen=True)
class PidGains:
    """The Crazyflie firmware's PID cascade (module docstring): position [m -> m/s] and velocity
    [m/s -> deg, and PWM / 1000 for z] at ``position_rate`` [Hz]; attitude [deg -> deg/s] and body
    rate [deg/s -> motor command] at the stack's rate. ``tilt_limit`` [deg] clamps the roll and pitch
    demand; thrust [PWM]: ``thrust_base`` plus 1000 times the z velocity PID, at least ``thrust_min``;
    ``newton_per_pwm`` [N], ``torque_per_cmd`` (3,) [N m]: the legacy power distribution's units;
    ``velocity_feedforward``: in position mode the velocity setpoint is added to the position PID's
    velocity command (the firmware drops it: False)."""

    position: PidAxes
    velocity: PidAxes
    attitude: PidAxes
    rate: PidAxes
    position_rate: float
    tilt_limit: float
    thrust_base: float
    thrust_min: float
    newton_per_pwm: float
    torque_per_cmd: tuple
    source: str
    velocity_feedforward: bool = True

    def position_gain(self, mass: float, g: float) -> np.ndarray:
        """K_p (3,) [1/s^2]: the acceleration a hovering vehicle's cascade demands per metre of
        position error (the position and velocity proportional gains, g per radian of tilt on x and
        y, the thrust per PWM over the mass on z), so that a demand ``a`` is sent as ``p + a / K_p``."""
        p, v = np.asarray(self.position.kp, dtype=float), np.asarray(self.velocity.kp, dtype=float)
        per_output = np.array([g * np.pi / 180.0, g * np.pi / 180.0, 1000.0 * self.newton_per_pwm / mass])
        return p * v * per_output


def _firmware_pid_gains() -> PidGains:
    """platform_defaults.h of bitcraze/crazyflie-firmware (commit 2a18fc2, the Crazyflie 2.x's
    defaults) and pid.h's default integral limit 5000; the output limits of
    position_controller_pid.c (velocity 1 m/s times 1.1; tilt 20 deg times 1.1, then 20; z
    thrust UINT16_MAX / 2 / 1000, C's integer halving: 32.767) and attitude_pid_controller.c (none; the motor command saturates at
    +-32767)."""
    three = lambda a, b, c: (float(a), float(b), float(c))  # noqa: E731
    return PidGains(
        position=PidAxes(three(2, 2, 2), three(0, 0, 0.5), three(0, 0, 0), three(5000, 5000, 5000),
                         three(1.1, 1.1, 1.1)),
        velocity=PidAxes(three(25, 25, 25), three(1, 1, 15), three(0, 0, 0), three(5000, 5000, 5000),
                         three(22, 22, (65535 // 2) / 1000)),
        attitude=PidAxes(three(6, 6, 6), three(3, 3, 1), three(0, 0, 0.35), three(20, 20, 360), three(0, 0, 0)),
        rate=PidAxes(three(250, 250, 120), three(500, 500, 16.7), three(2.5, 2.5, 0), three(33.3, 33.3, 166.7),
                     three(32767, 32767, 32767)),
        position_rate=100.0, tilt_limit=20.0, thrust_base=36000.0, thrust_min=20000.0,
        newton_per_pwm=4.0 * _CF_THRUST_MAX / _PWM, torque_per_cmd=(_ROLL_PER_CMD, _ROLL_PER_CMD, _YAW_PER_CMD),
        source="crazyflie-firmware src/modules/src/controller/position_controller_pid.c, attitude_pid_controller.c")


# rows of a pid stack's table (PidStack.table), (3,) per axis each: five a PID level (kp, ki, kd,
# i_limit, output_limit) for position, velocity, attitude and rate (_PID_LEVEL apart); then the
# torque per motor command, K_p, (tilt limit, thrust base, thrust min), (N per PWM, velocity
# feedforward 1 or 0, the largest PWM)
_PID_LEVEL, _PID_TORQUE, _PID_KP, _PID_THRUST, _PID_UNITS = 5, 20, 21, 22, 23
PID_ROWS = 24
_DEG = 180.0 / math.pi


def pid_update(tab, dt, slow, every, count, state, rates, sp, integ, prev, demand, act):
    """One update of the firmware's PID cascade (:class:`PidStack`) for each of M vehicles, in loops
    over them: ``tab`` (24, 3) the gains (:data:`PID_ROWS`); ``dt`` the stack's period and ``slow``
    the position loop's [s]; the position and velocity levels update every ``every`` updates from
    the first, ``count`` (1,) the updates so far, advanced here (the thrust and attitude demand
    ``demand`` (M, 4) [PWM, deg] are held in between); ``state`` (M, 12), ``rates``
    (M, 3) [rad/s] as sensed, ``sp`` (M, 11) setpoint rows (:data:`SP_COLS`). Each level is pid.c's
    pidUpdate: P on the error, D on the measurement's change (none at the first update: ``prev``
    NaN), I clamped, the sum clamped; the yaw attitude error and change taken into [-180, 180] deg.
    ``integ`` and ``prev`` (4, M, 3), one a level, are updated in place; ``act`` (M, 4) gets [T, tau].
    The tick compiles this function (:mod:`mjquad.sim.kernel`)."""
    outer = count[0] % every == 0
    count[0] += 1
    for i in range(state.shape[0]):
        psi = state[i, 5]
        c, s = math.cos(psi), math.sin(psi)
        on = sp[i, 10] != 0.0
        # position_controller_pid.c: x and y in the yaw-aligned frame, z in the world
        px, py = c * state[i, 0] + s * state[i, 1], -s * state[i, 0] + c * state[i, 1]
        vx, vy = c * state[i, 6] + s * state[i, 7], -s * state[i, 6] + c * state[i, 7]
        spx, spy = c * sp[i, 0] + s * sp[i, 1], -s * sp[i, 0] + c * sp[i, 1]
        svx, svy = c * sp[i, 3] + s * sp[i, 4], -s * sp[i, 3] + c * sp[i, 4]
        sax, say = c * sp[i, 6] + s * sp[i, 7], -s * sp[i, 6] + c * sp[i, 7]
        for lv in range(4):
            if lv < 2 and not outer:
                continue
            h, r0 = (slow if lv < 2 else dt), _PID_LEVEL * lv
            for a in range(3):
                if lv == 0:  # untracked: no position error (nothing integrates)
                    meas = px if a == 0 else py if a == 1 else state[i, 2]
                    des = (spx if a == 0 else spy if a == 1 else sp[i, 2]) if on else meas
                elif lv == 1:  # untracked: the velocity command v + a / D that realises the acceleration
                    meas = vx if a == 0 else vy if a == 1 else state[i, 8]
                    if on:
                        ff = (svx if a == 0 else svy if a == 1 else sp[i, 5]) if tab[_PID_UNITS, 1] != 0.0 else 0.0
                        des = demand[i, 1 + a] + ff  # the position level's output, kept there
                    else:
                        acc = sax if a == 0 else say if a == 1 else sp[i, 8]
                        des = meas + acc * (tab[0, a] / tab[_PID_KP, a])
                elif lv == 2:
                    meas, des = state[i, 3 + a] * _DEG, demand[i, 1 + a]
                else:
                    meas, des = rates[i, a] * _DEG, act[i, 1 + a]  # the attitude level's output, kept there
                e, change = des - meas, prev[lv, i, a] - meas
                if lv == 2 and a == 2:
                    e, change = (e + 180.0) % 360.0 - 180.0, (change + 180.0) % 360.0 - 180.0
                change = change / h
                if math.isnan(change):
                    change = 0.0
                ig, lim = integ[lv, i, a] + e * h, tab[r0 + 3, a]
                ig = min(max(ig, -lim), lim) if lim > 0.0 else ig
                integ[lv, i, a] = ig
                out, lim = tab[r0, a] * e + tab[r0 + 2, a] * change + tab[r0 + 1, a] * ig, tab[r0 + 4, a]
                out = min(max(out, -lim), lim) if lim > 0.0 else out
                prev[lv, i, a] = meas
                if lv < 2:
                    demand[i, 1 + a] = out
                else:
                    act[i, 1 + a] = out * tab[_PID_TORQUE, a] if lv == 3 else out
            if lv == 1:  # the velocity level's output: the tilt (a roll about +x accelerates towards -y) and thrust
                lim = tab[_PID_THRUST, 0]
                ox, oy, oz = demand[i, 1], demand[i, 2], demand[i, 3]
                demand[i, 1], demand[i, 2], demand[i, 3] = min(max(-oy, -lim), lim), min(max(ox, -lim), lim), sp[i, 9] * _DEG
                demand[i, 0] = min(max(max(oz * 1000.0 + tab[_PID_THRUST, 1], tab[_PID_THRUST, 2]), 0.0), tab[_PID_UNITS, 2])
        act[i, 0] = demand[i, 0] * tab[_PID_UNITS, 0]


class PidStack(_RowStack):
    """The firmware's PID cascade (module docstring) for ``(..., N)`` vehicles, its attitude and
    rate loops updated every ``dt`` seconds, its position and velocity loops every
    ``round(1 / (dt position_rate))`` updates (from the first), their thrust and attitude demand
    held in between. Right-handed throughout (the firmware's legacy pitch sign and its negated y
    gyro cancel). Its PIDs' integrals and previous measurements (``integ``, ``prev``), the held
    ``demand`` and the update count are its state (arrays updated in place); its arithmetic
    :func:`pid_update` (``update``), which the compiled tick compiles and calls itself."""

    def __init__(self, gains: PidGains, mass: float, g: float, dt: float, shape: tuple):
        self.gains, self.mass, self.g, self.dt, self.shape = gains, float(mass), float(g), float(dt), tuple(shape)
        self.position_every = max(1, int(round(1.0 / (dt * gains.position_rate))))
        self.slow = self.position_every * self.dt
        self.position_gain = gains.position_gain(mass, g)
        levels = [getattr(getattr(gains, lv), k) for lv in ("position", "velocity", "attitude", "rate")
                  for k in ("kp", "ki", "kd", "i_limit", "output_limit")]
        self.table = np.array(levels + [gains.torque_per_cmd, self.position_gain,
                                        (gains.tilt_limit, gains.thrust_base, gains.thrust_min),
                                        (gains.newton_per_pwm, float(gains.velocity_feedforward), _PWM)], dtype=float)
        self.integ = np.zeros((4,) + self.shape + (3,))
        self.prev = np.full((4,) + self.shape + (3,), np.nan)  # the derivative's last measurements (none yet)
        self.demand = np.zeros(self.shape + (4,))  # thrust [PWM], roll, pitch, yaw demanded [deg]
        self.count = np.zeros(1, dtype=np.int64)  # updates so far (the position loop's clock)
        self.update = pid_update

    def rows(self, state: np.ndarray, body_rates: np.ndarray, sp: np.ndarray, act: np.ndarray) -> None:
        """One update from ``(M, 12)`` states, ``(M, 3)`` rates and ``(M, 11)`` setpoint rows into
        ``act`` ``(M, 4)`` (the stack's state viewed as M rows)."""
        m = state.shape[0]
        self.update(self.table, self.dt, self.slow, self.position_every, self.count, state, body_rates, sp,
                    self.integ.reshape(4, m, 3), self.prev.reshape(4, m, 3), self.demand.reshape(m, 4), act)


PID_GAINS = _firmware_pid_gains()


def make_stack(kind: str, vehicle, g: float, dt: float, shape: tuple, velocity_feedforward: bool = True, **given):
    """The stack ``kind`` for ``vehicle`` (a VehicleSpec) updated every ``dt`` s over ``shape``
    vehicles; ``given``: StackGains fields that replace the published ones (geometric stacks only);
    ``velocity_feedforward``: the pid stack's (a geometric stack always uses its velocity setpoint)."""
    gains = stack_gains(kind, vehicle.name, vehicle.mass, vehicle.inertia)
    if kind == "pid":
        if given:
            raise ValueError(f"make_stack: {', '.join(given)}: the pid stack's gains are the firmware's PIDs")
        return PidStack(dataclasses.replace(gains, velocity_feedforward=bool(velocity_feedforward)), vehicle.mass, g,
                        dt, shape)
    return GeometricStack(dataclasses.replace(gains, **given), vehicle.mass, vehicle.inertia, g, dt, shape)


def check_rates(rate: float, outer_rate: float, control_rate: float, kind: str = "se3") -> None:
    """A stack updates every whole number of ticks, and its setpoints at most as often; the pid
    stack's position loops run at 100 Hz, every whole number of its updates."""
    if kind == "pid" and abs(rate / PID_GAINS.position_rate - round(rate / PID_GAINS.position_rate)) > 1e-9:
        raise ConfigError(f"flight_stack.rate = {rate:g} Hz with kind = 'pid': expected a multiple of "
                          f"{PID_GAINS.position_rate:g} Hz (the firmware's position rate; its default 500)")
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


@dataclasses.dataclass(frozen=True)
class StackArrays:
    """A flight stack under its law, as arrays, for a compiled tick
    (:meth:`StackController.arrays`).

    Attributes:
        stack: the :class:`GeometricStack` (its integrals and last rates are its state) or
        :class:`PidStack` (its PIDs' integrals and last measurements, held demand and count);
        gains: its gains table ((10, 3) or (24, 3)); mass [kg]; g [m/s^2]; dt: its update period [s];
        inertia (3,) [kg m^2]; gyroscopic: adds w x J w (a pid stack: False); every: control ticks a stack update;
        outer_every: control ticks a law update; reference: the law flies the onboard reference;
        tick: the control period [s] (the reference's step).
    """

    stack: "GeometricStack | PidStack"
    gains: np.ndarray
    mass: float
    g: float
    dt: float
    inertia: np.ndarray
    gyroscopic: bool
    every: int
    outer_every: int
    reference: bool
    tick: float


class StackController:
    """The controller stage of a run with an onboard stack: the outer law's :class:`Setpoints`
    (its ``setpoints(t, state, delivery, position_gain)``, the stack's K_p given so that an
    acceleration demand can be sent as the position offset it makes) every ``outer`` ticks, the
    stack's wrench every ``every`` ticks, each held in between (a
    :class:`~mjquad.control.protocol.Controller`).

    ``reference``: the law flies an onboard reference instead of the sensed vehicle. Each vehicle
    keeps a double integrator ``(r, r')`` (started at its sensed position and velocity); the law
    gets the sensed rows with ``r, r'`` in place of the position and velocity, its setpoint becomes
    the reference's acceleration ``a = K_p (p_sp - r) + 2 sqrt(K_p) (v_sp - r') + a_sp`` (for a
    follower, whose velocity setpoint is its own, exactly the law's demand; a leader holding its
    station flies to it critically damped), held between the law's updates and integrated
    exactly every tick, and the stack tracks ``(r, r', a)``. Only the neighbours' states cross the
    network, as before; a vehicle's own deviation from its reference is the stack's to reject."""

    def __init__(self, outer, stack, control_rate: float, rate: float, outer_rate: float, reference: bool = False):
        if not callable(getattr(outer, "setpoints", None)) or _inherited_setpoints(type(outer)):
            raise ConfigError(f"flight_stack.kind: the controller {type(outer).__name__} has no setpoint form of its "
                              "own (a setpoints(t, state, delivery, position_gain) method beside its __call__); use "
                              "controller = 'thesis'")
        self.outer, self.stack, self.rate = outer, stack, float(control_rate)
        self.every, self.outer_every = int(round(control_rate / rate)), int(round(control_rate / outer_rate))
        self.setpoint: Setpoints | None = None
        self._held = None
        self.flies_reference = bool(reference)
        shape = tuple(stack.shape)
        self._ref = np.zeros((int(np.prod(shape)), 9))  # [r, r', a] a vehicle, with setpoints = "reference"
        self._views = tuple(self._ref[:, c:c + 3].reshape(shape + (3,)) for c in (0, 3, 6))
        self._started = False
        self._law_setpoint: Setpoints | None = None

    def arrays(self) -> StackArrays:
        """The stack's figures for a compiled tick (TypeError for a stack of another kind)."""
        st = self.stack
        if type(st) is PidStack:
            return StackArrays(st, st.table.copy(), st.mass, st.g, st.dt, np.zeros(3), False, self.every,
                               self.outer_every, self.flies_reference, 1.0 / self.rate)
        if not isinstance(st, GeometricStack):
            raise TypeError(f"StackController.arrays: a {type(st).__name__} has no compiled form")
        return StackArrays(st, st.table.copy(), st.mass, st.g, st.dt, st.inertia.copy(), bool(st.gains.gyroscopic),
                           self.every, self.outer_every, self.flies_reference, 1.0 / self.rate)

    @property
    def reference(self) -> tuple | None:
        """``(r, r', a)`` ``(..., N, 3)`` each (views of the reference's rows), with setpoints =
        "reference" once the first tick started it; else None."""
        return self._views if self._started else None

    def __call__(self, t: float, state: np.ndarray, delivery, body_rates: np.ndarray) -> Wrench:
        k = int(round(t * self.rate))
        law_tick = self.setpoint is None or k % self.outer_every == 0
        if self.flies_reference:
            self._fly_reference(t, state, delivery, law_tick)
        elif law_tick:
            self.setpoint = self.outer.setpoints(t, state, delivery, self.stack.position_gain)
        if self._held is None or k % self.every == 0:
            self._held = Wrench.of(*self.stack(state, body_rates, self.setpoint))
        return Wrench(self._held.actuators.copy())

    def _fly_reference(self, t: float, state: np.ndarray, delivery, law_tick: bool) -> None:
        """Advance the reference one tick under its held acceleration; on the law's ticks, the law on
        the reference rows gives the next acceleration; the stack's setpoint is the reference."""
        ref, (r, rd, a) = self._ref, self._views
        if not self._started:
            r[...], rd[...], a[...] = state[..., 0:3], state[..., 6:9], 0.0
            self._started = True
        else:
            reference_advance(ref, 1.0 / self.rate)
        if law_tick:
            rows = state.copy()
            rows[..., 0:3], rows[..., 6:9] = r, rd
            kp = np.asarray(self.stack.position_gain, dtype=float)
            sp = self.outer.setpoints(t, rows, delivery, kp)
            reference_demand(kp, setpoint_rows(sp, ref.shape[0]), ref)
            self._law_setpoint = sp
        sp = self._law_setpoint
        self.setpoint = Setpoints(r, rd, a, sp.yaw, sp.tracked)
