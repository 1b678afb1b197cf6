"""Gains tuned on the exact delay margin (beyond the thesis: Theorem 1's tau_max is sufficient only).

Theorem 1's gains are one feasible point of a conservative LMI (case d: tau_max 0.999 s, exact
margin of the same gains 2.45 s). :func:`tune` searches the law's own gain structure (the network
gains ``k2`` of the z chain and ``k4`` of the x, y chains; the local gains ``l`` and the yaw PD stay
the thesis's) for the gains with the largest exact margin (:mod:`mjquad.design.margin`) that decay
at least as fast as the LMI design at the operating delay, or (``objective="decay"``) the fastest
decay that keeps at least the LMI design's margin. It starts from the LMI design, so the tuned
gains are never worse than it on either criterion.

Decay rate. The follower error of subsystem s at eigenvalue lambda of L obeys the retarded loop
``e' = (A + B l) e + lambda B k e(t - tau)`` (behind a first-order lag when ``motor_tau`` > 0), whose
characteristic function is ``d(s) - q(s) exp(-s tau)``. Its rightmost root is found by the
Chebyshev discretisation of the infinitesimal generator (Breda, Maset and Vermiglio, SIAM J. Sci.
Comput. 27 (2005) 482-495, the method of TRACE-DDE and DDE-BIFTOOL), then polished by Newton steps
on the characteristic function itself. The fleet's decay rate is minus the largest real part over
every eigenvalue of L and both subsystems [1/s].

Search: Nelder-Mead (scipy) over ``k / k_lmi`` per subsystem (the subsystems are decoupled: the
fleet's margin and decay are the minimum over them), the constraint as an extreme barrier, three
rounds restarted from the best point with shrinking simplices. No random numbers: same input, same
gains.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjquad.control.gains import Gains
from mjquad.core.errors import ConfigError, require_nonnegative, require_positive
from mjquad.design import margin as margin_mod
from mjquad.network.topology import Topology

OBJECTIVES = ("margin", "decay")
NODES = 16  # Chebyshev nodes of the generator's discretisation (rightmost roots converge spectrally)
_CANDIDATES = 4  # rightmost discretised roots polished by Newton
_NEWTON_STEPS = 12
_ROUNDS = (0.3, 0.08, 0.02)  # relative simplex sizes of the three Nelder-Mead rounds
_MAX_EVALS = 300  # per round and subsystem


# --------------------------------------------------------------------------- rightmost roots
def _cheb(m: int) -> np.ndarray:
    """The differentiation matrix on the Chebyshev extremal nodes x_i = cos(i pi / m) of [-1, 1]
    (Trefethen, Spectral Methods in MATLAB, cheb.m)."""
    x = np.cos(np.pi * np.arange(m + 1) / m)
    c = np.ones(m + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** np.arange(m + 1)
    dx = x[:, None] - x[None, :]
    d = np.outer(c, 1.0 / c) / (dx + np.eye(m + 1))
    d -= np.diag(d.sum(axis=1))
    return d


def _loop_matrices(d: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A0, A1) of ``x' = A0 x + A1 x(t - tau)`` whose characteristic function is ``d - q e^{-s tau}``
    (companion form of d, made monic; q of lower degree)."""
    lead = complex(d[0])
    d, q = np.asarray(d, dtype=complex) / lead, np.asarray(q, dtype=complex) / lead
    m = len(d) - 1
    a0 = np.eye(m, k=1, dtype=complex)
    a0[-1] = -d[1:][::-1]
    a1 = np.zeros((m, m), dtype=complex)
    qq = np.zeros(m, dtype=complex)
    qq[m - len(q):] = q
    a1[-1] = qq[::-1]
    return a0, a1


