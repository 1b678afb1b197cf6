"""Sweep files: a base scenario, a grid of key paths, optional random draws, each point resolved.

A sweep file (TOML)::

    base = "thesis-f"                  # a preset, or a scenario file (relative to this file)
    draw_seed = 0                      # seeds the random draws below (default 0)

    [set]                              # fixed overrides of every run (optional)
    duration = 60.0
    "network.delay.model" = "random"

    [grid]                             # the axes, crossed in the order written
    "network.delay.tau" = [0.5, 1.0, 1.2]          # a list of values
    seed = { range = [0, 16] }                     # integers a <= k < b (a third entry: the step)
    "network.delay.bound" = { linspace = [0.0, 0.1, 5] }   # n evenly spaced floats from a to b
    cutoff = { uniform = [0.05, 0.2], count = 4 }  # n random floats in [a, b), drawn once: an axis

    [draws]                            # one independent random value per run, not an axis
    "network.delay.rate" = { uniform = [5.0, 20.0] }

    [plot]                             # what ``mjquad sweep --plot`` draws (optional)
    x = "network.delay.tau"

Every point is resolved through :func:`mjquad.scenario.overrides.override`, so a bad key or value
is refused with the scenario's own one-line message (and the point that holds it) before any run
starts. Each resolved scenario is identified by the sha256 of its canonical TOML text
(:func:`mjquad.scenario.toml.to_toml`) and of the files it refers to: the key a resumed sweep
skips finished runs by.

Random values come from ``numpy.random.SeedSequence(draw_seed)`` with one child stream per key
(its spawn key derived from the key's name), so adding a key leaves the others' draws unchanged.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mjquad.core.errors import ConfigError
from mjquad.scenario import config as S

SWEEP_KEYS = ("base", "draw_seed", "set", "grid", "draws", "plot")
MAX_POINTS = 1_000_000  # a larger grid is almost certainly a typo (and its table a GB of hashes)
_AXIS_FORMS = "a non-empty list, { range = [a, b] }, { linspace = [a, b, n] } or { uniform = [a, b], count = n }"


@dataclasses.dataclass(frozen=True)
class Point:
    """One run of a sweep: its place in the grid, its swept values, the resolved scenario and its hash."""

    index: int
    values: tuple  # ((key, value), ...) in column order
    scenario: S.Scenario
    hash: str  # sha256 hex of the scenario's canonical TOML text and input files


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A parsed and resolved sweep: every point validated, in grid order."""

    base: S.Scenario
    base_label: str  # the preset name or file as the user gave it
    fixed: tuple  # ((key, value), ...) of [set]
    axes: tuple  # ((key, values), ...) of [grid], crossed in this order
    draws: tuple  # ((key, (low, high)), ...) of [draws]
    draw_seed: int
    plot_x: str | None
    points: tuple

    @property
    def keys(self) -> tuple[str, ...]:
        """The swept keys: the table's key columns, axes first."""
        return tuple(k for k, _ in self.axes) + tuple(k for k, _ in self.draws)

    def column_kinds(self) -> dict[str, str]:
        """Key -> ``bool``, ``int``, ``float``, ``str`` or ``json`` (lists, tables): the column's type."""
        return {k: _kind([dict(p.values)[k] for p in self.points]) for k in self.keys}


def _kind(values: list) -> str:
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int"
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return "float"
    if all(isinstance(v, str) for v in values):
        return "str"
    return "json"


def column_value(kind: str, v):
    """A swept value as its column holds it (an int of a float column as a float; JSON text)."""
    if kind == "float":
        return float(v)
    if kind == "json":
        return json.dumps(v, sort_keys=True)
    return v


def _rng(draw_seed: int, key: str) -> np.random.Generator:
    """The key's own random stream: a SeedSequence child whose spawn key comes from the key's name."""
    tag = int.from_bytes(hashlib.sha256(key.encode()).digest()[:4], "little")
    return np.random.default_rng(np.random.SeedSequence(draw_seed, spawn_key=(tag,)))


def _uniform_bounds(where: str, spec: dict) -> tuple[float, float]:
    lo_hi = spec.get("uniform")
    if not isinstance(lo_hi, list) or len(lo_hi) != 2 or not all(_is_number(x) for x in lo_hi) or not lo_hi[0] < lo_hi[1]:
        raise ConfigError(f"{where}.uniform = {lo_hi!r}: expected [low, high] with low < high")
    return float(lo_hi[0]), float(lo_hi[1])


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _count(where: str, n, low: int = 1) -> int:
    if isinstance(n, bool) or not isinstance(n, int) or n < low:
        raise ConfigError(f"{where} = {n!r}: expected an integer >= {low}")
    return n


