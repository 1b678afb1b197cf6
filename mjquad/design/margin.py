"""Exact delay margin of a gain set (beyond the thesis, which has only the LMI's sufficient bound).

For each eigenvalue lambda of L (4.6) the error dynamics of a subsystem are the single-input loop::

    e' = (A + B l) e + lambda B k e(t - tau)

With ``A + B l`` in companion form its characteristic function is ``d(s) - q(s) exp(-s tau)``,
``d(s) = s^n - l[n-1] s^(n-1) - ... - l[0]`` and ``q(s) = lambda (k[n-1] s^(n-1) + ... + k[0])``.
A root sits on the imaginary axis at ``s = j w`` exactly when ``|d(jw)| = |q(jw)|`` (a crossover of
the loop ``q/d``; real roots of the polynomial ``F(w) = |d(jw)|^2 - |q(jw)|^2``) and
``w tau = arg(q(jw) / d(jw)) mod 2 pi``. The crossing is destabilising when ``w F'(w) > 0``
(Cooke and van den Driessche's criterion, derived for complex coefficients too, so directed graphs
with complex lambda work). If the loop is stable at tau = 0, the smallest such tau is the exact delay
margin. Later crossings are followed to report stability switches (a band of larger delays that is
stable again).

Actuator lag (beyond the thesis; ``motor_tau = S`` [s], 0 = the ideal actuator above): a
first-order lag in front of each chain's input, from the vehicle's thrust and torque lag,
linearised at hover:

- z: ``z_dd = (T/m) cos(phi) cos(theta) - g``; with the lagged thrust ``T_a`` (``S T_a' = T - T_a``)
  and the decoupling (5.2), ``a = T_a/m - g`` near level flight gives ``z_dd = a``, ``S a' = u'_1 - a``.
- x (y alike): ``x_dd = g tan(theta)`` at hover thrust; a thrust deviation enters multiplied by the
  tilt (second order at hover), so the thrust lag drops out of the x, y chains. The torque lag
  gives ``theta_dd = c`` with ``S c' = u3 - c``, and (5.4) linearised is ``u3 = u'_3 / g``; with
  ``v = g tan(theta) ~ g theta`` the fourth-order chain becomes ``x^(4) = v_dd = b``,
  ``S b' = u'_3 - b`` (``b = g c``): its input is lagged the same way.

Both chains therefore get ``d_S(s) = (S s + 1) s^n - l(s) = S s^(n+1) + d(s)``, ``q(s)`` unchanged
(the whole input, local and network parts, passes through the actuator). ``S = 0`` takes the code
path above unchanged (same bits). In rotor mode the lag acts per rotor; with equal spin-up and
spin-down constants and a linear mixer, a per-rotor lag is the same first-order lag on
``[T, tau_B]``, so the analysis holds there too. Separate up/down constants are not linear and not
covered; neither is the sample-and-hold of the control rate (about half a control period of extra
delay).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjquad.control.gains import Gains
from mjquad.core.errors import TopologyError, require_nonnegative
from mjquad.network.topology import Topology

_REAL_TOL = 1e-7  # |imag| / max(1, |w|) under which a root of F counts as real
_SWITCH_EVENTS = 400  # crossing events followed after the margin to look for stability switches
MARGIN_MAX_AGENTS = 1000  # every eigenvalue (dense eigvals of the N-1 square L) and 2 loops each


@dataclasses.dataclass(frozen=True)
class EigenMargin:
    """Delay margin of one loop (one eigenvalue lambda of L).

    Attributes:
        eigenvalue: lambda (complex when L is not symmetric).
        margin: smallest delay [s] putting a root on the imaginary axis; 0.0 when unstable at
            tau = 0; ``inf`` when stable for every delay.
        omega: crossover frequency [rad/s] at the margin (nan if none).
        stable_at_zero: all roots of ``d - q`` in the open left half plane.
        stable_again_at: the smallest delay [s] above the margin at which the loop is stable again
            (a stability switch), or None if none is found among the next crossings.
        crossovers: every crossover frequency [rad/s] of ``|q/d| = 1``.
    """

    eigenvalue: complex
    margin: float
    omega: float
    stable_at_zero: bool
    stable_again_at: float | None
    crossovers: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class SubsystemMargin:
    """The smallest margin over every eigenvalue of L for one subsystem (``"z"`` or ``"xy"``)."""

    subsystem: str
    margin: float
    omega: float
    critical_eigenvalue: complex
    stable_at_zero: bool
    stability_switches: bool
    loops: tuple[EigenMargin, ...]


@dataclasses.dataclass(frozen=True)
class MarginResult:
    """Exact delay margin of a gain set on a fleet [s]: the minimum over z and x, y."""

    topology: str
    gains: str
    z: SubsystemMargin
    xy: SubsystemMargin
    motor_tau: float = 0.0  # first-order actuator lag [s] the margin was computed with

    @property
    def margin(self) -> float:
        return min(self.z.margin, self.xy.margin)

    def as_dict(self) -> dict:
        def num(x):
            return None if not math.isfinite(x) else float(x)

        return {
            "margin": num(self.margin),
            "margin_z": num(self.z.margin),
            "margin_xy": num(self.xy.margin),
            "omega_z": num(self.z.omega),
            "omega_xy": num(self.xy.omega),
            "stable_at_zero": self.z.stable_at_zero and self.xy.stable_at_zero,
            "stability_switches": self.z.stability_switches or self.xy.stability_switches,
            "topology": self.topology,
            "gains": self.gains,
            "motor_tau": float(self.motor_tau),
        }


def characteristic(local_gain, k, lam, motor_tau: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(d, q) coefficient arrays in s, highest power first; ``d_S = S s^(n+1) + d`` with a lag S."""
    d = np.concatenate([[1.0], -np.asarray(local_gain, dtype=float)[::-1]]).astype(complex)
    q = lam * np.asarray(k, dtype=float)[::-1].astype(complex)
    if motor_tau > 0:  # S = 0 keeps the degree-n d exactly (a leading zero would change np.roots)
        d = np.concatenate([[complex(motor_tau)], d])
    return d, q


