"""Gain design from the thesis LMIs: Theorem 1 (4.11), Theorem 2 (4.19) and the full-size (4.18).

Pure numpy + cvxpy (Clarabel); never imports mujoco.

Subsystems are chains of integrators (z: n = 2, x and y: n = 4) closed by a local gain ``l``
(:func:`place_local_gain`), so the error dynamics of follower ``i`` are (4.5)::

    e' = (A + B l) e + lambda_i B k e(t - tau)

with ``lambda_i`` an eigenvalue of L (4.6). Each LMI is built **once** as a DPP cvxpy problem whose
parameters are tau, 1/tau, theta_1..5, theta_i * lambda (one set per LMI), 1/gamma and s, and is
re-solved by changing their values (cached per subsystem size, theorem, number of agents and
method).

Feasibility test (:data:`STRICTNESS_MARGIN`). The strict LMIs are solved as::

    maximise t  subject to  H(tau) <= -t I,  P, Q, R >= t I,  t <= 1,  [trace X = n]

Theorem 1 is homogeneous in its unknowns (scaling all of them by c > 0 scales H by c), so
``trace X = n`` loses nothing (``X + X^T > 0`` on any feasible point, from H33) and fixes the scale
at which t is measured. Theorem 2 is not homogeneous (the fixed ``-1/gamma I`` and ``s I`` blocks),
so it gets no normalisation. A point is feasible when Clarabel says ``optimal`` **and**
``t* >= STRICTNESS_MARGIN`` **and** a numpy rebuild of every block matrix from the returned values
has a negative largest eigenvalue. The margin 1e-6 is chosen on numerical grounds only: it is 100
times Clarabel's feasibility and gap tolerances (1e-8), so a point accepted at that margin cannot be
a tolerance artefact and survives the numpy residual check, and it is small against t* at tau = 0
(order 1e-2 .. 1e-1 with the normalisation), so that near tau_max, where t* falls roughly linearly,
it moves tau_max by far less than the 1 ms resolution (tests check 1e-7 .. 1e-5 give the same
tau_max). A ``SolverError`` or an ``*_inaccurate`` status counts as infeasible and is reported as
such in :class:`SolveResult`.

The full-size LMI (4.18) keeps the whole fleet (all unknowns block diagonal ``I_{N-1} (x) .``, as
in the proof). For symmetric L it is equivalent to the two decomposed LMIs at the extreme
eigenvalues; it is also the only route when follower links are **directed** (non-symmetric L), which
goes beyond the thesis: the thesis's theorems assume symmetric L, but the proof of (4.18) never uses
the symmetry -- only the decomposition does. Note the printed decomposed (4.18) writes ``I_N`` in
the H11 Kronecker term; the blocks are (N-1)n square, so it is ``I_{N-1}`` here.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache
from typing import Any, Callable

import cvxpy as cp
import numpy as np

from mjquad.errors import ConfigError, DesignError, TopologyError, require_nonnegative, require_positive
from mjquad.gains import Gains, YAW_PD_THESIS
from mjquad.topology import Topology

SOLVER = "CLARABEL"  # pinned: every result is reproducible with this solver alone
STRICTNESS_MARGIN = 1e-6  # see the module docstring for why
TAU_RESOLUTION = 1e-3  # s: bisection grid of tau_max
POLES_Z = (0.0, -1.0)  # local poles of the z chain (5.1): l2 = [0, -1]
POLES_XY = (0.0, -1.0, -2.0, -3.0)  # local poles of the x, y chains: l4 = [0, -6, -11, -6]
THETA_DEFAULT = (1.0, 1.0, 1.0, 1.0, 1.0)
_TAU_START_MS = 1000  # first upper bracket of the bisection; doubled while feasible
_TAU_CEILING_MS = 64000  # give up doubling here (report tau_max >= ceiling)


# --------------------------------------------------------------------------- subsystems
def place_local_gain(poles) -> np.ndarray:
    """Row ``l`` with ``eig(A + B l) = poles`` for the chain of integrators of size ``len(poles)``.

    ``A + B l`` is a companion matrix whose last row is ``l``, so its characteristic polynomial is
    ``s^n - l[n-1] s^(n-1) - ... - l[0]``.
    """
    coeffs = np.real(np.poly(np.asarray(poles, dtype=complex)))  # s^n + c1 s^(n-1) + ... + cn
    return -coeffs[1:][::-1] + 0.0  # + 0.0: no negative zeros


def chain(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the n-th order integrator chain x1' = x2, ..., xn' = u."""
    return np.eye(n, k=1), np.eye(n)[:, [n - 1]]


