"""A map's figure: three heat maps (fraction converged, median t_c, median peak tilt), values in the
cells, the exact delay margin drawn across them.

Cells sit at integer positions (one column per x value, one row per y value), so string axes such
as ``topology`` get a row per value. The margin, a delay [s], is placed on the delay axis by linear
interpolation between the centres of the cells on either side of it; a margin outside the axis's
range is drawn as an arrow at the edge it lies beyond.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from mjquad.sweep import maps

_PANELS = (("converged", "fraction converged", "RdYlGn", (0.0, 1.0), "{:.2f}"),
           ("median_tc", "median t_c [s]", "viridis_r", None, "{:.0f}"),
           ("median_tilt", "median peak tilt [deg]", "magma_r", None, "{:.0f}"))


def _label(v) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _position(delay_values: tuple, m: float) -> float | None:
    """Where delay ``m`` [s] falls on the cell axis (cell i at i); None if the axis is not numeric."""
    try:
        d = np.asarray(delay_values, float)
    except (TypeError, ValueError):
        return None
    if len(d) == 1:
        return 0.0 if math.isclose(m, d[0]) else (-0.5 if m < d[0] else 0.5)
    order = np.argsort(d)
    pos = np.interp(m, d[order], np.arange(len(d))[order].astype(float), left=-0.5, right=len(d) - 0.5)
    return float(pos)


def _row_positions(values, delays: tuple) -> list[tuple[float, float]]:
    """(row index, position on the delay axis) of every row whose delay [s] in ``values`` is drawn."""
    out = []
    for i, m in enumerate(values):
        if m is None or not math.isfinite(m):
            continue
        p = _position(delays, m)
        if p is not None:
            out.append((i, p))
    return out


def _margin_segments(res: maps.MapResult) -> list[tuple[float, float]]:
    """(row index, position on the delay axis) of every row with a margin."""
    line = res.margin
    if line.kind == "none":
        return []
    return _row_positions(line.values, res.x_values if line.delay_axis == "x" else res.y_values)


def _draw_margin(ax, res: maps.MapResult, numeric_other: bool, label: bool) -> None:
    segs = _margin_segments(res)
    if not segs:
        return
    xs, ys = [], []
    for i, p in segs:  # one segment per row of the other axis; joined into a step where the rows are numeric
        across = [i - 0.5, i + 0.5]
        seg = (([p, p], across) if res.margin.delay_axis == "x" else (across, [p, p]))
        if numeric_other:
            xs += seg[0]
            ys += seg[1]
        else:
            ax.plot(*seg, color="k", lw=2.2, ls="-")
    if numeric_other:
        ax.plot(xs, ys, color="k", lw=2.2, ls="-")
    if label:
        ax.plot([], [], color="k", lw=2.2, label=res.margin.note)
        ax.legend(fontsize=6, loc="upper right", framealpha=0.8)


def _draw_loss(ax, res: maps.MapResult, label: bool) -> None:
    """The loss design's certified delay, a dashed step over the loss rows (delay x loss maps)."""
    line = res.loss
    if line is None:
        return
    delay_x = res.spec.x == maps.DELAY_KEY
    xs, ys = [], []
    for i, p in _row_positions(line.values, res.x_values if delay_x else res.y_values):
        seg = ([p, p], [i - 0.5, i + 0.5]) if delay_x else ([i - 0.5, i + 0.5], [p, p])
        xs += seg[0]
        ys += seg[1]
    if xs:
        ax.plot(xs, ys, color="w", lw=1.8, ls="--")
        ax.plot(xs, ys, color="k", lw=0.8, ls="--")
        if label:
            ax.plot([], [], color="k", lw=1.2, ls="--", label=line.note)
            ax.legend(fontsize=6, loc="upper right", framealpha=0.8)


def _annotate(ax, a: np.ndarray, fmt: str, lo: float, hi: float) -> None:
    for (r, c), v in np.ndenumerate(a):
        text = "-" if not math.isfinite(v) else fmt.format(v)
        dark = math.isfinite(v) and hi > lo and (v - lo) / (hi - lo) > 0.6
        ax.text(c, r, text, ha="center", va="center", fontsize=7, color="w" if dark else "k")


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _panel(fig, ax, res: maps.MapResult, attr: str, title: str, cmap: str, limits, fmt: str, first: bool) -> None:
    a = getattr(res.cells, attr)
    finite = a[np.isfinite(a)]
    lo, hi = limits or ((float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0))
    im = ax.imshow(np.ma.masked_invalid(a), origin="lower", cmap=cmap, vmin=lo, vmax=hi if hi > lo else lo + 1,
                   aspect="auto", interpolation="nearest")
    fig.colorbar(im, ax=ax, shrink=0.85)
    _annotate(ax, a, fmt, lo, hi)
    ax.set_xticks(range(len(res.x_values)), [_label(v) for v in res.x_values], fontsize=7, rotation=45)
    ax.set_yticks(range(len(res.y_values)), [_label(v) for v in res.y_values], fontsize=7)
    ax.set(xlabel=res.spec.x, ylabel=res.spec.y, title=title)
    other = res.y_values if res.margin.delay_axis == "x" else res.x_values
    _draw_margin(ax, res, _numeric(other) and len(other) > 1, first)
    _draw_loss(ax, res, first)


def figure(res: maps.MapResult):
    """A detached matplotlib Figure (no pyplot) of the three heat maps."""
    from matplotlib.figure import Figure

    nx, ny = len(res.x_values), len(res.y_values)
    w, h = max(4.2, 0.55 * nx + 2.2), max(3.0, 0.36 * ny + 1.6)
    stacked = nx > 6  # wide maps: the panels one above the other, so the cells stay readable
    fig = Figure(figsize=(w, 3 * h + 0.4) if stacked else (3 * w, h + 0.4))
    axes = fig.subplots(3, 1) if stacked else fig.subplots(1, 3)
    for k, (ax, (attr, title, cmap, limits, fmt)) in enumerate(zip(axes, _PANELS)):
        _panel(fig, ax, res, attr, title, cmap, limits, fmt, k == 0)
    s = res.spec
    fig.suptitle(f"{s.sweep.base_label}: {res.runs} runs, {s.repeats} a cell", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.985))  # room for the suptitle above the first panel
    return fig


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write(result: maps.MapResult, out: str | Path) -> tuple[Path, Path]:
    """``out/map.json`` and ``out/map.png``, each written to a temporary name and renamed."""
    out = Path(out)
    js = out / maps.JSON_FILE
    _write_text_atomic(js, json.dumps(result.as_dict(), indent=1, default=_json_default) + "\n")
    png = out / maps.FIGURE
    tmp = out / f".{maps.FIGURE}.tmp.png"
    figure(result).savefig(tmp, dpi=110)
    os.replace(tmp, png)
    return js, png


def _json_default(v):
    if isinstance(v, (np.integer, np.floating)):
        return v.item()
    return str(v)
