"""Robustness maps: a sweep over two axes with repetitions, aggregated per cell, the exact margin drawn in.

A map file is a sweep file (:mod:`mjquad.sweep.grid`: ``base``, ``draw_seed``, ``[set]``,
``[grid]``, ``[draws]``) with a ``[map]`` table and, optionally, a ``[claim]`` table
(:mod:`mjquad.sweep.claims`)::

    base = "thesis-f"
    [set]
    integrator = "Euler"
    [grid]
    "network.delay.tau" = { linspace = [0.1, 2.0, 10] }
    "network.loss.p" = { linspace = [0.0, 0.9, 10] }
    [map]
    x = "network.delay.tau"      # the horizontal axis: a [grid] key
    y = "network.loss.p"         # the vertical axis: another [grid] key
    repeats = 4                  # runs a cell: adds seed = { range = [0, 4] } (unless [grid] sweeps seed)

A map has exactly two axes plus repetitions: any other ``[grid]`` axis is refused. Each cell
(x value, y value) aggregates its runs: how many, the fraction converged (completed with a
finite t_c), the median t_c of the converged runs, the median peak tilt and l2-norm, and the
fraction diverged. The exact delay margin (:func:`mjquad.design.margin.delay_margin`, with the
fleet's motor lag) is computed from the resolved scenarios per value of the axis that is not
``network.delay.tau``: one value everywhere (a straight line), or one per row (a stepped curve
for ``fleet.motor_tau``, a segment per topology).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mjquad.core.errors import ConfigError
from mjquad.scenario import config as S
from mjquad.sweep import claims, grid as G

MAP_KEYS = ("x", "y", "repeats")
DELAY_KEY = "network.delay.tau"
SEED_KEY = "seed"
JSON_FILE = "map.json"
FIGURE = "map.png"
SCHEMA_TAG = "mjquad.map/1"


@dataclasses.dataclass(frozen=True)
class MapSpec:
    """A parsed map file: the sweep (every point resolved), its two axes and the runs per cell."""

    sweep: G.Sweep
    x: str
    y: str
    repeats: int
    claim: dict  # the [claim] table, checked by mjquad.sweep.claims (empty: none)

    def axis_values(self, key: str) -> tuple:
        """The values of axis ``key`` as the table's column holds them, in grid order."""
        kind = self.sweep.column_kinds()[key]
        return tuple(G.column_value(kind, v) for v in dict(self.sweep.axes)[key])


def _map_table(data: dict) -> dict:
    m = data.get("map")
    if not isinstance(m, dict):
        raise ConfigError(f"map = {m!r}: missing or not a table; a map file has [map] x = \"KEY\", y = \"KEY\", repeats = N")
    for k in m:
        if k not in MAP_KEYS:
            raise ConfigError(f"map.{k}: unknown; the [map] table has {', '.join(MAP_KEYS)}")
    return m


def _axis(m: dict, name: str, grid: dict) -> str:
    key = m.get(name)
    if not isinstance(key, str) or key not in grid or key == SEED_KEY:
        keys = [k for k in grid if k != SEED_KEY]
        raise ConfigError(f"map.{name} = {key!r}: not a [grid] axis; expected one of {', '.join(map(repr, keys)) or '(none)'}")
    return key


def _repeats(m: dict, grid: dict) -> tuple[int, dict]:
    """The runs per cell, and the grid with its seed axis (added from ``repeats`` if absent)."""
    if SEED_KEY in grid:
        if "repeats" in m:
            raise ConfigError("map.repeats: given while [grid] sweeps seed; give one (repeats adds seed = { range = [0, repeats] })")
        return len(G.axis_values(SEED_KEY, grid[SEED_KEY])), grid
    n = m.get("repeats", 1)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"map.repeats = {n!r}: expected an integer >= 1 (runs a cell, seeds 0..repeats-1)")
    return n, {**grid, SEED_KEY: {"range": [0, n]}}