@dataclasses.dataclass(frozen=True)
class Subsystem:
    """A chain of integrators with its local gain: the z chain (n = 2) or x, y chains (n = 4)."""

    name: str
    local_gain: tuple[float, ...]

    @property
    def n(self) -> int:
        return len(self.local_gain)

    def closed_loop(self) -> tuple[np.ndarray, np.ndarray]:
        """(A + B l, B)."""
        a, b = chain(self.n)
        return a + b @ np.asarray(self.local_gain)[None, :], b


Z = Subsystem("z", tuple(place_local_gain(POLES_Z)))
XY = Subsystem("xy", tuple(place_local_gain(POLES_XY)))


def _theta(theta) -> tuple[float, ...]:
    th = tuple(float(x) for x in np.asarray(theta, dtype=float).ravel())
    if len(th) != 5:
        raise ConfigError(f"theta = {theta!r}: expected 5 numbers theta_1..theta_5")
    for i, x in enumerate(th, 1):
        require_positive(f"theta_{i}", x)
    return th


# --------------------------------------------------------------------------- block matrices
def _h_lower(v: dict, p: dict, acl, b, lift: Callable, couple: Callable) -> dict:
    """Lower blocks of (4.11)/(4.18), generic over cvxpy expressions and numpy arrays.

    ``lift`` turns an n x n local term into its fleet form (identity for the decomposed LMIs,
    ``I_{N-1} (x) .`` for the full size); ``couple(i, M)`` is ``theta_i lambda M`` (decomposed) or
    ``theta_i L (x) M`` (full size), and ``couple(i, M, transpose=True)`` its ``L^T`` form.
    """
    X, Y, c, th = v["X"], v["Y"], p["c"], p["theta"]
    by, yb = b @ Y, Y.T @ b.T
    ax = acl @ X.T
    P11, P22, Q11, Q22, R11, R22 = (v[k] for k in ("P11", "P22", "Q11", "Q22", "R11", "R22"))
    N1, N2, N3, N4, N5 = (v[f"N{i}"] for i in range(1, 6))
    return {
        (0, 0): lift(c * Q11 + p["c_tau"] * R11 + N1 + N1.T + th[0] * (ax + ax.T)),
        (1, 0): lift(-N1.T + N2 + th[1] * ax) + couple(0, yb, True),
        (1, 1): lift(-c * Q11 - N2 - N2.T) + couple(1, by) + couple(1, yb, True),
        (2, 0): lift(c * P11 + N3 - th[0] * X + th[2] * ax),
        (2, 1): lift(-N3 - th[1] * X) + couple(2, by),
        (2, 2): lift(c * Q22 + p["c_tau"] * R22 - th[2] * (X.T + X)),
        (3, 0): lift(c * P22 + N4 + th[3] * ax),
        (3, 1): lift(-c * P22 - N4) + couple(3, by),
        (3, 2): lift(-th[3] * X.T),
        (3, 3): lift(-p["c_inv_tau"] * R11),
        (4, 0): lift(N5 - N1.T + th[4] * ax),
        (4, 1): lift(-N5 - N2.T) + couple(4, by),
        (4, 2): lift(-N3.T - th[4] * X.T),
        (4, 3): lift(-N4.T),
        (4, 4): lift(-N5 - p["c_inv_tau"] * R22 - N5.T),
    }


def _assemble(lower: dict, size: int, bmat, zeros) -> Any:
    """Symmetric block matrix from its lower blocks (each ``size`` square)."""
    rows = []
    for i in range(size):
        row = []
        for j in range(size):
            if (i, j) in lower:
                row.append(lower[(i, j)])
            elif (j, i) in lower:
                row.append(lower[(j, i)].T)
            else:
                row.append(zeros)
        rows.append(row)
    return bmat(rows)


def _theorem2_extend(lower: dict, v: dict, p: dict, lift: Callable, m: int, n: int, ones) -> dict:
    """(4.19): ``+ S`` on block (1,1) and a sixth block row ``[theta_i X, ..., -1/gamma I]``."""
    out = dict(lower)
    out[(0, 0)] = lower[(0, 0)] + lift(p["s"] * ones)
    for j in range(5):
        out[(5, j)] = lift(p["theta"][j] * v["X"])
    out[(5, 5)] = lift(-p["inv_gamma"] * ones)
    return out


# --------------------------------------------------------------------------- the cached problems
_SYM = ("P11", "P22", "Q11", "Q22", "R11", "R22")


def _variables(n: int) -> dict:
    v = {k: cp.Variable((n, n), symmetric=True, name=k) for k in _SYM}
    v.update({f"N{i}": cp.Variable((n, n), name=f"N{i}") for i in range(1, 6)})
    v["X"] = cp.Variable((n, n), name="X")  # full, "non-singular" (not symmetric)
    v["Y"] = cp.Variable((1, n), name="Y")
    return v


@dataclasses.dataclass(frozen=True)
class _Spec:
    """What identifies one cached problem."""

    n: int
    theorem: int
    n_agents: int
    method: str  # "decomposed" | "full"
    L: tuple | None = None  # full size only: the (N-1)^2 entries of L, row major


