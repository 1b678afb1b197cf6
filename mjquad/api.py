"""The public Python API behind ``import mjquad`` (see the package docstring).

Every function here is a thin, documented entry to a layer below; the CLI commands call the same
layers, so ``mjquad.run("thesis-f")`` and ``mjquad run thesis-f`` produce the same bits.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mjquad.control.gains import Gains
from mjquad.core.result import Result
from mjquad.network.topology import Topology
from mjquad.scenario import config as _sc


def presets() -> tuple[str, ...]:
    """The names of the built-in scenarios."""
    return tuple(_sc.PRESETS)


def preset(name: str) -> _sc.Scenario:
    """A built-in scenario by name (``thesis-f``, ``thesis-ring6``, ...); ConfigError if unknown."""
    return _sc.preset(name)


def load_scenario(path: str | Path) -> _sc.Scenario:
    """Read and validate a scenario TOML file (``mjquad scenario show thesis-f`` writes one)."""
    return _sc.load_toml(path)


def _scenario_of(spec: _sc.Scenario | str | Path) -> _sc.Scenario:
    return _sc.from_spec(spec)


def with_overrides(scenario: _sc.Scenario | str | Path, **overrides: Any) -> _sc.Scenario:
    """The scenario with key-path overrides applied and validated like a TOML file.

    Keys are scenario key paths, with ``.`` or ``__`` between the parts:
    ``with_overrides("thesis-f", duration=20, network__delay__tau=0.7)`` or
    ``with_overrides("thesis-f", **{"network.delay.tau": 0.7})``.
    """
    sc = _scenario_of(scenario)
    if not overrides:
        return sc
    return _sc.override(sc, {key.replace("__", "."): value for key, value in overrides.items()})


def run(scenario: _sc.Scenario | str | Path = "thesis-f", *, controller=None, progress: bool = False,
        stream: bool | str | Path = False, max_memory: int | str | None = None, checkpoint: float | None = None,
        **overrides: Any) -> Result:
    """Simulate a scenario (a :class:`Scenario`, a preset name or a TOML path) and return its
    :class:`Result`; ``overrides`` as in :func:`with_overrides`. ``controller``: a controller
    object or factory to fly instead of the scenario's named one (see ``mjquad.control.protocol``).
    ``stream``: write the samples to disk as the run goes (True, or the output directory);
    ``max_memory``: the pre-flight limit (bytes or ``"8G"``; default half the available memory);
    ``checkpoint``: with ``stream`` a directory, seconds of wall time between checkpoints of the
    run's whole state, from which ``mjquad run --resume DIR`` finishes it after a kill.
    A run that diverges returns a Result with ``status = "diverged"``; it never raises for that.
    A run that would not fit is refused before it starts (ConfigError, one line)."""
    from mjquad.viz.render import choose_gl_backend

    choose_gl_backend()  # an entry point: headless EGL unless the user chose, before mujoco is imported
    from mjquad.sim import loop

    sc = with_overrides(scenario, **overrides)
    kw = {} if controller is None else {"controller": controller}
    return loop.run(sc, progress=progress, stream=stream, max_memory=max_memory, checkpoint=checkpoint, **kw)


def run_many(scenarios, *, threads: int | None = None, **overrides: Any) -> list[Result]:
    """:func:`run` of each scenario (Scenario, preset name or TOML path), in order, on ``threads``
    threads (default: the CPUs): compiled runs step side by side (numba releases the GIL), each
    result bit for bit that of its run alone. ``overrides`` apply to every scenario."""
    from mjquad.viz.render import choose_gl_backend

    choose_gl_backend()
    from mjquad.sim import loop

    return loop.run_many([with_overrides(sc, **overrides) for sc in scenarios], threads=threads)


def topology(spec: str | Topology) -> Topology:
    """A communication graph: a catalog case ``a``-``k``, ``ring:N`` or an adjacency file."""
    from mjquad.network import topology as _topo

    return spec if isinstance(spec, Topology) else _topo.resolve(spec)


def design_gains(topology_spec: str | Topology, tau: float, **options: Any) -> Gains:
    """Network gains from Theorem 1's LMI at delay ``tau`` [s] (``theorem=2``, ``gamma``, ``s`` for
    Theorem 2; ``theta``; ``method``), solved with cvxpy + Clarabel."""
    from mjquad.design import lmi

    return lmi.design_gains(topology(topology_spec), tau, **options)


def tau_max(topology_spec: str | Topology, **options: Any):
    """The largest delay [s] for which Theorem 1's LMI is feasible (a ``TauMaxResult``)."""
    from mjquad.design import lmi

    return lmi.tau_max(topology(topology_spec), **options)


def delay_margin(topology_spec: str | Topology, gains: Gains | str, motor_tau: float = 0.0):
    """The exact delay margin [s] of a gain set on a graph (a ``MarginResult``); ``gains`` may be
    a preset name (``thesis-f-0.5``) or ``k2=a,b;k4=a,b,c,d``; ``motor_tau`` [s] puts a first-order
    actuator lag in front of every chain."""
    from mjquad.control.gains import parse_gains
    from mjquad.design import margin

    g = parse_gains(gains) if isinstance(gains, str) else gains
    return margin.delay_margin(topology(topology_spec), g, motor_tau)


def sweep(base: _sc.Scenario | str | Path, grid: dict, *, out: str | Path | None = None, draws: dict | None = None,
          fixed: dict | None = None, draw_seed: int = 0, workers: int | None = None, scheduler: str | None = None,
          keep_trajectories: bool = False, progress: bool = False, plugins=()):
    """Run a grid of scenarios and return its table as a pandas DataFrame (one row per run).

    ``base``: a Scenario, a preset name or a scenario TOML path. ``grid``: key path -> values, as a
    sweep file's ``[grid]`` (a list, ``{"range": [0, 16]}``, ``{"linspace": [a, b, n]}``,
    ``{"uniform": [a, b], "count": n}``), crossed in order; ``draws``: key path -> ``{"uniform":
    [a, b]}``, one value per run; ``fixed``: overrides of every run. ``out``: the sweep directory
    (resumed when it holds this sweep; default a temporary one, removed). ``workers`` local
    processes, or the Dask ``scheduler`` address; ``plugins``: modules every worker process
    imports first (``--plugin``: names or .py files whose registrations the scenarios use).
    Same as ``mjquad sweep`` (mjquad.sweep.grid).
    """
    import tempfile

    import pandas as pd

    from mjquad.sweep import grid as _grid
    from mjquad.sweep import runner as _runner

    sc = _scenario_of(base)
    label = base if isinstance(base, (str, Path)) else sc.name
    data = {"grid": dict(grid), "draws": dict(draws or {}), "set": dict(fixed or {}), "draw_seed": draw_seed}
    spec = _grid.from_dict(data, Path.cwd(), base=sc, base_label=str(label))
    with tempfile.TemporaryDirectory(prefix="mjquad-sweep-") as tmp:
        outcome = _runner.run(spec, out if out is not None else Path(tmp) / "sweep", workers=workers,
                              scheduler=scheduler, keep_trajectories=keep_trajectories, progress=progress,
                              plugins=plugins)
        return pd.read_parquet(outcome.table)
