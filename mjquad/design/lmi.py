"""Gain design from the thesis LMIs: Theorem 1 (4.11), Theorem 2 (4.19) and the full-size (4.18).

Pure numpy + cvxpy (Clarabel); never imports mujoco.

Subsystems are chains of integrators (z: n = 2, x and y: n = 4) closed by a local gain ``l``
(:func:`place_local_gain`), so the error dynamics of follower ``i`` are (4.5)::

    e' = (A + B l) e + lambda_i B k e(t - tau)

with ``lambda_i`` an eigenvalue of L (4.6). Each LMI is built **once** as a DPP cvxpy problem whose
parameters are tau, 1/tau, theta_1..5, theta_i * lambda (one set per LMI), 1/gamma and s, and is
re-solved by changing their values (cached per subsystem size, theorem, number of agents and
method).

Feasibility test (:data:`STRICTNESS_MARGIN` = eps). Each strict LMI is solved as the feasibility
problem ``H(tau) <= -eps I`` (every LMI matrix) and ``P, Q, R >= eps I``. A point is feasible when
Clarabel says ``optimal`` **and** a numpy rebuild of every block matrix from the returned values
has a negative largest eigenvalue (and P, Q, R a positive smallest one). A ``SolverError`` (Clarabel
stalls on most infeasible points) or an ``*_inaccurate`` status counts as infeasible, and the
reason is kept in :class:`SolveResult`.

Why eps = 1e-6, on numerical grounds only: Theorem 1 is homogeneous in its unknowns (scaling all of
them by c > 0 scales every matrix by c), so in exact arithmetic any eps > 0 gives the same feasible
set of tau; eps only sets the scale of the returned point, which grows like eps / (distance to the
boundary). It must sit well above Clarabel's tolerances (1e-8 feasibility and gap), so that an
accepted point is strict beyond solver noise and survives the residual check: 100 times. And it
should be small, so that near tau_max the solution stays well scaled (case e, 1 ms below tau_max:
largest |X| about 1e2 with 1e-6, 1e5 with 1e-3). A test checks that 1e-7 and 1e-5 give the same
tau_max to 1 ms. Theorem 2 is not homogeneous (its fixed ``s I`` and ``-1/gamma I`` blocks), where
eps is a real but negligible tightening against s and 1/gamma.

The full-size LMI (4.18) keeps the whole fleet (all unknowns block diagonal ``I_{N-1} (x) .``, as
in the proof). For symmetric L it is equivalent to the two decomposed LMIs at the extreme
eigenvalues; it is also the only route when follower links are **directed** (non-symmetric L), which
goes beyond the thesis: the thesis's theorems assume symmetric L, but the proof of (4.18) never uses
the symmetry -- only the decomposition does. Note the printed decomposed (4.18) writes ``I_N`` in
the H11 Kronecker term; the blocks are (N-1)n square, so it is ``I_{N-1}`` here. The full size is
dense in the fleet (its LMI is 5(N-1)n square) and refused above :data:`FULL_MAX_AGENTS` agents.

Why the two extreme eigenvalues suffice (large fleets). Every decomposed LMI matrix is affine in
lambda (lambda enters only through ``theta_i lambda``), with the unknowns shared by all followers.
So if ``H(lambda_1) < 0`` and ``H(lambda_{N-1}) < 0`` for one set of unknowns, then for any lambda
between, ``H(lambda) = t H(lambda_1) + (1 - t) H(lambda_{N-1}) < 0`` too: feasibility at the two
extremes is feasibility at every eigenvalue. tau_max therefore needs only
:meth:`Topology.extreme_eigenvalues` (closed form for rings, sparse ``eigsh`` otherwise), never an
N x N matrix; the LMI's size does not grow with N (N enters as the constant N - 2). ``eigenvalues =
"all"`` (:func:`tau_max`) poses one LMI per distinct eigenvalue instead, as a check of this
(tests/test_design.py: equal to 1 ms on cases a-k and ring:4-10).

Large rings, measured: tau_max falls like 1/N (about 5.6 / N s: ring:20 239 ms, ring:200 27 ms,
ring:1000 5 ms for z), so from a few thousand agents it is below the 1 ms grid and reported as 0
(ring:100000: 0, in about 3 s). Above about 300 agents Clarabel starts to fail on the x, y LMI
(solver errors at some tau below feasible ones: ring:400 fails at 2 ms, solves at 5 ms), so the
search's single fall-off assumption breaks there; every reported tau_max is still a solved point
that passed the residual check (feasible), but it may not be the largest.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from functools import lru_cache
from typing import Any, Callable

import cvxpy as cp
import numpy as np

from mjquad.core.errors import ConfigError, DesignError, TopologyError, require_nonnegative, require_positive
from mjquad.control.gains import Gains, YAW_PD_THESIS
from mjquad.network.topology import Topology

SOLVER = "CLARABEL"  # pinned: every result is reproducible with this solver alone
# Same input, same bits: no reuse of a previous solve's solver object (cvxpy's warm start updates it
# in place, which made the answer depend on the history), one thread (no parallel reductions).
SOLVER_OPTIONS = {"max_threads": 1}
STRICTNESS_MARGIN = 1e-6  # see the module docstring for why
TAU_RESOLUTION = 1e-3  # s: bisection grid of tau_max
_PER_S = 1000  # grid points per second; ms / 1000 is the correctly rounded float, ms * 1e-3 is not
POLES_Z = (0.0, -1.0)  # local poles of the z chain (5.1): l2 = [0, -1]
POLES_XY = (0.0, -1.0, -2.0, -3.0)  # local poles of the x, y chains: l4 = [0, -6, -11, -6]
THETA_DEFAULT = (1.0, 1.0, 1.0, 1.0, 1.0)
_TAU_START_MS = 1000  # first upper bracket of the bisection; doubled while feasible
_TAU_CEILING_MS = 64000  # give up doubling here (report tau_max >= ceiling)
FULL_MAX_AGENTS = 100  # full-size (4.18): a 5(N-1)n square dense LMI, (N-1)^2 blocks
EIGENVALUE_SETS = ("extreme", "all")  # which eigenvalues of L the decomposed LMIs are posed at
_DISTINCT_TOL = 1e-9  # eigenvalues closer than this (relative) count as one (eigenvalues="all")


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


def _loss_extend(lower: dict, v: dict, p: dict, lift: Callable, b, ones) -> dict:
    """Packet loss (:mod:`mjquad.design.loss`): ``+ mu a_bar^2 c I`` on the derivative block (2, 2)
    and a last block row for the staleness ``Delta``: ``[theta_i (B Y)^T ..., -mu I]``."""
    out = dict(lower)
    out[(2, 2)] = lower[(2, 2)] + lift(v["mu"] * p["loss_gain"] * ones)
    row = max(i for i, _ in lower) + 1
    yb = v["Y"].T @ b.T
    for j in range(5):
        out[(row, j)] = lift(p["theta"][j] * yb)
    out[(row, row)] = lift(-v["mu"] * ones)
    return out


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


def _variables(n: int, loss: bool = False) -> dict:
    v = {k: cp.Variable((n, n), symmetric=True, name=k) for k in _SYM}
    if loss:
        v["mu"] = cp.Variable(nonneg=True, name="mu")  # the S-procedure multiplier of the loss bound
    v.update({f"N{i}": cp.Variable((n, n), name=f"N{i}") for i in range(1, 6)})
    v["X"] = cp.Variable((n, n), name="X")  # full, "non-singular" (not symmetric)
    v["Y"] = cp.Variable((1, n), name="Y")
    return v


@dataclasses.dataclass(frozen=True)
class _Spec:
    """What identifies one cached problem."""

    local_gain: tuple[float, ...]
    theorem: int
    n_agents: int
    method: str  # "decomposed" | "full"
    L: tuple | None = None  # full size only: the (N-1)^2 entries of L, row major
    n_lambdas: int = 2  # decomposed only: one LMI per eigenvalue (2: the extremes)
    loss: bool = False  # the packet-loss block (mjquad.design.loss)
    fixed: bool = False  # the gain is given (Y = k X^T): a certificate for it, not a design

    @property
    def n(self) -> int:
        return len(self.local_gain)


def _fleet_ops(spec: _Spec, p: dict, kron, bmat):
    """(lift, couple-builders, block size m, number of LMIs) for one method."""
    n = spec.n
    if spec.method == "decomposed":
        lift = lambda m: m  # noqa: E731
        couples = []
        for j in range(spec.n_lambdas):
            thl = p["theta_lambda"][j]
            couples.append(lambda i, m, transpose=False, thl=thl: thl[i] * m)
        return lift, couples, n
    L = np.array(spec.L, dtype=float).reshape(spec.n_agents - 1, spec.n_agents - 1)
    m_agents = spec.n_agents - 1
    zero = np.zeros((n, n))

    def lift(m):  # I_{N-1} (x) m, as a block diagonal: cvxpy's kron of a parametrised term is not DPP
        return bmat([[m if i == j else zero for j in range(m_agents)] for i in range(m_agents)])

    couple = lambda i, m, transpose=False: p["theta"][i] * kron(L.T if transpose else L, m)  # noqa: E731
    return lift, [couple], (spec.n_agents - 1) * n


def _block_matrices(spec: _Spec, v: dict, p: dict, backend: str) -> list:
    """Every LMI matrix of the problem (each must be < 0), in cvxpy or numpy."""
    acl, b = Subsystem("", spec.local_gain).closed_loop()
    if backend == "cvxpy":
        kron, bmat = cp.kron, cp.bmat
    else:
        kron, bmat = np.kron, np.block
    lift, couples, m = _fleet_ops(spec, p, kron, bmat)
    blocks = (6 if spec.theorem == 2 else 5) + (1 if spec.loss else 0)
    out = []
    for couple in couples:
        lower = _h_lower(v, p, acl, b, lift, couple)
        if spec.theorem == 2:
            lower = _theorem2_extend(lower, v, p, lift, m, spec.n, np.eye(spec.n))
        if spec.loss:
            lower = _loss_extend(lower, v, p, lift, b, np.eye(spec.n))
        out.append(_assemble(lower, blocks, bmat, np.zeros((m, m))))
    return out


class _Lmi:
    """One DPP problem, built once and re-solved with new parameter values."""

    def __init__(self, spec: _Spec):
        self.spec = spec
        n = spec.n
        c = float(spec.n_agents - 2)
        p = {
            "tau": cp.Parameter(nonneg=True, name="tau"),
            "inv_tau": cp.Parameter(nonneg=True, name="inv_tau"),
            "theta": cp.Parameter(5, pos=True, name="theta"),
            "theta_lambda": [cp.Parameter(5, name=f"theta_lambda{j}") for j in range(spec.n_lambdas)],
            "inv_gamma": cp.Parameter(nonneg=True, name="inv_gamma"),
            "s": cp.Parameter(nonneg=True, name="s"),
            "margin": cp.Parameter(nonneg=True, name="margin"),
            "loss_gain": cp.Parameter(nonneg=True, name="loss_gain"),
        }
        if spec.fixed:
            p["k_fixed"] = cp.Parameter((1, n), name="k_fixed")
        self.params = p
        self.v = _variables(n, spec.loss)
        expr = {**p, "c": c, "c_tau": c * p["tau"], "c_inv_tau": c * p["inv_tau"]}
        cons = []
        for mat in _block_matrices(spec, self.v, expr, "cvxpy"):
            sym = (mat + mat.T) / 2  # symmetric by construction; say so to cvxpy
            cons.append(sym << -p["margin"] * np.eye(sym.shape[0]))
        cons += [self.v[k] >> p["margin"] * np.eye(n) for k in _SYM]
        if spec.loss:
            cons.append(self.v["mu"] >= p["margin"])
        if spec.fixed:
            cons.append(self.v["Y"] == p["k_fixed"] @ self.v["X"].T)
        self.problem = cp.Problem(cp.Minimize(0), cons)

    def values(self, tau, theta, lambdas, gamma, s, margin, loss_gain=0.0, k_fixed=None) -> dict:
        """Numeric parameter values; also sets the cvxpy parameters."""
        th = np.asarray(theta, dtype=float)
        k = self.spec.n_lambdas
        lam = (list(lambdas) * k)[:k] if self.spec.method == "decomposed" else [0.0] * k
        num = {
            "tau": tau, "inv_tau": 1.0 / tau, "theta": th, "theta_lambda": [th * x for x in lam],
            "inv_gamma": 0.0 if gamma is None else 1.0 / gamma, "s": 0.0 if s is None else s, "margin": margin,
            "loss_gain": float(loss_gain),
        }
        if self.spec.fixed:
            num["k_fixed"] = np.asarray(k_fixed, dtype=float).reshape(1, -1)
        for key, par in self.params.items():
            if key == "theta_lambda":
                for j in range(k):
                    par[j].value = num[key][j]
            else:
                par.value = num[key]
        c = float(self.spec.n_agents - 2)
        return {**num, "c": c, "c_tau": c * tau, "c_inv_tau": c / tau}

    def numeric_blocks(self, num: dict) -> list[np.ndarray]:
        """The LMI matrices rebuilt in numpy from the solver's values (for the residual check)."""
        v = {k: np.asarray(x.value, dtype=float) for k, x in self.v.items()}
        if self.spec.fixed:  # the given gain exactly, not the solver's Y: the certificate is for k itself
            v["Y"] = num["k_fixed"] @ v["X"].T
        return _block_matrices(self.spec, v, num, "numpy")


