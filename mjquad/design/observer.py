"""Observer gains from an LMI (beyond the thesis: its future-work item 3, output feedback).

Each vehicle measures its position only (motion capture, GNSS: ``[sensing]``'s noise, rate and
latency apply) and its attitude and body rates onboard (the IMU). Per world axis the translational
motion is the double integrator ``p'' = a`` with ``a = (T / m) R(eta) e3 - g e3`` known onboard (its
own commanded thrust, its sensed attitude), so a Luenberger observer

    p^' = v^ + l1 (y - p^),   v^' = a + l2 (y - p^)

has the error dynamics ``e' = (A - L C) e`` with ``A = [[0, 1], [0, 0]]``, ``C = [1, 0]``: they do
not depend on the network, the delay or the consensus law. The gain comes from the LMI region of
Chilali and Gahinet (IEEE TAC 41 (1996) 358-367) posed on the dual pair (A^T, C^T): find ``X > 0``
and ``Z`` with ``M = A^T X - C^T Z``::

    M + M^T + 2 alpha X < 0      every pole has Re s < -alpha   (the error decays at alpha)
    -(M + M^T) - 2 beta X < 0    every pole has Re s > -beta    (bounds the gain, so the noise)

then ``L = (Z X^-1)^T``. Checked by residuals: both matrices rebuilt in numpy from the returned X, Z
must have negative largest eigenvalues, and the poles of ``A - L C`` must lie in the strip.

Separation (why this observer uses no network messages). Each vehicle knows its own input exactly,
so its estimation error obeys ``e' = (A - L C) e`` whatever its neighbours send; a receiver uses the
neighbours' delayed *estimates*, so in the closed loop ``s^ = s - e`` enters the consensus error
dynamics only as an input that decays like the observer. The closed loop is block triangular: its
characteristic roots are those of the consensus loop (the thesis's Theorem 1 and the exact margin of
:mod:`mjquad.design.margin`, unchanged) and those of ``A - L C`` (delay-free). So the observer loop's
tau_max is Theorem 1's and its exact delay margin is the plain one's whenever the observer is
stable (:func:`observer_loop_margin`). A distributed observer fed by delayed neighbour messages is
needed only when vehicles measure *relative* positions; with absolute positions it could only put
the delay into the error dynamics.
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import numpy as np

from mjquad.core.errors import ConfigError, DesignError, require_positive

A = np.array([[0.0, 1.0], [0.0, 0.0]])
C = np.array([[1.0, 0.0]])
_EPS = 1e-6  # strictness margin of the LMIs, as in mjquad.design.lmi (homogeneous in X, Z)


@dataclasses.dataclass(frozen=True)
class ObserverGain:
    """``L = (l1, l2)`` [1/s, 1/s^2] of the position-velocity observer and what it guarantees."""

    l1: float
    l2: float
    decay: float  # alpha [1/s]: every pole has Re s < -alpha
    bandwidth: float  # beta [1/s]: every pole has Re s > -beta
    poles: tuple[complex, ...]
    max_eig: float  # largest eigenvalue of the rebuilt LMI matrices (< 0)

    def as_dict(self) -> dict:
        return {"l1": self.l1, "l2": self.l2, "decay": self.decay, "bandwidth": self.bandwidth,
                "poles": [[p.real, p.imag] for p in self.poles], "max_eig": self.max_eig}


def _matrices(x: np.ndarray, z: np.ndarray, alpha: float, beta: float) -> list[np.ndarray]:
    m = A.T @ x - C.T @ z
    return [m + m.T + 2 * alpha * x, -(m + m.T) - 2 * beta * x, -x]


@lru_cache(maxsize=32)
def design_observer(decay: float, bandwidth: float) -> ObserverGain:
    """Observer gains whose poles lie in ``-bandwidth < Re s < -decay`` (module docstring)."""
    import cvxpy as cp

    from mjquad.design.lmi import SOLVER, SOLVER_OPTIONS

    alpha = require_positive("observer.decay", decay, "1/s")
    beta = require_positive("observer.bandwidth", bandwidth, "1/s")
    if not beta > alpha:
        raise ConfigError(f"observer.bandwidth = {bandwidth!r}: expected a rate above observer.decay = {decay!r} 1/s")
    x = cp.Variable((2, 2), symmetric=True)
    z = cp.Variable((1, 2))
    cons = [(mat + mat.T) / 2 << -_EPS * np.eye(2) for mat in _matrices(x, z, alpha, beta)]
    # the centre of the strip: the most robust point, and a unique one (a feasibility problem alone
    # returns whichever interior point the solver stops at)
    centre = (alpha + beta) / 2
    m = A.T @ x - C.T @ z
    prob = cp.Problem(cp.Minimize(cp.norm(m + m.T + 2 * centre * x, "fro")), cons + [cp.trace(x) == 1.0])
    try:
        prob.solve(solver=SOLVER, **SOLVER_OPTIONS)
    except cp.SolverError as exc:
        raise DesignError(f"observer LMI (decay {alpha:g}, bandwidth {beta:g} 1/s): solver error: {exc}") from None
    if prob.status != "optimal":
        raise DesignError(f"observer LMI (decay {alpha:g}, bandwidth {beta:g} 1/s): {prob.status}")
    xv, zv = np.asarray(x.value, dtype=float), np.asarray(z.value, dtype=float)
    worst = max(float(np.linalg.eigvalsh((mm + mm.T) / 2).max()) for mm in _matrices(xv, zv, alpha, beta))
    gain = (zv @ np.linalg.inv(xv)).T[:, 0]  # L = (Z X^-1)^T
    poles = np.linalg.eigvals(A - np.outer(gain, C[0]))
    if not (worst < 0 and np.all(poles.real < -alpha) and np.all(poles.real > -beta)):
        raise DesignError(f"observer LMI (decay {alpha:g}, bandwidth {beta:g} 1/s): the returned point fails the "
                          f"residual check (largest eigenvalue {worst:.3g}, poles {np.round(poles, 6).tolist()})")
    poles = tuple(sorted((complex(p) for p in poles), key=lambda p: (p.real, p.imag)))
    return ObserverGain(float(gain[0]), float(gain[1]), alpha, beta, poles, worst)


def observer_loop_margin(topology, gains, observer: ObserverGain, motor_tau: float = 0.0):
    """The exact delay margin [s] of the consensus loop flown on the observer's estimates: the plain
    loop's (separation, module docstring), or 0.0 when the observer itself is unstable."""
    from mjquad.design import margin

    plain = margin.delay_margin(topology, gains, motor_tau)
    stable = all(p.real < 0 for p in observer.poles)
    return plain.margin if stable else 0.0, plain