def rightmost_root(d: np.ndarray, q: np.ndarray, tau: float, nodes: int = NODES) -> complex:
    """The rightmost root of ``d(s) - q(s) exp(-s tau)`` (coefficients highest power first)."""
    d = np.asarray(d, dtype=complex)
    q = np.asarray(q, dtype=complex)
    if tau == 0.0:
        roots = np.roots(np.polysub(d, q))
        return complex(roots[np.argmax(roots.real)])
    a0, a1 = _loop_matrices(d, q)
    n = a0.shape[0]
    dm = _cheb(nodes)
    real = not (np.any(a0.imag) or np.any(a1.imag))
    a0, a1 = (a0.real, a1.real) if real else (a0, a1)  # real loops (symmetric L): a real, faster eig
    gen = np.kron(dm * (2.0 / tau), np.eye(n)).astype(a0.dtype)  # theta = tau (x - 1) / 2: 0 (x = 1) to -tau
    gen[:n] = 0.0
    gen[:n, :n] = a0  # phi'(0) = A0 phi(0) + A1 phi(-tau): the DDE on the first block row
    gen[:n, -n:] += a1
    eig = np.linalg.eigvals(gen)
    best = None
    dd, dq = np.polyder(d), np.polyder(q)
    for s in eig[np.argsort(-eig.real)][:_CANDIDATES]:
        for _ in range(_NEWTON_STEPS):
            e = np.exp(-s * tau)
            f = np.polyval(d, s) - np.polyval(q, s) * e
            fp = np.polyval(dd, s) - (np.polyval(dq, s) - tau * np.polyval(q, s)) * e
            if fp == 0:
                break
            step = f / fp
            s = s - step
            if abs(step) <= 1e-13 * max(1.0, abs(s)):
                break
        e = np.exp(-s * tau)
        scale = max(abs(np.polyval(d, s)), abs(np.polyval(q, s) * e), 1.0)
        if np.isfinite(s) and abs(np.polyval(d, s) - np.polyval(q, s) * e) <= 1e-8 * scale:
            if best is None or s.real > best.real:
                best = complex(s)
    if best is None:  # no candidate polished: the discretisation's own estimate
        best = complex(eig[np.argmax(eig.real)])
    return best


def abscissa(local_gain, k, eigenvalues, tau: float, motor_tau: float = 0.0) -> float:
    """Largest real part of the characteristic roots of one subsystem over every eigenvalue [1/s]."""
    return max(rightmost_root(*margin_mod.characteristic(local_gain, k, lam, motor_tau), tau).real for lam in eigenvalues)


# --------------------------------------------------------------------------- the search
@dataclasses.dataclass(frozen=True)
class Assessment:
    """One gain set on one fleet: exact margin [s] and decay rate [1/s] at the operating delay."""

    gains: Gains
    margin: float
    margin_z: float
    margin_xy: float
    decay: float  # -(largest real part of any root) at the operating delay
    decay_z: float
    decay_xy: float

    def as_dict(self) -> dict:
        num = lambda x: float(x) if math.isfinite(x) else None  # noqa: E731
        return {"gains": {"k2": list(self.gains.k2), "k4": list(self.gains.k4)}, "margin": num(self.margin),
                "margin_z": num(self.margin_z), "margin_xy": num(self.margin_xy), "decay": num(self.decay),
                "decay_z": num(self.decay_z), "decay_xy": num(self.decay_xy)}


def assess(topology: Topology, gains: Gains, tau: float, motor_tau: float = 0.0) -> Assessment:
    """Exact margin and decay rate at delay ``tau`` [s] of ``gains`` on ``topology``."""
    lam = margin_mod.loop_eigenvalues(topology)
    m = margin_mod.delay_margin(topology, gains, motor_tau)
    dz = -abscissa(gains.l2, gains.k2, lam, tau, motor_tau)
    dxy = -abscissa(gains.l4, gains.k4, lam, tau, motor_tau)
    return Assessment(gains, m.margin, m.z.margin, m.xy.margin, min(dz, dxy), dz, dxy)


