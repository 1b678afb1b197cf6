"""A sweep's figure: t_c and each run's status against a swept key (a delay), exact margin drawn in.

The margin is :func:`mjquad.design.margin.delay_margin` of the sweep's topology and gains (the
smallest constant delay putting a closed-loop root on the imaginary axis). It is drawn only when
every run flies the same topology and gains; for time-varying delays it is the margin of the
nominal (constant) delay, and the legend says so.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mjquad.core.errors import ConfigError
from mjquad.sweep.grid import Sweep
from mjquad.sweep.table import TABLE

FIGURE = "sweep.png"
# status rows of the lower panel, bottom to top
_STATUS_ROWS = ("settled", "never settled", "diverged", "error")
_COLOURS = {"settled": "tab:green", "never settled": "tab:orange", "diverged": "tab:red", "error": "tab:gray"}


def x_key(sweep: Sweep) -> str:
    """The swept key on the horizontal axis: ``[plot] x``, else the first numeric one."""
    if sweep.plot_x is not None:
        return sweep.plot_x
    kinds = sweep.column_kinds()
    for k in sweep.keys:
        if kinds[k] in ("float", "int") and k != "seed":
            return k
    raise ConfigError(f"--plot: no numeric swept key to plot against (swept: {', '.join(sweep.keys)}); "
                      "add [plot] x = \"KEY\" to the sweep file")


def check(sweep: Sweep) -> None:
    """Refuse a sweep that cannot be plotted, before any run (one line)."""
    x_key(sweep)


def exact_margin(sweep: Sweep) -> float | None:
    """The exact delay margin [s] of the sweep's gains on its graph, or None if they vary."""
    from mjquad.design import margin
    from mjquad.scenario.config import build_gains, build_topology

    first = sweep.points[0].scenario
    if any(p.scenario.topology != first.topology or p.scenario.gains != first.gains for p in sweep.points):
        return None
    topo = build_topology(first.topology)
    return float(margin.delay_margin(topo, build_gains(first, topo)).margin)


def _status(row) -> str:
    if row["status"] == "completed":
        return "settled" if row["t_c"] is not None and not _nan(row["t_c"]) else "never settled"
    return row["status"] if row["status"] in _STATUS_ROWS else "error"


def _nan(v) -> bool:
    return isinstance(v, float) and math.isnan(v)


def figure(rows: list[dict], x: str, margin: float | None, title: str):
    """A two-panel Figure: t_c of the settled runs (top) and every run's status (bottom) vs ``x``."""
    from matplotlib.figure import Figure  # a detached figure: no pyplot, no global backend

    fig = Figure(figsize=(6.0, 4.6))
    top, low = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1.4))
    status = [_status(r) for r in rows]
    xs = np.array([float(r[x]) for r in rows])
    ok = np.array([s == "settled" for s in status])
    if ok.any():
        top.plot(xs[ok], [rows[i]["t_c"] for i in np.nonzero(ok)[0]], "o", ms=4, color=_COLOURS["settled"], label="t_c")
    for name in _STATUS_ROWS:
        sel = np.array([s == name for s in status])
        if sel.any():
            low.plot(xs[sel], np.full(sel.sum(), _STATUS_ROWS.index(name)), "s", ms=5, color=_COLOURS[name])
    for ax in (top, low):
        if margin is not None and math.isfinite(margin):
            ax.axvline(margin, color="k", ls="--", lw=1, label=f"exact margin {margin:.4g} s (constant delay)" if ax is top else None)
        ax.grid(True, alpha=0.3)
    low.set_yticks(range(len(_STATUS_ROWS)), _STATUS_ROWS, fontsize=7)
    low.set_ylim(-0.6, len(_STATUS_ROWS) - 0.4)
    top.set(ylabel="t_c [s]", title=title)
    low.set(xlabel=x)
    if top.get_legend_handles_labels()[0]:
        top.legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_dir(sweep: Sweep, out: str | Path) -> Path:
    """Draw ``out/runs.parquet`` into ``out/sweep.png`` (written to a temporary name, renamed)."""
    import os

    import pyarrow.parquet as pq

    out = Path(out)
    rows = pq.read_table(out / TABLE).to_pylist()
    x = x_key(sweep)
    m = exact_margin(sweep)
    name = sweep.points[0].scenario.name
    title = f"{name} ({sweep.base_label}): {len(rows)} runs" if name != sweep.base_label else f"{name}: {len(rows)} runs"
    fig = figure(rows, x, m, title)
    path = out / FIGURE
    tmp = out / f".{FIGURE}.tmp.png"
    fig.savefig(tmp, dpi=120)
    os.replace(tmp, path)
    return path
