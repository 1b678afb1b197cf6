"""Paper figures (matplotlib, headless): the figure types of the thesis, from any result.

From a :class:`~mjquad.result.Result`: position profile (3-D), translational response, angular
response, consensus error with the cutoff and t_c, delay signals per channel (when recorded).
From the design module, as functions of plain arrays so ``reproduce`` and the scans can call
them: tau_max per topology (bar chart beside the thesis values), theta-pair surfaces and the
Theorem 2 (gamma, s) feasibility region.

Every figure is sized for one paper column (3.5 in wide), fonts >= 8 pt, units on every axis,
saved as PNG at 300 dpi. Each function returns the path it wrote.

Figures are ``matplotlib.figure.Figure`` objects saved by their own Agg canvas: pyplot is never
imported, so no backend is chosen or forced (the same code runs headless, in a notebook, or
beside a GUI), and no figure lingers in pyplot's registry.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Sequence

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from mjquad.core.result import Result, take

COLUMN_WIDTH = 3.5  # in: one column of a two-column paper
MAX_POINTS = 20_000  # samples drawn per line at most: a longer result is decimated (evenly strided, ends kept)
DPI = 300
LEADER_COLOR = "#f28c1a"  # the renderer's leader orange (fleet.LEADER_RGBA)
FOLLOWER_COLORS = ("#3f8cf2", "#33c799", "#b873f2", "#f26699", "#4dd9f2", "#99d940")
# Tables 5.2-5.4 of the thesis: tau_max [ms] of Theorem 1 per topology, theta = 1.
THESIS_TAU_MAX_MS = {"a": 608, "b": 732, "c": 863, "d": 999, "e": 636, "f": 768, "g": 863, "h": 636,
                     "i": 797, "j": 909, "k": 767}

_STYLE = {
    "font.size": 8, "axes.labelsize": 8, "axes.titlesize": 8, "legend.fontsize": 7.5,
    "xtick.labelsize": 8, "ytick.labelsize": 8, "lines.linewidth": 1.0, "axes.linewidth": 0.6,
    "grid.linewidth": 0.4, "grid.alpha": 0.5, "legend.frameon": False, "savefig.bbox": "tight",
    "savefig.pad_inches": 0.02, "figure.dpi": DPI,
}


@dataclasses.dataclass(frozen=True)
class PlotSet:
    """Which result figures :func:`plot_all` writes (file stems)."""

    position: str = "position_profile"
    translation: str = "translational_response"
    angles: str = "angular_response"
    consensus: str = "consensus_error"
    delays: str = "delay_signals"


def _colors(n: int) -> list[str]:
    return [LEADER_COLOR] + [FOLLOWER_COLORS[i % len(FOLLOWER_COLORS)] for i in range(n - 1)]


def _label(i: int) -> str:
    return "leader" if i == 0 else f"agent {i}"


def _save(fig, path: str | os.PathLike) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI)
    return out


def _subplots(*grid, figsize, constrained_layout=False, **kw):
    """pyplot.subplots without pyplot: a detached Figure and its axes."""
    fig = Figure(figsize=figsize, constrained_layout=constrained_layout)
    return fig, fig.subplots(*grid, **kw)


def _finite(result: Result) -> tuple[np.ndarray, np.ndarray]:
    """Times and states up to the first non-finite sample (a diverged run may end in nan), at most
    :data:`MAX_POINTS` of them (every sample of a shorter result); a memory-mapped (streamed)
    result is read only at the samples drawn."""
    idx = result.decimation(MAX_POINTS, result.finite_rows())
    return take(result.times, idx), take(result.states, idx)


def _title(result: Result) -> str:
    m = result.meta
    parts = [str(m["scenario"]) if "scenario" in m else "", f"topology {m['topology']}" if "topology" in m else "",
             f"tau = {m['delay']:g} s" if isinstance(m.get("delay"), (int, float)) else ""]
    return ", ".join(p for p in parts if p)


# --------------------------------------------------------------------------- from a result
def position_profile(result: Result, path: str | os.PathLike) -> Path:
    """3-D paths of all agents [m], start (circle) and end (cross) marked."""
    times, states = _finite(result)
    with matplotlib.rc_context(_STYLE):
        fig = Figure(figsize=(COLUMN_WIDTH, 3.1))
        ax = fig.add_subplot(projection="3d")
        for i, c in enumerate(_colors(states.shape[1])):
            p = states[:, i, :3]
            ax.plot(p[:, 0], p[:, 1], p[:, 2], color=c, lw=1.2 if i == 0 else 0.9, label=_label(i))
            ax.scatter(*p[0], color=c, s=12, marker="o", depthshade=False)
            ax.scatter(*p[-1], color=c, s=18, marker="x", depthshade=False)
        ax.set_xlabel("x [m]", labelpad=-2)
        ax.set_ylabel("y [m]", labelpad=-2)
        ax.zaxis.set_rotate_label(False)  # matplotlib would print it upside down at this view
        ax.set_zlabel("z [m]", labelpad=-3, rotation=90)
        ax.tick_params(pad=-1)
        ax.view_init(elev=22, azim=-130)
        ax.legend(loc="upper left", ncol=2, bbox_to_anchor=(0.0, 1.02))
        ax.set_title(f"Position profile ({_title(result)})", pad=0)
        return _save(fig, path)


def translational_response(result: Result, path: str | os.PathLike) -> Path:
    """x, y, z [m] against t [s], one line per agent."""
    times, states = _finite(result)
    return _stacked(times, states[:, :, :3], ("x [m]", "y [m]", "z [m]"),
                    f"Translational response ({_title(result)})", path)


def angular_response(result: Result, path: str | os.PathLike) -> Path:
    """Roll, pitch, yaw [deg] against t [s], one line per agent."""
    times, states = _finite(result)
    return _stacked(times, np.degrees(states[:, :, 3:6]), ("roll φ [deg]", "pitch θ [deg]", "yaw ψ [deg]"),
                    f"Angular response ({_title(result)})", path)


def _stacked(times: np.ndarray, y: np.ndarray, labels: Sequence[str], title: str, path) -> Path:
    """Three stacked panels sharing t [s]; y is (T, N, 3)."""
    with matplotlib.rc_context(_STYLE):
        fig, axes = _subplots(3, 1, figsize=(COLUMN_WIDTH, 3.6), sharex=True)
        colors = _colors(y.shape[1])
        for k, ax in enumerate(axes):
            for i in range(y.shape[1] - 1, -1, -1):  # leader drawn last: on top
                ax.plot(times, y[:, i, k], color=colors[i], lw=1.2 if i == 0 else 0.9, label=_label(i))
            ax.set_ylabel(labels[k])
            ax.grid(True)
        handles, names = axes[0].get_legend_handles_labels()
        axes[0].legend(handles[::-1], names[::-1], ncol=min(4, len(names)), loc="lower left",
                       bbox_to_anchor=(0.0, 1.0), borderaxespad=0.2)
        axes[-1].set_xlabel("t [s]")
        axes[-1].set_xlim(times[0], times[-1])
        fig.suptitle(title, y=1.0, fontsize=8)
        fig.align_ylabels(axes)
        return _save(fig, path)


def consensus_error(result: Result, path: str | os.PathLike) -> Path:
    """e_c(t) [m] of (5.5) on a log axis, the cutoff and t_c marked."""
    times, states = _finite(result)
    from mjquad.core import metrics

    err = metrics.consensus_error(states, result.formation)
    tc = metrics.consensus_time(times, err, result.cutoff) if len(times) else None
    n = result.finite_rows()
    if n > len(times):  # decimated: t_c from every sample, as in the summary
        tc = metrics.consensus_time(np.asarray(result.times[:n]), result.consensus_error[:n], result.cutoff)
    with matplotlib.rc_context(_STYLE):
        fig, ax = _subplots(figsize=(COLUMN_WIDTH, 2.2))
        positive = err[err > 0]
        floor = max(float(positive.min()) if positive.size else 1e-6, 1e-6 * max(float(err.max(initial=0)), 1e-12))
        ax.semilogy(times, np.maximum(err, floor), color="k", label="e_c")
        ax.axhline(result.cutoff, color="#c0392b", ls="--", lw=0.8, label=f"cutoff {result.cutoff:g} m")
        if tc is not None:
            ax.axvline(tc, color="#2471a3", ls=":", lw=1.0, label=f"t_c = {tc:.2f} s")
            ax.plot([tc], [result.cutoff], "o", color="#2471a3", ms=3)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("consensus error e_c [m]")
        ax.set_xlim(times[0], times[-1])
        ax.grid(True, which="major")
        ax.legend(loc="upper right")
        ax.set_title(f"Consensus error ({_title(result)})" + ("" if tc is not None else ", never settles"))
        return _save(fig, path)


def delay_signals(result: Result, path: str | os.PathLike) -> Path | None:
    """Per-channel delay tau_ij(t) [ms], if the result records ``extra["delays"]`` (T, E); else None."""
    d = result.extra.get("delays")
    if d is None or np.ndim(d) != 2 or d.shape[0] != len(result.times) or d.shape[1] == 0:
        return None
    idx = result.decimation(MAX_POINTS)
    d = np.asarray(take(d, idx), dtype=float) * 1e3
    times = take(result.times, idx)
    rx = np.asarray(result.channels.get("receivers", []), dtype=int)
    tx = np.asarray(result.channels.get("senders", []), dtype=int)
    with matplotlib.rc_context(_STYLE):
        fig, ax = _subplots(figsize=(COLUMN_WIDTH, 2.2))
        cmap = matplotlib.colormaps.get_cmap("tab10" if d.shape[1] <= 10 else "viridis")
        for e in range(d.shape[1]):
            name = f"{tx[e]}→{rx[e]}" if e < len(rx) and e < len(tx) else f"channel {e}"
            ax.plot(times, d[:, e], lw=0.8, color=cmap(e / max(d.shape[1] - 1, 1) if d.shape[1] > 10 else e),
                    label=name)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("delay τ [ms]")
        ax.set_xlim(times[0], times[-1])
        ax.grid(True)
        if d.shape[1] <= 12:  # below the axes: delay signals fill the whole plot area
            ax.legend(ncol=4, loc="upper left", bbox_to_anchor=(0.0, -0.28), fontsize=7, title="sender→receiver",
                      title_fontsize=7)
        ax.set_title(f"Delay per channel ({_title(result)})")
        return _save(fig, path)


def plot_all(result: Result | str | os.PathLike, out_dir: str | os.PathLike) -> list[Path]:
    """Every result figure that applies, as PNGs in ``out_dir``; returns the paths written."""
    r = result if isinstance(result, Result) else Result.load(result)
    out = Path(out_dir)
    names = PlotSet()
    paths = [
        position_profile(r, out / f"{names.position}.png"),
        translational_response(r, out / f"{names.translation}.png"),
        angular_response(r, out / f"{names.angles}.png"),
        consensus_error(r, out / f"{names.consensus}.png"),
        delay_signals(r, out / f"{names.delays}.png"),
    ]
    return [p for p in paths if p is not None]


# --------------------------------------------------------------------------- from the design module
def tau_max_bars(topologies: Sequence[str], tau_max_s: Sequence[float], path: str | os.PathLike,
                 thesis_ms: dict[str, float] | None = THESIS_TAU_MAX_MS) -> Path:
    """tau_max [ms] per topology (bars), the thesis's Tables 5.2-5.4 values alongside.

    ``tau_max_s`` in seconds (as design.tau_max returns); a topology without a thesis value gets
    one bar only. ``thesis_ms=None`` leaves the thesis bars out.
    """
    tops = [str(t) for t in topologies]
    ours = np.asarray(tau_max_s, dtype=float) * 1e3
    if len(ours) != len(tops):
        raise ValueError(f"{len(tops)} topologies but {len(ours)} tau_max values")
    ref = np.array([(thesis_ms or {}).get(t, np.nan) for t in tops], dtype=float)
    x = np.arange(len(tops))
    with matplotlib.rc_context(_STYLE):
        fig, ax = _subplots(figsize=(COLUMN_WIDTH, 2.3))
        has_ref = np.isfinite(ref).any()
        w = 0.4 if has_ref else 0.7
        ax.bar(x - (w / 2 if has_ref else 0), ours, w, color="#2471a3", label="mjquad (Theorem 1)")
        if has_ref:
            ax.bar(x + w / 2, np.nan_to_num(ref), w, color="#bdc3c7", edgecolor="#7f8c8d", lw=0.4,
                   label="thesis Tables 5.2-5.4")
        ax.set_xticks(x, tops)
        ax.set_xlabel("topology")
        ax.set_ylabel("τ_max [ms]")
        ax.set_ylim(0, 1.3 * np.nanmax(np.concatenate([ours, ref])))  # headroom for the legend
        ax.grid(True, axis="y")
        ax.legend(loc="upper left", ncol=2)
        ax.set_title("Largest admissible constant delay per topology")
        return _save(fig, path)


def theta_surfaces(values: np.ndarray, pairs: np.ndarray, tau_max_s: np.ndarray, path: str | os.PathLike,
                   topology: str = "") -> Path:
    """tau_max [ms] over theta-pair grids (Figs 5.27-5.38): one filled-contour panel per pair.

    ``values`` (V,), ``pairs`` (P, 2) 0-based theta indices, ``tau_max_s`` (P, V, V) [s] with
    ``tau_max_s[p, i, j]`` at ``theta_a = values[i]``, ``theta_b = values[j]`` (scans.ThetaScan).
    """
    v = np.asarray(values, dtype=float)
    pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
    grid = np.asarray(tau_max_s, dtype=float) * 1e3
    n = len(pairs)
    cols = min(2, n)
    rows = -(-n // cols)
    lo, hi = np.nanmin(grid), np.nanmax(grid)
    levels = np.linspace(lo, hi if hi > lo else lo + 1.0, 12)
    with matplotlib.rc_context(_STYLE):
        fig, axes = _subplots(rows, cols, figsize=(COLUMN_WIDTH * (1.0 if cols == 1 else 1.6), 1.55 * rows + 0.5),
                                 squeeze=False, sharex=True, sharey=True, constrained_layout=True)
        cs = None
        for ax, (a, b), g in zip(axes.flat, pairs, grid):
            cs = ax.contourf(v, v, g.T, levels=levels, cmap="viridis")
            ax.set_title(f"θ{a + 1}, θ{b + 1}", pad=2)
        for ax in axes[-1]:
            ax.set_xlabel("first θ [-]")
        for ax in axes[:, 0]:
            ax.set_ylabel("second θ [-]")
        for ax in list(axes.flat)[n:]:
            ax.set_visible(False)
        fig.colorbar(cs, ax=axes, label="τ_max [ms]", shrink=0.9)
        fig.suptitle(f"τ_max over θ pairs, others 1{f' (topology {topology})' if topology else ''}", fontsize=8)
        return _save(fig, path)


def feasibility_region(gammas: np.ndarray, ss: np.ndarray, feasible: np.ndarray, path: str | os.PathLike,
                       tau: float | None = None, topology: str = "", feasible_xy: np.ndarray | None = None) -> Path:
    """Theorem 2 (4.19) feasibility over (gamma, s) (Fig 6.1); ``feasible[i, j]`` at gammas[i], ss[j].

    With ``feasible_xy`` given, ``feasible`` is the z subsystem's and the figure shades where each
    and both hold; otherwise one region.
    """
    g = np.asarray(gammas, dtype=float)
    s = np.asarray(ss, dtype=float)
    f = np.asarray(feasible, dtype=bool)
    with matplotlib.rc_context(_STYLE):
        fig, ax = _subplots(figsize=(COLUMN_WIDTH, 2.4))
        if feasible_xy is None:
            code, labels, colors = f.astype(int), ["infeasible", "feasible"], ["#f2f3f4", "#27ae60"]
        else:
            fx = np.asarray(feasible_xy, dtype=bool)
            code = f.astype(int) + 2 * fx.astype(int)
            labels, colors = ["neither", "z only", "x, y only", "both"], ["#f2f3f4", "#aed6f1", "#f9e79f", "#27ae60"]
        from matplotlib.colors import BoundaryNorm, ListedColormap
        from matplotlib.patches import Patch

        cmap = ListedColormap(colors)
        ax.pcolormesh(g, s, code.T, shading="nearest", cmap=cmap, norm=BoundaryNorm(np.arange(len(colors) + 1) - 0.5, len(colors)))
        if g.size > 1 and np.all(g > 0) and g.max() / g.min() > 20:
            ax.set_xscale("log")
        ax.set_xlabel("γ [-]")
        ax.set_ylabel("s [-]  (S = s I)")
        ax.legend(handles=[Patch(color=c, label=lab) for c, lab in zip(colors, labels)],
                  loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
        extra = ", ".join(x for x in (f"topology {topology}" if topology else "",
                                      f"τ = {tau:g} s" if tau is not None else "") if x)
        ax.set_title(f"Theorem 2 feasibility{f' ({extra})' if extra else ''}")
        return _save(fig, path)


def theta_surfaces_from_npz(npz: str | os.PathLike, path: str | os.PathLike) -> Path:
    """theta_surfaces from a ``scans.ThetaScan.save`` file."""
    with np.load(npz) as z:
        return theta_surfaces(z["values"], z["pairs"], z["tau_max"], path, str(z["topology"]))


def feasibility_from_npz(npz: str | os.PathLike, path: str | os.PathLike) -> Path:
    """feasibility_region from a ``scans.GammaSScan.save`` file."""
    with np.load(npz) as z:
        return feasibility_region(z["gammas"], z["ss"], z["feasible_z"], path, float(z["tau"]), str(z["topology"]),
                                  feasible_xy=z["feasible_xy"])