@lru_cache(maxsize=128)
def _lmi(spec: _Spec) -> _Lmi:
    return _Lmi(spec)


# --------------------------------------------------------------------------- one solve
@dataclasses.dataclass(frozen=True)
class SolveResult:
    """The outcome of one LMI feasibility problem.

    Attributes:
        feasible: status ``optimal`` and the numpy residual check passed.
        status: cvxpy status, or ``"solver_error"``.
        reason: empty when feasible; else why not (infeasible, inaccurate, solver error, residual).
        max_eig: largest eigenvalue over all LMI matrices rebuilt in numpy (must be < 0); nan if
            the solver returned no point.
        k: the network gain ``Y (X^T)^-1`` (row, length n), or None.
    """

    feasible: bool
    status: str
    reason: str
    max_eig: float
    k: tuple[float, ...] | None


def _check(lmi: _Lmi, num: dict) -> tuple[float, str]:
    """Largest eigenvalue of every LMI (negated for the positive-definite unknowns)."""
    worst = -math.inf
    for mat in lmi.numeric_blocks(num):
        worst = max(worst, float(np.linalg.eigvalsh((mat + mat.T) / 2)[-1]))
    for key in _SYM:
        worst = max(worst, -float(np.linalg.eigvalsh(np.asarray(lmi.v[key].value))[0]))
    if "mu" in lmi.v:
        worst = max(worst, -float(lmi.v["mu"].value))
    return worst, ("" if worst < 0 else f"residual check failed (largest eigenvalue {worst:.3g} >= 0)")