def _range_values(where: str, args) -> list[int]:
    if (not isinstance(args, list) or len(args) not in (2, 3)
            or not all(isinstance(x, int) and not isinstance(x, bool) for x in args) or (len(args) == 3 and args[2] == 0)):
        raise ConfigError(f"{where}.range = {args!r}: expected [start, stop] or [start, stop, step] integers (step not 0)")
    return list(range(*args))


def _linspace_values(where: str, args) -> list[float]:
    if not isinstance(args, list) or len(args) != 3 or not all(_is_number(x) for x in args[:2]):
        raise ConfigError(f"{where}.linspace = {args!r}: expected [start, stop, n] (n an integer >= 1)")
    return [float(x) for x in np.linspace(args[0], args[1], _count(f"{where}.linspace[2]", args[2]))]


def axis_values(key: str, spec, draw_seed: int = 0) -> list:
    """The values of one ``[grid]`` axis; a one-line ConfigError for a form it does not know."""
    where = f"grid.{key!s}"
    if isinstance(spec, list):
        if not spec:
            raise ConfigError(f"{where} = []: empty; expected {_AXIS_FORMS}")
        return list(spec)
    if not isinstance(spec, dict) or len([f for f in ("range", "linspace", "uniform") if f in spec]) != 1:
        raise ConfigError(f"{where} = {spec!r}: expected {_AXIS_FORMS}")
    extra = set(spec) - ({"uniform", "count"} if "uniform" in spec else {"range", "linspace"})
    if extra:
        raise ConfigError(f"{where}.{sorted(extra)[0]}: unknown; expected {_AXIS_FORMS}")
    if "range" in spec:
        values = _range_values(where, spec["range"])
    elif "linspace" in spec:
        values = _linspace_values(where, spec["linspace"])
    else:
        lo, hi = _uniform_bounds(where, spec)
        if "count" not in spec:
            raise ConfigError(f"{where}.count: missing; a uniform axis needs its number of draws (per run: [draws])")
        values = _rng(draw_seed, key).uniform(lo, hi, _count(f"{where}.count", spec["count"])).tolist()
    if not values:
        raise ConfigError(f"{where} = {spec!r}: no values (an empty range); expected at least one")
    return values


def _draw_spec(key: str, spec) -> tuple[float, float]:
    where = f"draws.{key}"
    if not isinstance(spec, dict) or set(spec) != {"uniform"}:
        raise ConfigError(f"{where} = {spec!r}: expected {{ uniform = [low, high] }} (one value drawn per run)")
    return _uniform_bounds(where, spec)


def _table(data: dict, name: str) -> dict:
    v = data.get(name, {})
    if not isinstance(v, dict):
        raise ConfigError(f"{name} = {v!r}: expected a table [{name}] of key paths")
    return v


def from_dict(data: Mapping, base_dir: Path | None = None, base: S.Scenario | None = None, base_label: str = "",
              extra_set: Mapping[str, Any] | None = None) -> Sweep:
    """A :class:`Sweep` from parsed TOML; every point resolved and validated now.

    ``base``: a scenario to start from instead of the file's ``base``; ``extra_set``: overrides
    applied after ``[set]`` (``mjquad sweep --set``)."""
    for key in data:
        if key not in SWEEP_KEYS:
            raise ConfigError(f"{key}: unknown sweep key; a sweep file has {', '.join(SWEEP_KEYS)}")
    if base is None:
        base, base_label = resolve_base(data.get("base"), base_dir)
    draw_seed = _count("draw_seed", data.get("draw_seed", 0), low=0)
    fixed = {**_table(data, "set"), **(extra_set or {})}
    grid, draws = _table(data, "grid"), _table(data, "draws")
    if not grid and not draws:
        raise ConfigError("grid: empty; a sweep needs at least one axis, e.g. [grid] \"network.delay.tau\" = [0.5, 1.0]")
    for key in [*grid, *draws]:
        if key in fixed:
            raise ConfigError(f"{key}: both swept and set in [set]; give it in one place")
    both = set(grid) & set(draws)
    if both:
        raise ConfigError(f"{sorted(both)[0]}: both an axis in [grid] and drawn in [draws]; give it in one place")
    axes = tuple((k, tuple(axis_values(k, v, draw_seed))) for k, v in grid.items())
    draw_specs = tuple((k, _draw_spec(k, v)) for k, v in draws.items())
    plot_x = _plot_x(_table(data, "plot"), [*grid, *draws])
    points = resolve_points(base, fixed, axes, draw_specs, draw_seed, base_dir)
    return Sweep(base, base_label, tuple(fixed.items()), axes, draw_specs, draw_seed, plot_x, points)