def _subsystem_search(local_gain, k0, lam, tau, motor_tau, objective, bound) -> tuple[float, ...]:
    """Best k of one subsystem: the largest margin with decay >= bound ("margin"), or the fastest
    decay with margin >= bound ("decay")."""
    from scipy.optimize import minimize

    k0 = np.asarray(k0, dtype=float)

    def measures(k):
        m = min(margin_mod.loop_margin(local_gain, k, x, motor_tau).margin for x in lam)
        return m, -abscissa(local_gain, k, lam, tau, motor_tau)

    def cost(x):
        k = x * k0
        m, dec = measures(k)
        if not (m > 0 and math.isfinite(dec)):
            return 1e6
        if objective == "margin":
            return -m if dec >= bound else 1e3 + (bound - dec)
        return -dec if m >= bound else 1e3 + (bound - m)

    best_x, best_f = np.ones_like(k0), cost(np.ones_like(k0))
    for size in _ROUNDS:
        simplex = np.vstack([best_x] + [best_x + size * np.eye(len(k0))[i] for i in range(len(k0))])
        r = minimize(cost, best_x, method="Nelder-Mead",
                     options={"initial_simplex": simplex, "maxfev": _MAX_EVALS, "xatol": 1e-4, "fatol": 1e-6})
        if r.fun < best_f:
            best_x, best_f = np.asarray(r.x, dtype=float), float(r.fun)
    return tuple(float(v) for v in best_x * k0)


@dataclasses.dataclass(frozen=True)
class TuneResult:
    """Tuned gains beside the LMI design they started from."""

    topology: str
    objective: str
    tau: float  # operating (and LMI design) delay [s]
    motor_tau: float
    constraint: float  # decay >= this [1/s] (objective margin) or margin >= this [s] (objective decay)
    lmi: Assessment
    lmi_tau_max: float
    tuned: Assessment

    def as_dict(self) -> dict:
        return {"topology": self.topology, "objective": self.objective, "tau": self.tau,
                "motor_tau": self.motor_tau, "constraint": self.constraint,
                "tuned": self.tuned.as_dict(), "lmi": {**self.lmi.as_dict(), "tau_max": self.lmi_tau_max}}


def tune(topology: Topology, tau: float, *, objective: str = "margin", motor_tau: float = 0.0,
         min_decay: float | None = None, min_margin: float | None = None) -> TuneResult:
    """Gains with the largest exact margin (or fastest decay), started from Theorem 1's design at
    ``tau`` [s]. The constraint defaults to the LMI design's own decay rate at ``tau`` (objective
    ``margin``) or its exact margin (``decay``); ``min_decay`` [1/s] / ``min_margin`` [s] set it."""
    from mjquad.design import lmi

    if objective not in OBJECTIVES:
        raise ConfigError(f"--objective {objective!r}: expected one of {', '.join(OBJECTIVES)}")
    require_positive("--tau", tau, "s")
    motor_tau = require_nonnegative("--motor-tau", motor_tau, "s")
    if min_decay is not None and objective != "margin" or min_margin is not None and objective != "decay":
        raise ConfigError("--min-decay goes with --objective margin, --min-margin with --objective decay")
    if min_decay is not None:
        require_positive("--min-decay", min_decay, "1/s")
    if min_margin is not None:
        require_positive("--min-margin", min_margin, "s")
    g0 = lmi.design_gains(topology, tau)
    base = assess(topology, g0, tau, motor_tau)
    if objective == "margin":
        bound = base.decay if min_decay is None else float(min_decay)
    else:
        bound = base.margin if min_margin is None else float(min_margin)
    lam = margin_mod.loop_eigenvalues(topology)
    k2 = _subsystem_search(g0.l2, g0.k2, lam, tau, motor_tau, objective, bound)
    k4 = _subsystem_search(g0.l4, g0.k4, lam, tau, motor_tau, objective, bound)
    prov = {"source": "mjquad tune", "objective": objective, "tau": tau, "motor_tau": motor_tau,
            "constraint": bound, "topology": topology.name}
    tuned = assess(topology, Gains(k2, k4, l2=g0.l2, l4=g0.l4, yaw_pd=g0.yaw_pd, name="tuned", provenance=prov),
                   tau, motor_tau)
    tm = lmi.tau_max(topology).tau_max
    return TuneResult(topology.name, objective, float(tau), motor_tau, float(bound), base, float(tm), tuned)