def _solve(lmi: _Lmi, num: dict) -> SolveResult:
    try:
        with warnings.catch_warnings():  # an inaccurate status is reported in the result instead
            warnings.simplefilter("ignore", UserWarning)
            lmi.problem.solve(solver=SOLVER, warm_start=False, **SOLVER_OPTIONS)
    except cp.SolverError:
        return SolveResult(False, "solver_error", "solver error (counted as infeasible)", math.nan, None)
    status = str(lmi.problem.status)
    if status != cp.OPTIMAL:
        why = "inaccurate solution (counted as infeasible)" if "inaccurate" in status else status
        return SolveResult(False, status, why, math.nan, None)
    worst, why = _check(lmi, num)
    if why:
        return SolveResult(False, status, why, worst, None)
    X, Y = (np.asarray(lmi.v[k].value, dtype=float) for k in ("X", "Y"))
    k = np.linalg.solve(X, Y.T).ravel()  # k = Y X^-T, i.e. k^T = X^-1 Y^T
    return SolveResult(True, status, "", worst, tuple(float(x) for x in k))


# --------------------------------------------------------------------------- problems of a fleet
METHODS = ("decomposed", "full")


def _as_topology(topology) -> Topology:
    if isinstance(topology, Topology):
        return topology
    from mjquad.network.topology import resolve

    return resolve(topology)