def _in_jw(p: np.ndarray) -> np.ndarray:
    """Coefficients in w of p(jw) (highest first)."""
    deg = len(p) - 1
    return p * (1j ** np.arange(deg, -1, -1))


def _crossovers(d: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Real w != 0 with |d(jw)| = |q(jw)|, polished by Newton steps on F(w)."""
    dw, qw = _in_jw(d), _in_jw(q)
    f = np.real(np.polysub(np.polymul(dw, np.conj(dw)), np.polymul(qw, np.conj(qw))))
    df = np.polyder(f)
    out = []
    for r in np.roots(f):
        if abs(r.imag) > _REAL_TOL * max(1.0, abs(r)) or abs(r.real) < 1e-12:
            continue
        w = r.real
        for _ in range(3):  # Newton polish: np.roots is only accurate to ~sqrt(eps) on double roots
            slope = np.polyval(df, w)
            if slope == 0:
                break
            w -= np.polyval(f, w) / slope
        out.append(w)
    return np.array(sorted(set(out)))


def _events(d, q, omegas) -> list[tuple[float, int, float]]:
    """(tau, direction, w): the delays at which a root crosses at jw, direction +1 rightwards."""
    dw, qw = _in_jw(d), _in_jw(q)
    fprime = np.polyder(np.real(np.polysub(np.polymul(dw, np.conj(dw)), np.polymul(qw, np.conj(qw)))))
    events = []
    for w in omegas:
        phase = np.angle(np.polyval(q, 1j * w) / np.polyval(d, 1j * w)) * np.sign(w)
        tau0 = (phase % (2 * math.pi)) / abs(w)
        period = 2 * math.pi / abs(w)
        direction = 1 if w * np.polyval(fprime, w) > 0 else -1
        events += [(tau0 + m * period, direction, abs(w)) for m in range(_SWITCH_EVENTS)]
    return sorted(events)


def loop_margin(local_gain, k, lam: complex, motor_tau: float = 0.0) -> EigenMargin:
    """Exact delay margin [s] of ``e' = (A + B l) e + lam B k e(t - tau)``, the input behind a
    first-order lag of ``motor_tau`` [s] (0: none)."""
    d, q = characteristic(local_gain, k, lam, require_nonnegative("motor_tau", motor_tau, "s"))
    return quasi_margin(d, q, lam)


def quasi_margin(d: np.ndarray, q: np.ndarray, lam: complex) -> EigenMargin:
    """Exact delay margin [s] of the characteristic function ``d(s) - q(s) exp(-s tau)``
    (coefficients highest first), the loop of eigenvalue ``lam``."""
    roots0 = np.roots(np.polysub(d, q))
    unstable0 = int(np.sum(roots0.real >= 0))
    omegas = _crossovers(d, q)
    events = _events(d, q, omegas)
    cross = tuple(float(abs(w)) for w in omegas)
    if unstable0:
        return EigenMargin(complex(lam), 0.0, math.nan, False, _first_stable(events, unstable0), cross)
    if not events:
        return EigenMargin(complex(lam), math.inf, math.nan, True, None, cross)
    tau_c, _, w_c = events[0]
    return EigenMargin(complex(lam), float(tau_c), float(w_c), True, _first_stable(events, 0), cross)


def _first_stable(events, unstable: int) -> float | None:
    """First delay after the loop has lost stability at which no root is in the right half plane."""
    lost = unstable > 0
    for tau, direction, _ in events:
        unstable += direction
        if unstable > 0:
            lost = True
        elif lost and unstable <= 0:
            return float(tau)
    return None


def subsystem_margin(name: str, local_gain, k, eigenvalues, motor_tau: float = 0.0) -> SubsystemMargin:
    """Minimum over all eigenvalues of L of the loop margins of one subsystem."""
    loops = tuple(loop_margin(local_gain, k, lam, motor_tau) for lam in eigenvalues)
    worst = min(loops, key=lambda m: m.margin)
    return SubsystemMargin(
        name,
        worst.margin,
        worst.omega,
        worst.eigenvalue,
        all(m.stable_at_zero for m in loops),
        any(m.stable_again_at is not None for m in loops),
        loops,
    )


def loop_eigenvalues(topology: Topology) -> np.ndarray:
    """Every eigenvalue of L (4.6), real where its imaginary part is below 1e-12, in a fixed order
    (same input, same bits): one error loop each."""
    lam = np.linalg.eigvals(topology.thesis_L)
    lam = np.where(np.abs(lam.imag) < 1e-12, lam.real, lam)
    return lam[np.lexsort((lam.imag, lam.real))]


def delay_margin(topology: Topology, gains: Gains, motor_tau: float = 0.0) -> MarginResult:
    """Exact delay margin [s] of ``gains`` on ``topology`` (every eigenvalue of L, not only extremes),
    with a first-order actuator lag of ``motor_tau`` [s] in front of every chain (0: ideal actuators).

    Unlike the LMIs (affine in lambda, so the two extremes suffice), the loop margin is not monotone
    in lambda: the minimum needs every eigenvalue, here from a dense eigensolver, and one loop
    analysis per eigenvalue and subsystem. Refused above :data:`MARGIN_MAX_AGENTS` agents with a
    one-line error (``mjquad taumax``, extreme eigenvalues only, has no such limit).
    """
    motor_tau = require_nonnegative("motor_tau", motor_tau, "s")
    if topology.n_agents > MARGIN_MAX_AGENTS:
        raise TopologyError(
            f"topology {topology.name}: {topology.n_agents} agents; the exact delay margin needs every eigenvalue "
            f"of L (dense, one loop each) and is computed only up to {MARGIN_MAX_AGENTS} agents; "
            "use 'mjquad taumax' (extreme eigenvalues only) for larger fleets"
        )
    lam = loop_eigenvalues(topology)
    z = subsystem_margin("z", gains.l2, gains.k2, lam, motor_tau)
    xy = subsystem_margin("xy", gains.l4, gains.k4, lam, motor_tau)
    return MarginResult(topology.name, gains.name, z, xy, motor_tau)


# -- the margin of the whole loop: the law as an outer loop over an onboard stack ------------------
def stack_transfer(stack, inertia, motor_tau: float, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """``(N, D)``: the linearised transfer N/D from an outer law's acceleration demand to the
    vehicle's acceleration along ``axis`` (0 x, 1 y, 2 z) through a geometric stack
    (:mod:`mjquad.control.flight`, its gains ``stack``) at hover, the demand sent as the position
    setpoint ``p + a / K_p`` (the stack's position PID then gives ``a (K_p s + K_i) / (K_p s)``).

    x and y: the desired force is realised by the pitch (x) or roll (y) attitude PID, ``J' s^2 theta
    = -K_R (theta - theta_d) - K_w s theta - (K_I / s) (theta - theta_d)`` with ``J' = J + K_d``
    (the rate derivative) and the torque behind the motor lag; ``a = g theta``. z: the thrust is the
    desired force, behind the motor lag. The outer rate's sample-and-hold is not in it."""
    kp, ki = float(stack.position[axis]), float(stack.integral[axis])
    # (K_p s + K_i) / (K_p s); without an integral exactly 1 (no common root at s = 0)
    pid = (np.array([kp, ki]), np.array([kp, 0.0])) if ki else (np.array([1.0]), np.array([1.0]))
    lag = np.array([float(motor_tau), 1.0]) if motor_tau > 0 else np.array([1.0])
    if axis == 2:
        return pid[0], np.polymul(pid[1], lag)
    a = 1 - axis  # x is pitch (about y), y is roll (about x)
    j = float(inertia[a]) + float(stack.rate_derivative[a])
    k_r, k_w, k_i = float(stack.attitude[a]), float(stack.rate[a]), float(stack.attitude_integral[a])
    if k_i:  # (K_R s + K_I) / (J' s^3 (S s + 1) + K_w s^2 + K_R s + K_I)
        num, den = [k_r, k_i], np.polyadd(np.polymul(lag, [j, 0.0, 0.0, 0.0]), [k_w, k_r, k_i])
    else:  # the same over s: K_R / (J' s^2 (S s + 1) + K_w s + K_R)
        num, den = [k_r], np.polyadd(np.polymul(lag, [j, 0.0, 0.0]), [k_w, k_r])
    return np.polymul(pid[0], num), np.polymul(pid[1], den)


def cascade_margin(topology: Topology, gains: Gains, stack, inertia, motor_tau: float = 0.0) -> dict:
    """Exact delay margin [s] of the thesis law's setpoint form (``ThesisController.setpoints``:
    the z chain's law ``a = l_2 [p, v] - k_2 sum ...`` on every axis) over the stack: per axis and
    eigenvalue of L, ``d = s^2 D - N l(s)``, ``q = lam N k(s)`` with the stack's transfer N/D
    (:func:`stack_transfer`); the minimum over x, y and z. Returns ``{"margin", "axis", "x", "y",
    "z"}`` ([s]; each axis its SubsystemMargin)."""
    require_nonnegative("motor_tau", motor_tau, "s")
    lam = loop_eigenvalues(topology)
    l = np.asarray(gains.l2, dtype=float)[::-1]
    k = np.asarray(gains.k2, dtype=float)[::-1]
    out = {}
    for axis, name in enumerate("xyz"):
        n, den = stack_transfer(stack, inertia, motor_tau, axis)
        d = np.polysub(np.polymul([1.0, 0.0, 0.0], den), np.polymul(n, l)).astype(complex)
        loops = tuple(quasi_margin(d, lm * np.polymul(n, k).astype(complex), lm) for lm in lam)
        worst = min(loops, key=lambda m: m.margin)
        out[name] = SubsystemMargin(name, worst.margin, worst.omega, worst.eigenvalue,
                                    all(m.stable_at_zero for m in loops),
                                    any(m.stable_again_at is not None for m in loops), loops)
    axis = min("xyz", key=lambda a: out[a].margin)
    return {"margin": out[axis].margin, "axis": axis, **out}