def from_dict(data: Mapping, base_dir: Path | None = None, extra_set: Mapping[str, Any] | None = None) -> MapSpec:
    """A :class:`MapSpec` from parsed TOML; every point resolved and hashed (one-line ConfigError)."""
    data = dict(data)
    if "plot" in data:
        raise ConfigError("plot: not in a map file; the map's axes are [map] x and y")
    m = _map_table(data)
    claim = data.pop("claim", {})
    if not isinstance(claim, dict):
        raise ConfigError(f"claim = {claim!r}: expected a [claim] table")
    grid = G._table(data, "grid")
    x, y = _axis(m, "x", grid), _axis(m, "y", grid)
    if x == y:
        raise ConfigError(f"map.x = map.y = {x!r}: a map needs two different axes")
    extra = [k for k in grid if k not in (x, y, SEED_KEY)]
    if extra:
        raise ConfigError(f"grid.{extra[0]}: a third axis; a map has exactly two ([map] x = {x!r}, y = {y!r}) plus seeds "
                          "(move it to [set], or run a sweep)")
    repeats, grid = _repeats(m, grid)
    data.pop("map")
    data["grid"] = grid
    sweep = G.from_dict(data, base_dir, extra_set=extra_set)
    claims.check(claim, x, y)
    return MapSpec(sweep, x, y, repeats, claim)


def load(path: str | Path, extra_set: Mapping[str, Any] | None = None) -> MapSpec:
    """Read, resolve and validate a map file (see the module docstring)."""
    return from_dict(G.read_toml(path, "map file"), Path(path).resolve().parent, extra_set=extra_set)


# --------------------------------------------------------------------------- per-cell aggregation
@dataclasses.dataclass(frozen=True)
class Cells:
    """Per-cell statistics, each a ``(len(y), len(x))`` array (row: y value, column: x value)."""

    n: np.ndarray  # runs in the cell
    converged: np.ndarray  # fraction completed with a finite t_c
    diverged: np.ndarray  # fraction with status "diverged"
    median_tc: np.ndarray  # median t_c [s] of the converged runs (nan: none converged)
    median_tilt: np.ndarray  # median peak tilt max_tilt_deg [deg] over every run with one (nan: none)
    median_l2: np.ndarray  # median l2-norm of e_c [m s^0.5] of the converged runs (nan: none)


def _finite(v) -> bool:
    return v is not None and isinstance(v, (int, float)) and math.isfinite(v)


def is_converged(row: Mapping) -> bool:
    """A run that completed and settled: status ``completed`` and a finite t_c."""
    return row.get("status") == "completed" and _finite(row.get("t_c"))


def _median(values) -> float:
    vals = [float(v) for v in values if _finite(v)]
    return float(np.median(vals)) if vals else math.nan


def _cell_stats(rows: list[dict]) -> tuple:
    ok = [r for r in rows if is_converged(r)]
    n = len(rows)
    return (n, len(ok) / n if n else math.nan, sum(r.get("status") == "diverged" for r in rows) / n if n else math.nan,
            _median(r["t_c"] for r in ok), _median(r.get("max_tilt_deg") for r in rows),
            _median(r.get("l2_norm") for r in ok))


def aggregate(rows: list[dict], x: str, y: str, x_values: tuple, y_values: tuple) -> Cells:
    """The :class:`Cells` of ``rows`` (the sweep table's rows) on the grid ``x_values`` by ``y_values``."""
    by_cell: dict[tuple, list] = {}
    for r in rows:
        by_cell.setdefault((r[x], r[y]), []).append(r)
    stats = np.array([[_cell_stats(by_cell.get((xv, yv), [])) for xv in x_values] for yv in y_values], float)
    stats = stats.reshape(len(y_values), len(x_values), 6)
    return Cells(stats[..., 0].astype(int), *(stats[..., i] for i in range(1, 6)))


# --------------------------------------------------------------------------- the exact margin
@dataclasses.dataclass(frozen=True)
class MarginLine:
    """The exact delay margin over a map whose axis ``delay_axis`` is ``network.delay.tau``.

    ``values[i]``: the margin [s] of the runs at the i-th value of the other axis (``other``), or
    None where it differs within that row (gains designed at each delay) or cannot be computed.
    ``kind``: ``constant`` (one margin: a straight line), ``per-row`` (a stepped curve or a
    segment per row), or ``none`` (no delay axis; ``values`` empty). ``motor_tau``: the lag [s]
    each value includes (``fleet.motor_tau`` of rotor fleets; 0 otherwise)."""

    delay_axis: str | None  # "x", "y" or None
    other: str | None
    kind: str
    values: tuple
    motor_tau: tuple
    note: str

    def as_dict(self) -> dict:
        return {"delay_axis": self.delay_axis, "other": self.other, "kind": self.kind, "values": list(self.values),
                "motor_tau": list(self.motor_tau), "note": self.note}