def _method(top: Topology, method: str) -> str:
    if method == "auto":
        return "decomposed" if top.followers_undirected else "full"
    if method not in METHODS:
        raise ConfigError(f"method = {method!r}: expected one of {', '.join(METHODS)}")
    if method == "decomposed" and not top.followers_undirected:
        raise TopologyError(
            f"topology {top.name}: follower links are directed (L not symmetric), so the decomposed "
            "LMIs do not apply; use --method full"
        )
    return method


def _spec(top: Topology, local_gain: tuple, theorem: int, method: str, n_lambdas: int = 2, loss: bool = False,
          fixed: bool = False) -> _Spec:
    if top.n_agents < 3:
        raise DesignError(
            f"topology {top.name}: {top.n_agents} agents; the LMIs need N >= 3 (their blocks scale with N - 2)"
        )
    if method == "full" and top.n_agents > FULL_MAX_AGENTS:
        raise TopologyError(
            f"topology {top.name}: {top.n_agents} agents; the full-size LMI (4.18) is dense in the fleet and "
            f"posed only up to {FULL_MAX_AGENTS} agents; for symmetric follower links use --method decomposed"
        )
    L = tuple(float(x) for x in top.thesis_L.ravel()) if method == "full" else None
    return _Spec(tuple(local_gain), theorem, top.n_agents, method, L, n_lambdas, loss, fixed)