def _fleet_ops(spec: _Spec, p: dict, kron, eye):
    """(lift, couple-builders, block size m, number of LMIs) for one method."""
    n = spec.n
    if spec.method == "decomposed":
        lift = lambda m: m  # noqa: E731
        couples = []
        for j in range(2):
            thl = p["theta_lambda"][j]
            couples.append(lambda i, m, transpose=False, thl=thl: thl[i] * m)
        return lift, couples, n
    L = np.array(spec.L, dtype=float).reshape(spec.n_agents - 1, spec.n_agents - 1)
    ident = eye(spec.n_agents - 1)
    lift = lambda m: kron(ident, m)  # noqa: E731
    couple = lambda i, m, transpose=False: p["theta"][i] * kron(L.T if transpose else L, m)  # noqa: E731
    return lift, [couple], (spec.n_agents - 1) * n


def _block_matrices(spec: _Spec, v: dict, p: dict, backend: str) -> list:
    """Every LMI matrix of the problem (each must be < 0), in cvxpy or numpy."""
    acl, b = (Z if spec.n == 2 else XY).closed_loop() if spec.n in (2, 4) else _subsystem(spec.n).closed_loop()
    if backend == "cvxpy":
        kron, eye, bmat = cp.kron, np.eye, cp.bmat
    else:
        kron, eye, bmat = np.kron, np.eye, np.block
    lift, couples, m = _fleet_ops(spec, p, kron, eye)
    blocks = 6 if spec.theorem == 2 else 5
    out = []
    for couple in couples:
        lower = _h_lower(v, p, acl, b, lift, couple)
        if spec.theorem == 2:
            lower = _theorem2_extend(lower, v, p, lift, m, spec.n, np.eye(spec.n))
        out.append(_assemble(lower, blocks, bmat, np.zeros((m, m))))
    return out


def _subsystem(n: int) -> Subsystem:
    return Subsystem(f"chain{n}", tuple(place_local_gain(-np.arange(n, dtype=float))))


class _Lmi:
    """One DPP problem, built once and re-solved with new parameter values."""

    def __init__(self, spec: _Spec):
        self.spec = spec
        n = spec.n
        c = float(spec.n_agents - 2)
        self.params = {
            "tau": cp.Parameter(nonneg=True, name="tau"),
            "inv_tau": cp.Parameter(nonneg=True, name="inv_tau"),
            "theta": cp.Parameter(5, pos=True, name="theta"),
            "theta_lambda": [cp.Parameter(5, name=f"theta_lambda{j}") for j in range(2)],
            "inv_gamma": cp.Parameter(nonneg=True, name="inv_gamma"),
            "s": cp.Parameter(nonneg=True, name="s"),
        }
        p = self.params
        expr = {"c": c, "c_tau": c * p["tau"], "c_inv_tau": c * p["inv_tau"], **p}
        self.v = _variables(n)
        self.t = cp.Variable(name="t")
        cons = []
        for mat in _block_matrices(spec, self.v, expr, "cvxpy"):
            sym = (mat + mat.T) / 2  # symmetric by construction; say so to cvxpy
            cons.append(sym << -self.t * np.eye(sym.shape[0]))
        cons += [self.v[k] >> self.t * np.eye(n) for k in _SYM]
        cons.append(self.t <= 1.0)
        if spec.theorem == 1:
            cons.append(cp.trace(self.v["X"]) == n)  # homogeneous: fixes the scale of t
        self.problem = cp.Problem(cp.Maximize(self.t), cons)
        if not self.problem.is_dpp():  # pragma: no cover - guarded by a test
            raise AssertionError("LMI problem is not DPP")

    def set(self, tau: float, theta, lambdas, gamma: float | None, s: float | None) -> dict:
        th = np.asarray(theta, dtype=float)
        p = self.params
        p["tau"].value = tau
        p["inv_tau"].value = 1.0 / tau
        p["theta"].value = th
        lam = list(lambdas) if self.spec.method == "decomposed" else [0.0, 0.0]
        for j in range(2):
            p["theta_lambda"][j].value = th * lam[min(j, len(lam) - 1)]
        p["inv_gamma"].value = 0.0 if gamma is None else 1.0 / gamma
        p["s"].value = 0.0 if s is None else s
        c = float(self.spec.n_agents - 2)
        return {
            "c": c, "c_tau": c * tau, "c_inv_tau": c / tau, "tau": tau, "inv_tau": 1.0 / tau,
            "theta": th, "theta_lambda": [th * lam[0], th * lam[-1]],
            "inv_gamma": p["inv_gamma"].value, "s": p["s"].value,
        }


@lru_cache(maxsize=64)
def _lmi(spec: _Spec) -> _Lmi:
    return _Lmi(spec)