def _lag(sc: S.Scenario) -> float:
    return float(sc.fleet.motor_tau) if sc.fleet.actuation == "rotors" else 0.0


def scenario_margin(sc: S.Scenario, cache: dict | None = None) -> float | None:
    """The exact delay margin [s] of a resolved scenario's topology and gains with its motor lag
    (None when its gains cannot be built, e.g. an infeasible design)."""
    from mjquad.design import margin

    cache = {} if cache is None else cache
    # gains designed at the run's own delay differ per delay; designed at a given tau they do not
    at_delay = sc.gains == "designed" or (getattr(sc.gains, "designed", False) and sc.gains.tau is None)
    key = (repr(sc.topology), repr(sc.gains), sc.network.delay.tau if at_delay else None, _lag(sc))
    if key not in cache:
        try:
            topo = S.build_topology(sc.topology)
            cache[key] = float(margin.delay_margin(topo, S.build_gains(sc, topo), _lag(sc)).margin)
        except Exception:  # an infeasible design or an unsupported graph: no margin to draw, the runs still tell
            cache[key] = None
    return cache[key]


def margin_line(spec: MapSpec) -> MarginLine:
    """The margin per value of the axis beside the delay axis (see :class:`MarginLine`)."""
    if DELAY_KEY not in (spec.x, spec.y):
        return MarginLine(None, None, "none", (), (), f"no {DELAY_KEY} axis: no delay margin line")
    axis, other = ("x", spec.y) if spec.x == DELAY_KEY else ("y", spec.x)
    kinds = spec.sweep.column_kinds()
    rows: dict = {v: set() for v in spec.axis_values(other)}
    lags: dict = {}
    cache: dict = {}
    for p in spec.sweep.points:
        v = G.column_value(kinds[other], dict(p.values)[other])
        rows[v].add(scenario_margin(p.scenario, cache))
        lags.setdefault(v, _lag(p.scenario))
    values = tuple(next(iter(s)) if len(s) == 1 else None for s in rows.values())
    kind = "constant" if len(set(values)) == 1 and values[0] is not None else "per-row"
    model = spec.sweep.points[0].scenario.network.delay.model
    note = "exact margin (constant delay)" if model == "constant" else f"exact margin of the nominal constant delay ({model} delay runs)"
    return MarginLine(axis, other, kind, values, tuple(lags[v] for v in rows), note)


LOSS_KEY = "network.loss.p"


@dataclasses.dataclass(frozen=True)
class LossLine:
    """The delay certified under packet loss (:mod:`mjquad.design.loss`) over a delay x loss map:
    ``values[i]`` [s] at the i-th loss value, for the runs' own gains, message rate and duration
    (None where the runs are not Bernoulli packets or their gains cannot be built)."""

    values: tuple
    runs: tuple  # the loss run (messages) each value certifies
    note: str

    def as_dict(self) -> dict:
        return {"values": list(self.values), "runs": list(self.runs), "note": self.note}


def _certified(sc: S.Scenario, p: float) -> tuple[float | None, int | None]:
    from mjquad.design import lmi, loss

    net = sc.network
    if net.semantics != "packet" or net.loss.model != "bernoulli":
        return None, None
    try:
        topo = S.build_topology(sc.topology)
        bound = loss.loss_bound(topo, p, net.message_rate or sc.control_rate, sc.duration)
        return float(lmi.tau_max(topo, loss=bound, gains=S.build_gains(sc, topo)).tau_max), bound.run
    except Exception:  # an infeasible design or an unsupported graph: no curve to draw, the runs still tell
        return None, None