def distinct_eigenvalues(top: Topology) -> tuple[float, ...]:
    """Every distinct eigenvalue of L, ascending (dense: small fleets; ``eigenvalues="all"``)."""
    lam = np.asarray(top.eigenvalues(), dtype=float)
    keep = np.concatenate([[True], np.diff(lam) > _DISTINCT_TOL * np.maximum(1.0, np.abs(lam[1:]))])
    return tuple(float(x) for x in lam[keep])


def reported_eigenvalues(top: Topology) -> tuple[tuple[float, ...], bool]:
    """(eigenvalues of L for a report, complete?): all of them while dense is allowed, else the extremes."""
    from mjquad.network.topology import DENSE_MAX_AGENTS

    if top.n_agents <= DENSE_MAX_AGENTS:
        return tuple(float(x) for x in top.eigenvalues()), True
    return tuple(top.extreme_eigenvalues()), False


def _check_theorem(theorem: int, gamma, s) -> tuple[float | None, float | None]:
    if theorem == 1:
        return None, None
    if theorem != 2:
        raise ConfigError(f"theorem = {theorem!r}: expected 1 (constant delay) or 2 (time-varying)")
    if gamma is None or s is None:
        raise ConfigError("Theorem 2 needs gamma > 0 and s >= 0 (--gamma, --s)")
    return require_positive("gamma", gamma), require_nonnegative("s", s)


