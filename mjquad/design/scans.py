"""Scans over the LMIs' free parameters: theta pairs (Figs 5.27-5.38) and (gamma, s) (Fig 6.1).

Independent points run on a local process pool (each worker builds its cached DPP problems once and
re-solves them); results come back in grid order, so a scan gives the same bits for any number of
workers. Each scan saves ``<name>.npz`` (the arrays with their axes) and ``<name>.png`` (Agg).
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np

from mjquad.design import lmi as design
from mjquad.core.errors import ConfigError, require_nonnegative, require_positive
from mjquad.core.parallel import pool_map
from mjquad.network.topology import Topology

THETA_FREE = (0, 1, 3, 4)  # theta_1, theta_2, theta_4, theta_5 (theta_3 = 1 fixes the scale)
THETA_PAIRS: tuple[tuple[int, int], ...] = tuple(itertools.combinations(THETA_FREE, 2))  # six pairs
THETA_VALUES = tuple(np.round(np.linspace(0.5, 1.5, 11), 10))  # 0.5, 0.6, ..., 1.5
S_RESOLUTION = 1e-3  # of largest_s


def _save_npz(out: str | Path, name: str, **arrays) -> Path:
    """``out/<name>.npz`` (the folder made if needed)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    npz = out / f"{name}.npz"
    np.savez(npz, **arrays)
    return npz


# --------------------------------------------------------------------------- theta pairs
@dataclasses.dataclass(frozen=True)
class ThetaScan:
    """tau_max [s] over theta-pair grids, the other thetas at 1.

    ``tau_max[p, i, j]``: pair ``pairs[p] = (a, b)`` (0-based theta indices) with
    ``theta_a = values[i]``, ``theta_b = values[j]``.
    """

    topology: str
    pairs: np.ndarray  # (P, 2) int
    values: np.ndarray  # (V,)
    tau_max: np.ndarray  # (P, V, V)
    tau_max_z: np.ndarray
    tau_max_xy: np.ndarray

    def save(self, out: str | Path, name: str = "theta_scan") -> tuple[Path, Path]:
        npz = _save_npz(out, name, topology=self.topology, pairs=self.pairs, values=self.values,
                        tau_max=self.tau_max, tau_max_z=self.tau_max_z, tau_max_xy=self.tau_max_xy)
        return npz, _plot_theta(self, npz.with_suffix(".png"))


def _theta_point(arg) -> tuple[float, float]:
    top, theta = arg
    r = design.tau_max(top, theta=theta)
    return r.z.tau_max, r.xy.tau_max


def theta_scan(topology: Topology, values=THETA_VALUES, pairs=THETA_PAIRS, workers: int | None = None,
               progress: bool = False) -> ThetaScan:
    """tau_max over every pair's grid (Figs 5.27-5.38 use case e, values 0.5 .. 1.5)."""
    vals = np.asarray(values, dtype=float)
    for x in vals:
        require_positive("theta", x)
    points = []
    for a, b in pairs:
        for va, vb in itertools.product(vals, vals):
            th = [1.0] * 5
            th[a], th[b] = float(va), float(vb)
            points.append((topology, tuple(th)))
    res = np.array(pool_map(_theta_point, points, workers, "theta scan", progress)).reshape(len(pairs), len(vals), len(vals), 2)
    return ThetaScan(topology.name, np.array(pairs), vals, res.min(axis=-1), res[..., 0], res[..., 1])