def loss_line(spec: MapSpec) -> LossLine | None:
    """The certified delay per loss row of a ``network.delay.tau`` x ``network.loss.p`` map, else None."""
    if {spec.x, spec.y} != {DELAY_KEY, LOSS_KEY}:
        return None
    first = {}
    for pt in spec.sweep.points:
        first.setdefault(float(dict(pt.values)[LOSS_KEY]), pt.scenario)
    got = [_certified(first[float(p)], float(p)) for p in spec.axis_values(LOSS_KEY)]
    return LossLine(tuple(v for v, _ in got), tuple(r for _, r in got),
                    "delay certified under loss (held messages; loss runs bounded over the run at 0.99)")


# --------------------------------------------------------------------------- map.json, map.png
@dataclasses.dataclass(frozen=True)
class MapResult:
    """A finished map: its axes and values, the cells, the margin, and the files written."""

    spec: MapSpec
    x_values: tuple
    y_values: tuple
    cells: Cells
    margin: MarginLine
    runs: int
    loss: LossLine | None = None  # a delay x loss map: the loss design's certified delay per row

    def as_dict(self) -> dict:
        c = self.cells
        grids = {k: _json_grid(getattr(c, k)) for k in ("n", "converged", "diverged", "median_tc", "median_tilt", "median_l2")}
        s = self.spec
        return {"schema": SCHEMA_TAG, "base": s.sweep.base_label, "x": s.x, "y": s.y, "repeats": s.repeats,
                "x_values": list(self.x_values), "y_values": list(self.y_values), "runs": self.runs, "cells": grids,
                "margin": self.margin.as_dict(), "claim": s.claim, "fixed": dict(s.sweep.fixed),
                **({"loss_design": self.loss.as_dict()} if self.loss is not None else {})}


def _json_grid(a: np.ndarray) -> list:
    return [[None if isinstance(v, float) and math.isnan(v) else v for v in row] for row in a.tolist()]


def read_rows(out: str | Path) -> list[dict]:
    """Every row of ``out/runs.parquet``."""
    import pyarrow.parquet as pq

    from mjquad.sweep.table import TABLE

    return pq.read_table(Path(out) / TABLE).to_pylist()


def summarise(spec: MapSpec, out: str | Path) -> MapResult:
    """The :class:`MapResult` of ``out/runs.parquet`` (rows of other points are ignored)."""
    xs, ys = spec.axis_values(spec.x), spec.axis_values(spec.y)
    hashes = {p.hash for p in spec.sweep.points}
    rows = [r for r in read_rows(out) if r["scenario_hash"] in hashes]
    return MapResult(spec, xs, ys, aggregate(rows, spec.x, spec.y, xs, ys), margin_line(spec), len(rows),
                     loss_line(spec))


def map_rows(out: str | Path) -> tuple[dict, "claims.Rows"]:
    """A finished map directory's ``map.json`` and its rows, re-aggregated from ``runs.parquet``."""
    out = Path(out)
    try:
        meta = json.loads((out / JSON_FILE).read_text())
    except (OSError, ValueError):
        raise ConfigError(f"--report {str(out)!r}: no readable {JSON_FILE}; run 'mjquad map MAP.toml --out DIR' first") from None
    x, y, xv, yv = meta["x"], meta["y"], tuple(meta["x_values"]), tuple(meta["y_values"])
    cells = aggregate(read_rows(out), x, y, xv, yv)
    grids = {k: getattr(cells, k) for k in ("converged", "diverged", "median_tc", "median_tilt", "median_l2")}
    margins = meta["margin"]["values"] or [None] * (len(yv) if x == claims.DELAY_KEY else len(xv))
    return meta, claims.rows_of(x, xv, yv, grids, margins)


def report(dirs: Sequence[str | Path]) -> str:
    """A markdown report: one section per map directory with a [claim], verdict from its rows."""
    parts = ["# Robustness maps: the thesis's qualitative claims on MuJoCo", ""]
    for d in dirs:
        meta, r = map_rows(d)
        other = meta["y"] if meta["x"] == claims.DELAY_KEY else meta["x"]
        parts.append(f"## {Path(d).name}: {meta['base']}, {meta['runs']} runs ({other} x {claims.DELAY_KEY}, {meta['repeats']} a cell)")
        parts.append("")
        if not meta.get("claim"):
            parts += ["No [claim] in this map.", ""]
            continue
        parts += [claims.evaluate(meta["claim"], r, other).markdown(), f"Fixed keys: `{json.dumps(meta.get('fixed', {}))}`", ""]
    return "\n".join(parts)