@dataclasses.dataclass(frozen=True)
class Problem:
    """One subsystem's LMI problem on one fleet, ready to solve at any tau [s]."""

    topology: Topology
    subsystem: Subsystem
    theorem: int = 1
    theta: tuple[float, ...] = THETA_DEFAULT
    gamma: float | None = None
    s: float | None = None
    method: str = "decomposed"
    margin: float = STRICTNESS_MARGIN
    eigenvalues: str = "extreme"  # decomposed: "extreme" (the thesis's two LMIs) or "all" (one per distinct)
    loss_gain: float = 0.0  # a_bar^2 c of mjquad.design.loss [s^2]; 0: no loss block (Theorem 1 itself)
    fixed_k: tuple[float, ...] | None = None  # a given gain to certify (Y = k X^T), or None: design one

    def lambdas(self) -> tuple[float, ...]:
        if self.method == "decomposed" and self.eigenvalues == "all":
            return distinct_eigenvalues(self.topology)
        return self.topology.extreme_eigenvalues() if self.method == "decomposed" else (0.0, 0.0)

    def lmi(self) -> _Lmi:
        k = len(self.lambdas()) if self.eigenvalues == "all" and self.method == "decomposed" else 2
        return _lmi(_spec(self.topology, self.subsystem.local_gain, self.theorem, self.method, k,
                          self.loss_gain > 0, self.fixed_k is not None))

    def solve(self, tau: float) -> SolveResult:
        lmi = self.lmi()
        return _solve(lmi, lmi.values(tau, self.theta, self.lambdas(), self.gamma, self.s, self.margin,
                                      self.loss_gain, self.fixed_k))


def problem(topology, subsystem: Subsystem, *, theorem=1, theta=THETA_DEFAULT, gamma=None, s=None,
            method="auto", margin=STRICTNESS_MARGIN, eigenvalues="extreme", loss_gain=0.0, fixed_k=None) -> Problem:
    """A validated :class:`Problem` (bad theta, gamma, s, method or eigenvalues raise one-line errors).

    ``loss_gain`` [s^2]: ``a_bar^2 c`` of a :class:`mjquad.design.loss.LossBound` (Theorem 1,
    decomposed only); ``fixed_k``: certify this gain instead of designing one."""
    top = _as_topology(topology)
    gamma, s = _check_theorem(theorem, gamma, s)
    if eigenvalues not in EIGENVALUE_SETS:
        raise ConfigError(f"eigenvalues = {eigenvalues!r}: expected one of {', '.join(EIGENVALUE_SETS)}")
    method = _method(top, method)
    loss_gain = require_nonnegative("loss_gain", loss_gain, "s^2")
    if loss_gain > 0 and (theorem != 1 or method != "decomposed"):
        raise ConfigError("--loss: the loss LMI extends Theorem 1's decomposed LMIs (symmetric follower links)")
    if fixed_k is not None:
        fixed_k = tuple(float(x) for x in fixed_k)
        if len(fixed_k) != subsystem.n:
            raise ConfigError(f"fixed_k = {fixed_k!r}: expected {subsystem.n} numbers for subsystem {subsystem.name}")
    return Problem(top, subsystem, theorem, _theta(theta), gamma, s, method, float(margin), eigenvalues,
                   loss_gain, fixed_k)


# --------------------------------------------------------------------------- tau_max
@dataclasses.dataclass(frozen=True)
class SubsystemTauMax:
    """tau_max of one subsystem, found on the 1 ms grid.

    Attributes:
        subsystem: ``"z"`` or ``"xy"``.
        tau_max: largest delay [s] found feasible (0.0 if even 1 ms is infeasible).
        tau_infeasible: the next grid point [s], found infeasible (None past the search ceiling).
        reason: why ``tau_infeasible`` failed (infeasible, solver error, inaccurate, residual).
        solves: number of LMI solves spent.
    """

    subsystem: str
    tau_max: float
    tau_infeasible: float | None
    reason: str
    solves: int