def _plot_theta(scan: ThetaScan, path: Path) -> Path:
    from matplotlib.figure import Figure  # a detached figure: no pyplot, no global backend

    n = len(scan.pairs)
    cols = min(3, n)
    rows = -(-n // cols)
    fig = Figure(figsize=(4.2 * cols, 3.6 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    v = scan.values
    for ax, (a, b), grid in zip(axes.flat, scan.pairs, scan.tau_max):
        im = ax.pcolormesh(v, v, grid.T * 1000, shading="nearest", cmap="viridis")
        ax.set_xlabel(f"theta_{a + 1} [-]")
        ax.set_ylabel(f"theta_{b + 1} [-]")
        ax.set_title(f"tau_max [ms], others 1")
        fig.colorbar(im, ax=ax, label="tau_max [ms]")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(f"Theorem 1 tau_max over theta pairs, topology {scan.topology} (Figs 5.27-5.38)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


# --------------------------------------------------------------------------- (gamma, s)
@dataclasses.dataclass(frozen=True)
class GammaSScan:
    """Theorem 2 feasibility over a (gamma, s) grid at one delay (Fig 6.1).

    ``feasible_z[i, j]`` / ``feasible_xy[i, j]``: feasible at ``gamma = gammas[i]``, ``s = ss[j]``.
    """

    topology: str
    tau: float
    gammas: np.ndarray
    ss: np.ndarray
    feasible_z: np.ndarray
    feasible_xy: np.ndarray

    @property
    def feasible(self) -> np.ndarray:
        return self.feasible_z & self.feasible_xy

    def save(self, out: str | Path, name: str = "gamma_s_scan") -> tuple[Path, Path]:
        npz = _save_npz(out, name, topology=self.topology, tau=self.tau, gammas=self.gammas, ss=self.ss,
                        feasible_z=self.feasible_z, feasible_xy=self.feasible_xy, feasible=self.feasible)
        return npz, _plot_gamma_s(self, npz.with_suffix(".png"))


def _gamma_s_point(arg) -> tuple[bool, bool]:
    top, tau, gamma, s = arg
    return tuple(design.problem(top, sub, theorem=2, gamma=gamma, s=s).solve(tau).feasible
                 for sub in (design.Z, design.XY))


def gamma_s_scan(topology: Topology, tau: float, gammas, ss, workers: int | None = None,
                 progress: bool = False) -> GammaSScan:
    """Theorem 2 feasibility of both subsystems on the grid ``gammas x ss`` at delay ``tau`` [s]."""
    tau = require_positive("tau", tau, "s")
    g = np.asarray([require_positive("gamma", x) for x in gammas])
    s = np.asarray([require_nonnegative("s", x) for x in ss])
    points = [(topology, tau, float(gi), float(sj)) for gi in g for sj in s]
    res = np.array(pool_map(_gamma_s_point, points, workers, "gamma-s scan", progress), dtype=bool)
    res = res.reshape(len(g), len(s), 2)
    return GammaSScan(topology.name, tau, g, s, res[..., 0], res[..., 1])


def largest_s(topology: Topology, subsystem: design.Subsystem, tau: float, gamma: float,
              s_max: float = 64.0) -> float:
    """Largest s [-] (to :data:`S_RESOLUTION`) for which Theorem 2 is feasible; 0 if none, nan if s = 0 fails."""
    def ok(s: float) -> bool:
        return design.problem(topology, subsystem, theorem=2, gamma=gamma, s=s).solve(tau).feasible

    if not ok(0.0):
        return float("nan")
    lo, hi = 0.0, 1.0
    while ok(hi):
        lo, hi = hi, hi * 2
        if hi > s_max:
            return lo
    while hi - lo > S_RESOLUTION:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def _plot_gamma_s(scan: GammaSScan, path: Path) -> Path:
    from matplotlib.figure import Figure  # a detached figure: no pyplot, no global backend

    fig = Figure(figsize=(10, 4))
    axes = fig.subplots(1, 2, squeeze=False)
    for ax, grid, name in zip(axes.flat, (scan.feasible_z, scan.feasible_xy), ("z (n = 2)", "x, y (n = 4)")):
        ax.pcolormesh(scan.gammas, scan.ss, grid.T.astype(float), shading="nearest", cmap="Greens", vmin=0, vmax=1)
        ax.set_xscale("log")
        ax.set_xlabel("gamma [-]")
        ax.set_ylabel("s [-]  (S = s I)")
        ax.set_title(f"{name}: feasible (green)")
    fig.suptitle(f"Theorem 2 (4.19) feasibility, topology {scan.topology}, tau = {scan.tau:g} s (Fig 6.1)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


# --------------------------------------------------------------------------- tau_max under loss
@dataclasses.dataclass(frozen=True)
class LossScan:
    """tau_max [s] certified under packet loss p (:mod:`mjquad.design.loss`), per p.

    ``tau_max[i]``: the best over all gains at ``ps[i]``; ``tau_gains[i]``: that of the gain set
    ``gains`` (nan without one); ``runs[i]``: the loss run certified (messages).
    """

    topology: str
    message_rate: float
    duration: float
    confidence: float
    gains: str
    ps: np.ndarray
    runs: np.ndarray
    tau_max: np.ndarray
    tau_gains: np.ndarray

    def save(self, out: str | Path, name: str = "loss_scan") -> tuple[Path, Path]:
        npz = _save_npz(out, name, topology=self.topology, message_rate=self.message_rate, duration=self.duration,
                        confidence=self.confidence, gains=self.gains, ps=self.ps, runs=self.runs,
                        tau_max=self.tau_max, tau_gains=self.tau_gains)
        return npz, _plot_loss(self, npz.with_suffix(".png"))


def _loss_point(arg) -> tuple[float, float, int]:
    from mjquad.design import loss

    from mjquad.control.gains import Gains

    top, p, rate, duration, confidence, spec = arg
    gains = None if spec is None else Gains(*spec)  # Gains' read-only provenance does not pickle
    bound = loss.loss_bound(top, p, rate, duration, confidence)
    best = design.tau_max(top, loss=bound).tau_max
    given = design.tau_max(top, loss=bound, gains=gains).tau_max if gains is not None else float("nan")
    return best, given, bound.run


def loss_scan(topology: Topology, ps, message_rate: float, duration: float = 120.0, confidence: float = 0.99,
              gains=None, workers: int | None = None, progress: bool = False) -> LossScan:
    """tau_max certified at each loss probability in ``ps`` (and that of ``gains``, if given)."""
    from mjquad.design import loss

    for p in ps:  # every bad value refused before any solve
        if not (isinstance(p, (int, float)) and 0.0 <= p < 1.0):
            raise ConfigError(f"--ps: {p!r}: expected loss probabilities in [0, 1)")
        loss.loss_bound(topology, p, message_rate, duration, confidence)
    spec = None if gains is None else (gains.k2, gains.k4, gains.l2, gains.l4, gains.yaw_pd, gains.name)
    points = [(topology, float(p), message_rate, duration, confidence, spec) for p in ps]
    res = pool_map(_loss_point, points, workers, "loss scan", progress)
    best, given, runs = (np.array(x) for x in zip(*res))
    return LossScan(topology.name, float(message_rate), float(duration), float(confidence),
                    "" if gains is None else gains.name, np.asarray(ps, dtype=float), runs.astype(int), best, given)


def _plot_loss(scan: LossScan, path: Path) -> Path:
    from matplotlib.figure import Figure  # a detached figure: no pyplot, no global backend

    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    ax.plot(scan.ps, scan.tau_max * 1000, "o-", label="best gains (LMI design)")
    if np.isfinite(scan.tau_gains).any():
        ax.plot(scan.ps, scan.tau_gains * 1000, "s--", label=f"gains {scan.gains}")
    ax.set_xlabel("loss probability p (per message, last message held)")
    ax.set_ylabel("certified tau_max [ms]")
    ax.set_title(f"topology {scan.topology}: {scan.message_rate:g} Hz messages, runs bounded over "
                 f"{scan.duration:g} s at {scan.confidence:g}", fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