def _plot_x(plot: dict, keys: list) -> str | None:
    for k in plot:
        if k != "x":
            raise ConfigError(f"plot.{k}: unknown; the [plot] table has x (the swept key on the horizontal axis)")
    x = plot.get("x")
    if x is not None and x not in keys:
        raise ConfigError(f"plot.x = {x!r}: not a swept key; expected one of {', '.join(keys)}")
    return x


def resolve_base(spec, base_dir: Path | None) -> tuple[S.Scenario, str]:
    """The base scenario of ``base = "..."``: a preset name, else a scenario file path."""
    if isinstance(spec, S.Scenario):
        return spec, spec.name
    if not isinstance(spec, str) or not spec:
        raise ConfigError(f"base = {spec!r}: missing or not a string; expected a preset ({', '.join(S.PRESETS)}) "
                          "or a scenario file")
    if spec in S.PRESETS:
        return S.preset(spec), spec
    path = Path(spec)
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not spec.endswith(".toml") and not path.exists():
        raise ConfigError(f"base = {spec!r}: not a preset ({', '.join(S.PRESETS)}) nor a scenario file")
    return S.load_toml(path), spec


def resolve_points(base: S.Scenario, fixed: Mapping, axes: tuple, draws: tuple, draw_seed: int,
                   base_dir: Path | None = None) -> tuple[Point, ...]:
    """Every grid point (axes crossed, draws per point) resolved, validated and hashed."""
    sizes = [len(v) for _, v in axes]
    n = math.prod(sizes)
    if n > MAX_POINTS:
        raise ConfigError(f"grid: {n} points; at most {MAX_POINTS} (split the sweep)")
    drawn = {k: _rng(draw_seed, k).uniform(lo, hi, n).tolist() for k, (lo, hi) in draws}
    combos = itertools.product(*[v for _, v in axes])
    seen: dict[str, int] = {}
    points = []
    for i, combo in enumerate(combos):
        values = tuple(zip([k for k, _ in axes], combo)) + tuple((k, drawn[k][i]) for k, _ in draws)
        sc = _resolve(base, fixed, values, i, base_dir)
        h = scenario_hash(sc)
        if h in seen:
            raise ConfigError(f"grid points {seen[h]} and {i} ({_show(values)}) resolve to the same scenario; "
                              "remove the repeated value")
        seen[h] = i
        points.append(Point(i, values, sc, h))
    return tuple(points)


def _show(values) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in values)


def _resolve(base, fixed, values, i, base_dir) -> S.Scenario:
    try:
        return S.override(base, {**fixed, **dict(values)}, base_dir)
    except ConfigError as exc:
        if not values:
            raise
        raise ConfigError(f"grid point {i} ({_show(values)}): {exc}") from None


def scenario_hash(sc: S.Scenario) -> str:
    """sha256 (hex) of the scenario's canonical TOML text, then of each file it refers to."""
    h = hashlib.sha256(S.to_toml(sc).encode())
    for key, path in S.input_files(sc).items():
        h.update(f"\n{key}\n".encode())
        try:
            h.update(Path(path).read_bytes())
        except OSError as exc:
            raise ConfigError(f"{key} = {path!r}: cannot be read ({exc.strerror})") from None
    return h.hexdigest()


def read_toml(path: str | Path, kind: str = "sweep file") -> dict:
    """The parsed TOML of a sweep or map file; a one-line ConfigError for an unreadable or invalid one."""
    text = S.read_text(path, kind)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{kind} {str(path)!r}: invalid TOML: {' '.join(str(exc).split())}") from None


def load(path: str | Path, extra_set: Mapping[str, Any] | None = None) -> Sweep:
    """Read, resolve and validate a sweep file (see the module docstring)."""
    return from_dict(read_toml(path), Path(path).resolve().parent, extra_set=extra_set)