def _search_ms(feasible: Callable[[int], tuple[bool, str]], guess_ms: int | None) -> tuple[int, int | None, str, int]:
    """Largest feasible integer millisecond, assuming feasibility falls off once with tau.

    Without a guess: test 1000 ms, double while feasible, then bisect. With a guess (the other
    subsystem's tau_max, usually close): gallop outwards from it in steps 1, 2, 4 ... ms, then
    bisect; the bracket is certified either way.
    """
    calls, last_reason = 0, ""

    def test(ms: int) -> bool:
        nonlocal calls, last_reason
        calls += 1
        ok, why = feasible(ms)
        if not ok:
            last_reason = why
        return ok

    lo, hi, reasons = 0, None, {}
    start = min(max(guess_ms or _TAU_START_MS, 1), _TAU_CEILING_MS)
    step = 1 if guess_ms else start
    if test(start):
        lo = start
        while hi is None and lo < _TAU_CEILING_MS:
            nxt = min(lo + step, _TAU_CEILING_MS)
            if test(nxt):
                lo = nxt
            else:
                hi, reasons[nxt] = nxt, last_reason
            step *= 2
    else:
        hi, reasons[start] = start, last_reason
        while lo == 0 and hi > 1:
            nxt = max(hi - step, 1) if guess_ms else max(hi // 2, 1)
            if test(nxt):
                lo = nxt
            else:
                hi, reasons[nxt] = nxt, last_reason
            step *= 2
    while hi is not None and hi - lo > 1:
        mid = (lo + hi) // 2
        if test(mid):
            lo = mid
        else:
            hi, reasons[mid] = mid, last_reason
    return lo, hi, reasons.get(hi, ""), calls


def subsystem_tau_max(prob: Problem, guess: float | None = None) -> SubsystemTauMax:
    """tau_max [s] of one subsystem's LMI to 1 ms (``guess`` [s] only speeds the search up)."""
    guess_ms = None if guess is None or guess <= 0 else int(round(guess * _PER_S))

    def feasible(ms: int) -> tuple[bool, str]:
        r = prob.solve(ms / _PER_S)
        return r.feasible, r.reason

    lo, hi, why, calls = _search_ms(feasible, guess_ms)
    return SubsystemTauMax(prob.subsystem.name, lo / _PER_S, None if hi is None else hi / _PER_S, why, calls)


@dataclasses.dataclass(frozen=True)
class TauMaxResult:
    """tau_max of a fleet: the smaller of the z and x, y subsystems' (Tables 5.2-5.4) [s]."""

    topology: str
    method: str
    theorem: int
    theta: tuple[float, ...]
    gamma: float | None
    s: float | None
    eigenvalues: tuple[float, ...]
    z: SubsystemTauMax
    xy: SubsystemTauMax
    eigenvalues_complete: bool = True  # False: only (lambda_1, lambda_{N-1}) (fleets above DENSE_MAX_AGENTS)
    loss: dict | None = None  # the LossBound certified (mjquad.design.loss), or None
    gains: str | None = None  # the gain set certified (fixed gains), or None: the best over all gains

    @property
    def tau_max(self) -> float:
        return min(self.z.tau_max, self.xy.tau_max)

    def as_dict(self) -> dict:
        return {
            "tau_max": self.tau_max,
            "tau_max_z": self.z.tau_max,
            "tau_max_xy": self.xy.tau_max,
            "topology": self.topology,
            "method": self.method,
            "theorem": self.theorem,
            "theta": list(self.theta),
            "gamma": self.gamma,
            "s": self.s,
            "eigenvalues": list(self.eigenvalues),
            "eigenvalues_complete": self.eigenvalues_complete,
            "resolution": TAU_RESOLUTION,
            "solver": SOLVER,
            "margin": STRICTNESS_MARGIN,
            **({"loss": self.loss} if self.loss is not None else {}),
            **({"gains": self.gains} if self.gains is not None else {}),
        }


def tau_max(topology, *, theta=THETA_DEFAULT, method="auto", theorem=1, gamma=None, s=None,
            margin=STRICTNESS_MARGIN, subsystems=(Z, XY), eigenvalues="extreme", loss=None,
            gains: Gains | None = None) -> TauMaxResult:
    """Largest delay [s] for which the LMI of ``theorem`` is feasible, per subsystem, to 1 ms.

    ``topology``: a :class:`Topology` or a catalog name / adjacency file path. ``method``:
    ``"decomposed"`` (the thesis's two LMIs at the extreme eigenvalues of L; symmetric L only),
    ``"full"`` (4.18) over the whole fleet (also for directed follower links, beyond the thesis),
    or ``"auto"`` (decomposed when L is symmetric). ``eigenvalues``: ``"extreme"`` (the thesis's,
    enough by the affinity argument of the module docstring; any N) or ``"all"`` (one LMI per
    distinct eigenvalue, a check; small fleets). The reported eigenvalues are all N - 1 up to
    ``DENSE_MAX_AGENTS`` agents, the two extremes above (``eigenvalues_complete``).
    """
    top = _as_topology(topology)
    gain = 0.0 if loss is None else loss.gain
    fixed = {sub.name: None for sub in subsystems} if gains is None else {"z": gains.k2, "xy": gains.k4}
    probs = [problem(top, sub, theorem=theorem, theta=theta, gamma=gamma, s=s, method=method, margin=margin,
                     eigenvalues=eigenvalues, loss_gain=gain, fixed_k=fixed[sub.name]) for sub in subsystems]
    first = subsystem_tau_max(probs[0])
    second = subsystem_tau_max(probs[1], guess=first.tau_max)  # the two are usually close
    p0 = probs[0]
    lam, complete = reported_eigenvalues(top)
    return TauMaxResult(top.name, p0.method, theorem, p0.theta, p0.gamma, p0.s, lam, first, second, complete,
                        None if loss is None else loss.as_dict(), None if gains is None else gains.name)


# --------------------------------------------------------------------------- gains
def design_gains(topology, tau, *, theorem=1, theta=THETA_DEFAULT, gamma=None, s=None, method="auto",
                 loss=None) -> Gains:
    """Network gains k2 (z) and k4 (x, y) from Theorem 1 or 2 at delay ``tau`` [s].

    ``k = Y (X^T)^-1`` from one feasible point of each subsystem's LMI (Clarabel's, not MATLAB
    feasp's: compare gains by what they do, not digit by digit). Raises :class:`DesignError` when
    an LMI is infeasible at ``tau``. ``gamma`` [-] and ``s`` [-] are Theorem 2's (4.19). ``loss``: a
    :class:`mjquad.design.loss.LossBound` the gains must also tolerate (Theorem 1 only).
    """
    tau = require_positive("tau", tau, "s")
    top = _as_topology(topology)
    ks, checks = {}, {}
    for sub in (Z, XY):
        prob = problem(top, sub, theorem=theorem, theta=theta, gamma=gamma, s=s, method=method,
                       loss_gain=0.0 if loss is None else loss.gain)
        r = prob.solve(tau)
        if not r.feasible:
            at = "" if loss is None else f" under loss p = {loss.p:g} (runs of {loss.run} messages)"
            raise DesignError(
                f"Theorem {theorem} LMI of subsystem {sub.name} on topology {top.name} is not feasible at "
                f"tau = {tau:g} s{at} ({r.reason}); see 'mjquad taumax --topology {top.name}'"
            )
        ks[sub.name], checks[sub.name] = r.k, r.max_eig
    provenance = {
        "source": "mjquad.design", "theorem": theorem, "tau": tau, "theta": list(prob.theta),
        "gamma": prob.gamma, "s": prob.s, "topology": top.name, "method": prob.method,
        "eigenvalues": list(reported_eigenvalues(top)[0]), "solver": SOLVER, "margin": prob.margin,
        "max_eig": checks,
        **({"loss": loss.as_dict()} if loss is not None else {}),
    }
    return Gains(ks["z"], ks["xy"], Z.local_gain, XY.local_gain, YAW_PD_THESIS, "designed", provenance)
