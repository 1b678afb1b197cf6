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
def stack_transfer(stack, inertia, motor_tau: float, axis: int, mass: float | None = None,
                   g: float = 9.8, drag: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``(N, D)``: the linearised transfer N/D from an outer law's acceleration demand to the
    vehicle's acceleration along ``axis`` (0 x, 1 y, 2 z) through a geometric stack
    (:mod:`mjquad.control.flight`, its gains ``stack``) at hover, the demand sent as the position
    setpoint ``p + a / K_p`` (the stack's position PID then gives ``a (K_p s + K_i) / (K_p s)``).

    x and y: the desired force is realised by the pitch (x) or roll (y) attitude PID, ``J' s^2 theta
    = -K_R (theta - theta_d) - K_w s theta - (K_I / s) (theta - theta_d)`` with ``J' = J + K_d``
    (the rate derivative) and the torque behind the motor lag; ``a = g theta``. z: the thrust is the
    desired force, behind the motor lag. The outer rate's sample-and-hold is not in it.

    The firmware's PID cascade (a ``PidGains``; ``mass`` [kg] and ``g`` [m/s^2] needed): see
    :func:`_pid_transfer`; ``drag`` [1/s] is the vehicle's linear drag, which its velocity loop
    sees in position mode (the geometric stacks' transfer does not depend on it)."""
    if getattr(stack, "position_rate", None) is not None:  # a flight.PidGains
        if mass is None:
            raise ValueError("stack_transfer: the pid stack's transfer needs the vehicle's mass")
        return _pid_transfer(stack, inertia, motor_tau, axis, float(mass), float(g), float(drag))
    kp, ki = float(stack.position[axis]), float(stack.integral[axis])
    # (K_p s + K_i) / (K_p s); without an integral exactly 1 (no common root at s = 0)
    pid = (np.array([kp, ki]), np.array([kp, 0.0])) if ki else (np.array([1.0]), np.array([1.0]))
    hn, hd = _attitude_loop(stack, inertia, motor_tau, axis)
    return np.polymul(pid[0], hn), np.polymul(pid[1], hd)


def _attitude_loop(stack, inertia, motor_tau: float, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """``(hn, hd)``: a geometric stack's realisation H of a demanded acceleration along ``axis`` at
    hover, behind the motor lag S. z: ``1 / (S s + 1)``. x and y: the pitch or roll PID,
    ``(K_R s + K_I) / (J' s^3 (S s + 1) + K_w s^2 + K_R s + K_I)`` with ``J' = J + K_d``, and
    without an integral the same over s."""
    lag = np.array([float(motor_tau), 1.0]) if motor_tau > 0 else np.array([1.0])
    if axis == 2:
        return np.array([1.0]), lag
    a = 1 - axis  # x is pitch (about y), y is roll (about x)
    j = float(inertia[a]) + float(stack.rate_derivative[a])
    k_r, k_w, k_i = float(stack.attitude[a]), float(stack.rate[a]), float(stack.attitude_integral[a])
    if k_i:
        return np.array([k_r, k_i]), np.polyadd(np.polymul(lag, [j, 0.0, 0.0, 0.0]), [k_w, k_r, k_i])
    return np.array([k_r]), np.polyadd(np.polymul(lag, [j, 0.0, 0.0]), [k_w, k_r])


def _s_stripped(*polys) -> tuple:
    """The polynomials with the factors of s they all share divided out (a root at s = 0 that a
    cascade's integrals put in every term is not a root of the loop)."""
    polys = [np.trim_zeros(np.atleast_1d(np.asarray(p)), "f") for p in polys]
    while any(p.size for p in polys) and all(p.size == 0 or (p.size > 1 and p[-1] == 0) for p in polys):
        polys = [p[:-1] for p in polys]
    return tuple(polys)


def _pi(kp: float, ki: float) -> tuple[np.ndarray, np.ndarray]:
    """kp + ki / s as (numerator, denominator)."""
    return (np.array([kp, ki]), np.array([1.0, 0.0])) if ki else (np.array([kp]), np.array([1.0]))


def _pid_inner(gains, inertia, lag: np.ndarray, axis: int, mass: float, g: float):
    """``(c, an, ad)``: the pid stack's acceleration per unit of its velocity PID's output ``c`` and
    the loop ``an / ad`` from that output to its realisation (x, y: the demanded tilt to the tilt
    through the attitude and rate PIDs; z: the thrust through the motor lag); see :func:`_pid_transfer`."""
    if axis == 2:
        return 1000.0 * gains.newton_per_pwm / mass, np.array([1.0]), lag
    a = 1 - axis  # x is pitch (about y), y is roll (about x)
    b = np.degrees(1.0) * gains.torque_per_cmd[a] / float(inertia[a])
    rn, rd = _pi(gains.rate.kp[a], gains.rate.ki[a])
    kn, kd_ = _pi(gains.attitude.kp[a], gains.attitude.ki[a])
    s2 = np.array([1.0, 0.0, 0.0])
    # over rd kd_: s^2 (S s + 1) rd kd_ + b K_rd s^2 rd kd_ + b rn s kd_ + b rn kn
    common = np.polymul(rd, kd_)
    ad = np.polyadd(np.polyadd(np.polymul(np.polymul(s2, lag), common), b * gains.rate.kd[a] * np.polymul(s2, common)),
                    np.polyadd(b * np.polymul(np.polymul(rn, [1.0, 0.0]), kd_), b * np.polymul(rn, kn)))
    return g * np.pi / 180.0, b * np.polymul(rn, kn), ad


def _pid_transfer(gains, inertia, motor_tau: float, axis: int, mass: float, g: float, drag: float = 0.0):
    """The firmware's PID cascade at hover (:class:`mjquad.control.flight.PidStack`, in its units:
    degrees, PWM, motor commands), the demand sent as ``p + a / K_p`` with the vehicle's velocity.
    With the position PI P(s), the velocity PI V(s), the output's acceleration per unit c (g pi /
    180 per degree of tilt; 1000 N/PWM / m on z) and the inner loop A(s) from the demanded tilt
    to the tilt (z: the motor lag alone), the velocity setpoint fed forward (``velocity_feedforward``):

        s^2 X = c A V (P a / K_p + s X - s X)   so   acc / a = c A V P / K_p;

    the firmware's position mode, which drops it: s^2 X = c A V (P a / K_p - s X) - d s X with
    the vehicle's linear drag d, so that (s^2 + d s) X = N/D a with
    N/D = (s + d) c A V P / (K_p (s + d + c A V)).

    x and y: the attitude PI (K_a) and the rate PID (K_r, its derivative K_rd on the measured
    rate) over ``J s^2 theta (S s + 1) = b cmd`` (b: N m per motor command over J, in degrees):
    A = b R K_a / (s^2 (S s + 1) + b K_rd s^2 + b R s + b R K_a) with R, K_a the PIs."""
    lag = np.array([float(motor_tau), 1.0]) if motor_tau > 0 else np.array([1.0])
    kpe = float(gains.position_gain(mass, g)[axis])
    (pn, pd) = _pi(gains.position.kp[axis], gains.position.ki[axis])
    (vn, vd) = _pi(gains.velocity.kp[axis], gains.velocity.ki[axis])
    c, an, ad = _pid_inner(gains, inertia, lag, axis, mass, g)
    if gains.velocity_feedforward:  # the velocity setpoint (the vehicle's own) cancels the -s X: acc / a = c A V P / K_p
        return _s_stripped(c * np.polymul(an, np.polymul(vn, pn)), kpe * np.polymul(ad, np.polymul(vd, pd)))
    # (s + d) c (an/ad)(vn/vd)(pn/pd) / (K_p (s + d + c (an/ad)(vn/vd))) = (s + d) c an vn pn / (K_p pd ((s + d) ad vd + c an vn))
    sd = np.array([1.0, drag])
    num = c * np.polymul(np.polymul(sd, an), np.polymul(vn, pn))
    den = kpe * np.polymul(pd, np.polyadd(np.polymul(np.polymul(sd, ad), vd), c * np.polymul(an, vn)))
    return _s_stripped(num, den)


def cascade_margin(topology: Topology, gains: Gains, stack, inertia, motor_tau: float = 0.0, mass: float | None = None,
                   g: float = 9.8, drag=(0.0, 0.0, 0.0)) -> dict:
    """Exact delay margin [s] of the thesis law's setpoint form (``ThesisController.setpoints``:
    the z chain's law ``a = l_2 [p, v] - k_2 sum ...`` on every axis) over the stack: per axis and
    eigenvalue of L, ``d = s^2 D - N l(s)``, ``q = lam N k(s)`` with the stack's transfer N/D
    (:func:`stack_transfer`); the minimum over x, y and z; ``drag`` (3,) [1/s]: a linear drag per
    axis, ``d = (s^2 + drag s) D - N l``. Returns ``{"margin", "axis", "x", "y",
    "z"}`` ([s]; each axis its SubsystemMargin)."""
    require_nonnegative("motor_tau", motor_tau, "s")
    lam = loop_eigenvalues(topology)
    l = np.asarray(gains.l2, dtype=float)[::-1]
    k = np.asarray(gains.k2, dtype=float)[::-1]
    out = {}
    for axis, name in enumerate("xyz"):
        n, den = stack_transfer(stack, inertia, motor_tau, axis, mass, g, float(drag[axis]))
        d, q = _s_stripped(np.polysub(np.polymul([1.0, float(drag[axis]), 0.0], den), np.polymul(n, l)), np.polymul(n, k))
        loops = tuple(quasi_margin(d.astype(complex), lm * q.astype(complex), lm) for lm in lam)
        worst = min(loops, key=lambda m: m.margin)
        out[name] = SubsystemMargin(name, worst.margin, worst.omega, worst.eigenvalue,
                                    all(m.stable_at_zero for m in loops),
                                    any(m.stable_again_at is not None for m in loops), loops)
    axis = min("xyz", key=lambda a: out[a].margin)
    return {"margin": out[axis].margin, "axis": axis, **out}


# -- the outer loop's sample-and-hold: the whole loop as a sampled-data system ---------------------
SAMPLED_STEPS = 60  # scan steps per continuous margin: the spectral radius is smooth in the delay
SAMPLED_MAX_PERIODS = 300  # the delay in outer periods the sampled analysis reaches (its matrices grow with it)


def setpoint_response(stack, inertia, motor_tau: float, axis: int, mass: float | None = None,
                      g: float = 9.8, drag: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(N_p, N_v, D)``: the stack's closed loop at hover along ``axis`` from its position and
    velocity setpoints to the vehicle's position, ``X = (N_p p_sp + N_v v_sp) / D``, each setpoint
    as the stack holds it (:func:`stack_transfer` is this loop with ``p_sp = p + a / K_p`` and
    ``v_sp = v`` kept up continuously).

    Geometric: ``s^2 X = H (K_v (v_sp - s X) + (K_p + K_i / s)(p_sp - X))`` with H the attitude
    loop (z: the motor lag). pid: ``s^2 X = c A V (P (p_sp - X) + f v_sp - s X)`` (f: the velocity
    feedforward; :func:`_pid_transfer` names the rest). ``drag`` [1/s]: a linear drag ``-drag s X``
    on the vehicle's acceleration (the rotors' H-force at hover: :func:`mjquad.vehicles.aero.hover_damping`)."""
    if getattr(stack, "position_rate", None) is not None:
        if mass is None:
            raise ValueError("setpoint_response: the pid stack's loop needs the vehicle's mass")
        return _pid_setpoint_response(stack, inertia, motor_tau, axis, float(mass), float(g), float(drag))
    kp, kv, ki = float(stack.position[axis]), float(stack.velocity[axis]), float(stack.integral[axis])
    hn, hd = _attitude_loop(stack, inertia, motor_tau, axis)
    # times s hd: s^3 hd X = hn (kv s v_sp + (kp s + ki)(p_sp - X) - kv s^2 X)
    den = np.polyadd(np.polymul([1.0, float(drag), 0.0, 0.0], hd), np.polymul(hn, [kv, kp, ki]))
    return _s_stripped(np.polymul(hn, [kp, ki]), np.polymul(hn, [kv, 0.0]), den)


def _pid_setpoint_response(gains, inertia, motor_tau, axis, mass, g, drag):
    lag = np.array([float(motor_tau), 1.0]) if motor_tau > 0 else np.array([1.0])
    (pn, pd), (vn, vd) = (_pi(gains.position.kp[axis], gains.position.ki[axis]),
                          _pi(gains.velocity.kp[axis], gains.velocity.ki[axis]))
    c, an, ad = _pid_inner(gains, inertia, lag, axis, mass, g)
    # times ad vd pd: s^2 ad vd pd X = c an vn (pn (p_sp - X) + pd f v_sp - pd s X)
    cav = c * np.polymul(an, vn)
    den = np.polyadd(np.polymul([1.0, drag, 0.0], np.polymul(ad, np.polymul(vd, pd))),
                     np.polymul(cav, np.polyadd(pn, np.polymul([1.0, 0.0], pd))))
    f = 1.0 if gains.velocity_feedforward else 0.0
    return _s_stripped(np.polymul(cav, pn), f * np.polymul(cav, pd), den)


def _observable(n_p: np.ndarray, n_v: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A realisation (A, B, C) of ``X = (n_p u_1 + n_v u_2) / den`` in observable canonical form
    (x_1 = X) with outputs [X, s X]; both transfers must have a relative degree of at least 2."""
    den = np.trim_zeros(np.asarray(den, dtype=float), "f")
    n = den.size - 1
    a = den[1:] / den[0]
    b = np.zeros((n, 2))
    for col, num in enumerate((n_p, n_v)):
        num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f") / den[0]
        if num.size >= n:
            raise ValueError("setpoint loop: a transfer of relative degree below 2 (its velocity is not a state)")
        b[n - num.size:, col] = num
    A = np.zeros((n, n))
    A[:, 0] = -a
    A[:-1, 1:] = np.eye(n - 1)
    C = np.zeros((2, n))
    C[0, 0] = 1.0
    C[1, 0], C[1, 1] = -a[0], 1.0  # s x_1 = -a_1 x_1 + x_2 (+ b_1 u, and b_1 = 0)
    return A, b, C


def _zoh(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """(exp(A t), int_0^t exp(A s) ds B): the state and the held input's effect after t seconds."""
    from scipy.linalg import expm

    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = A * t, B * t
    e = expm(big)
    return e[:n, :n], e[:n, n:]


class _SampledLoop:
    """One axis and eigenvalue lambda of the law's setpoint form at the outer period T over the
    stack: at t_k = k T the law reads its own [X, V] and the delayed ones (t_k - tau), sends
    ``p_sp = X + (l [X, V] + lambda k [X, V](t_k - tau)) / K_p`` and ``v_sp = V`` (lambda as in
    :func:`loop_eigenvalues`, the sign of :func:`cascade_margin`'s ``q``), and the stack holds them
    until t_{k+1}."""

    def __init__(self, response, kp: float, l, k, lam: complex, period: float):
        A, B, C = _observable(*response)
        self.A, self.B, self.T = A, B, float(period)
        phi, gamma = _zoh(A, B, self.T)
        e = np.array([[1.0 + l[0] / kp, l[1] / kp], [0.0, 1.0]])  # u_k = E C x_k + e_1 eta_k
        self.EC, self.kC = e @ C, np.asarray(k, dtype=float) @ C
        self.local = phi + gamma @ self.EC
        self.inject = gamma[:, 0]
        self.c = complex(lam) / kp  # eta_k = c w_{k-d}

    def matrix(self, tau: float) -> np.ndarray:
        """The closed loop's transition over one period at delay ``tau`` > 0, on the state [x_k,
        w_{k-1}, ..., w_{k-d}]: w_j = k . [X, V](t_j + r), d = ceil(tau / T), r = d T - tau, so
        that the law's delayed term at t_k is c w_{k-d}."""
        d = max(1, math.ceil(tau / self.T - 1e-12))
        r = d * self.T - tau
        n = self.A.shape[0]
        phi_r, gamma_r = _zoh(self.A, self.B, r) if r > 0 else (np.eye(n), np.zeros_like(self.B))
        m = np.zeros((n + d, n + d), dtype=complex)
        m[:n, :n] = self.local
        m[:n, -1] = self.inject * self.c
        m[n, :n] = self.kC @ (phi_r + gamma_r @ self.EC)
        m[n, -1] += (self.kC @ gamma_r[:, 0]) * self.c
        if d > 1:
            m[n + 1:, n:-1] = np.eye(d - 1)
        return m

    def radius(self, tau: float) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.matrix(tau)))))


def sampled_margin(loops, tau_max: float, step: float) -> float:
    """The smallest delay [s] at which one of the sampled ``loops`` (one axis's, an eigenvalue of L
    each) reaches a spectral radius of 1: scanned from ``step`` in steps of ``step``, then bisected
    to 1e-9 s; 0 when unstable at the first point, inf when stable up to ``tau_max``. A band of
    instability narrower than ``step`` can be stepped over."""
    def unstable(tau):
        return any(loop.radius(tau) >= 1.0 for loop in loops)

    if unstable(step):
        return 0.0
    tau = step
    while tau < tau_max:
        hi = min(tau + step, tau_max)
        if unstable(hi):
            lo = tau
            while hi - lo > 1e-9:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if not unstable(mid) else (lo, mid)
            return hi
        tau = hi
    return math.inf


def sampled_cascade_margin(topology: Topology, gains: Gains, stack, inertia, motor_tau: float, outer_rate: float,
                           mass: float | None = None, g: float = 9.8, drag=(0.0, 0.0, 0.0)) -> dict:
    """The whole loop's delay margin [s] with the law's sample-and-hold at ``outer_rate`` [Hz]
    (:class:`_SampledLoop` per axis and eigenvalue of L; the stack's own loops continuous). The
    scan runs to three times the continuous margin (:func:`cascade_margin`, which it approaches as
    the outer rate grows). Returns ``{"margin", "axis", "x", "y", "z", "continuous"}`` ([s]; an axis
    stable beyond the analysis's reach, ``SAMPLED_MAX_PERIODS`` periods or 3 times its continuous
    margin, is None: its margin is above that of the axis named; ValueError when every axis is)."""
    require_nonnegative("motor_tau", motor_tau, "s")
    if not (isinstance(outer_rate, (int, float)) and 0.0 < outer_rate < math.inf):
        raise ValueError(f"outer_rate = {outer_rate!r}: expected a rate > 0 [Hz]")
    cont = cascade_margin(topology, gains, stack, inertia, motor_tau, mass, g, drag)
    lam = loop_eigenvalues(topology)
    kps = stack.position_gain(mass, g) if getattr(stack, "position_rate", None) is not None else stack.position
    l, k = np.asarray(gains.l2, dtype=float), np.asarray(gains.k2, dtype=float)
    out = {}
    for axis, name in enumerate("xyz"):
        response = setpoint_response(stack, inertia, motor_tau, axis, mass, g, float(drag[axis]))
        c = cont[name].margin
        reach = SAMPLED_MAX_PERIODS / outer_rate
        step = c / SAMPLED_STEPS if math.isfinite(c) else 0.5 / outer_rate
        loops = [_SampledLoop(response, float(kps[axis]), l, k, lm, 1.0 / outer_rate) for lm in lam]
        top = min(reach, 3.0 * c) if math.isfinite(c) else reach
        found = sampled_margin(loops, top, step)
        out[name] = found if math.isfinite(found) else None  # stable as far as the analysis reaches
        beyond = top
    if all(out[a] is None for a in "xyz"):
        raise ValueError(f"outer_rate = {outer_rate:g} Hz: every loop keeps its stability up to {beyond:.3g} s "
                         f"({SAMPLED_MAX_PERIODS} outer periods or 3 times the continuous margin), as far as the "
                         "sampled analysis reaches: the hold is a small part of such a delay (the continuous margin "
                         "applies)")
    axis = min((a for a in "xyz" if out[a] is not None), key=lambda a: out[a])
    return {"margin": out[axis], "axis": axis, **out, "continuous": cont}
