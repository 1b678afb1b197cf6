"""``mjquad ablate``: the realism ladder of a scenario on MuJoCo (issue 10, item 9).

Rungs: the scenario as given (``ideal``), each effect of :data:`mjquad.scenario.realism.EFFECTS`
alone on top of it, then all of them together (``all``). Per rung, one run at the scenario's own
delay gives t_c, the l2-norm, the final consensus error, the peak tilt, the fraction of time any
rotor is saturated and the minimum separation; then the delay at which convergence is lost is
bracketed by bisection over ``network.delay.tau`` (the gains are kept), every probe a real run.

Converged means: the run completed and its consensus error settled below the cutoff within the
scenario's duration (``t_c`` defined). A run just above the true margin that grows slowly, or one
just below it that settles after the duration, is therefore judged by what it did in that time.

The bracket starts at ``[tau, HI_FACTOR x the linear margin]`` (``tau`` the scenario's delay, the
margin from :func:`mjquad.design.margin.delay_margin` with the rung's motor lag), unless given.
Both ends are runs: if the low end fails the loss is reported as ``<= lo``, if the high end
converges as ``> hi``. Each bisection step halves the bracket; ``steps`` rounds leave a bracket
of width ``(hi - lo) / 2**steps``. The probes of every rung in a round share one process pool.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

from mjquad.core.errors import ConfigError
from mjquad.core.parallel import pool_map
from mjquad.scenario import realism
from mjquad.scenario.config import Scenario

HI_FACTOR = 1.25  # top of the default bracket: the rung's linear delay margin times this
DEFAULT_STEPS = 3
FILES = ("ablate.md", "ablate.json", "ablate.png")
METRICS = ("t_c", "l2_norm", "final_error", "max_tilt_deg", "saturated_fraction", "min_separation")
COLUMNS = ("rung", "status", "t_c [s]", "l2-norm [m s^0.5]", "final error [m]", "peak tilt [deg]",
           "rotor saturated [% of time]", "min separation [m]", "convergence lost at [s]", "linear margin [s]")


@dataclasses.dataclass(frozen=True)
class Settings:
    """How the ladder is run.

    Attributes:
        effects: names from ``EFFECTS`` (None: all, in the table's order).
        steps: bisection steps after the bracket's two ends (0: no bisection, only the ends).
        bracket: ``(lo, hi)`` [s] of the delay search; None: ``(tau, HI_FACTOR x linear margin)``.
        bisect: False skips the delay search (only the rung runs at the scenario's delay).
        workers: processes (None: every core).
        progress: progress lines on stderr.
    """

    effects: tuple[str, ...] | None = None
    steps: int = DEFAULT_STEPS
    bracket: tuple[float, float] | None = None
    bisect: bool = True
    workers: int | None = None
    progress: bool = False

    def __post_init__(self):
        if isinstance(self.steps, bool) or not isinstance(self.steps, int) or not 0 <= self.steps <= 20:
            raise ConfigError(f"steps = {self.steps!r}: expected an integer in [0, 20]")
        if self.bracket is not None:
            lo, hi = self.bracket
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
                raise ConfigError(f"bracket = {list(self.bracket)!r}: expected two delays 0 <= lo < hi [s]")
        if self.effects is not None:
            realism.check_names(self.effects)


def rungs(sc: Scenario, effects=None) -> dict[str, Scenario]:
    """``{"ideal": sc, effect: sc with it alone, ..., "all": sc with every one}`` (no ``all`` for
    a single effect: it would repeat that rung)."""
    names = list(realism.EFFECTS) if effects is None else realism.check_names(effects)
    out = {"ideal": sc}
    out.update({n: dataclasses.replace(realism.effect(sc, n), name=f"{sc.name}+{n}") for n in names})
    if len(names) > 1:
        out["all"] = dataclasses.replace(realism.realistic(sc, names), name=f"{sc.name}+all")
    return out


def motor_lag(sc: Scenario) -> float:
    """The first-order lag [s] the linear margin of a rung uses: the mean of the spin-up and
    spin-down constants in rotor mode (the margin's model has one constant), else 0."""
    f = sc.fleet
    if f.actuation != "rotors":
        return 0.0
    return f.motor_tau if f.motor_tau_down is None else 0.5 * (f.motor_tau + f.motor_tau_down)


def linear_margin(sc: Scenario) -> float:
    """The exact delay margin [s] of the rung's gains on its graph with its motor lag."""
    from mjquad.design import margin
    from mjquad.scenario.config import build_gains, build_topology

    topo = build_topology(sc.topology)
    return margin.delay_margin(topo, build_gains(sc, topo), motor_lag(sc)).margin


def probe(sc: Scenario) -> dict:
    """One run's figures (a module-level function: the process pool pickles it)."""
    from mjquad.sim import loop as sim

    r = sim.run(sc)
    s = r.summary()
    out = {k: s.get(k) for k in ("status", "status_time", "reason", "wall_time", *METRICS)}
    out["tau"] = float(sc.network.delay.tau)
    out["converged"] = s["status"] == "completed" and s["t_c"] is not None
    return out


def _search_start(sc: Scenario, settings: Settings, predicted: float) -> tuple[float, float]:
    if settings.bracket is not None:
        return tuple(map(float, settings.bracket))
    tau = float(sc.network.delay.tau)
    hi = HI_FACTOR * predicted if math.isfinite(predicted) else 4.0 * max(tau, 0.1)
    return tau, max(hi, 2.0 * tau, tau + 0.1)  # a margin below the scenario's delay: still a bracket above it


@dataclasses.dataclass
class _Search:
    """One rung's delay bisection: ``lo`` converged, ``hi`` failed (None while unknown)."""

    lo: float
    hi: float
    probes: list = dataclasses.field(default_factory=list)
    lo_ok: bool | None = None
    hi_ok: bool | None = None

    def record(self, tau: float, r: dict) -> None:
        self.probes.append({"tau": tau, "converged": r["converged"], "status": r["status"], "t_c": r["t_c"]})

    @property
    def valid(self) -> bool:
        return self.lo_ok is True and self.hi_ok is False

    def mid(self) -> float:
        return 0.5 * (self.lo + self.hi)

    def update(self, tau: float, converged: bool) -> None:
        if converged:
            self.lo = tau
        else:
            self.hi = tau

    def report(self) -> dict:
        if self.lo_ok is False:
            return {"lost_at": None, "bracket": [None, self.lo], "text": f"<= {self.lo:.3g} (the low end failed)"}
        if self.hi_ok:
            return {"lost_at": None, "bracket": [self.hi, None], "text": f"> {self.hi:.3g} (the high end converged)"}
        return {"lost_at": self.hi, "bracket": [self.lo, self.hi], "tolerance": self.hi - self.lo,
                "text": f"{self.lo:.3g} - {self.hi:.3g}"}


def ladder(sc: Scenario, settings: Settings = Settings()) -> dict:
    """Every rung's figures and delay bracket (JSON-ready); see the module docstring."""
    t0 = time.perf_counter()
    scen = rungs(sc, settings.effects)
    names = list(scen)
    predicted = {n: linear_margin(s) for n, s in scen.items()}
    base = dict(zip(names, _map(settings, [scen[n] for n in names], "ablate: every rung at the scenario's delay")))
    searches = _search(scen, predicted, base, settings) if settings.bisect else {}
    rows = []
    for n in names:
        row = {"rung": n, "overrides": _overrides(n, settings.effects), **base[n], "linear_margin": predicted[n],
               "motor_lag": motor_lag(scen[n])}
        if n in searches:
            row["convergence_lost"] = {**searches[n].report(), "probes": searches[n].probes}
        rows.append(row)
    return {"scenario": sc.name, "delay": float(sc.network.delay.tau), "duration": sc.duration,
            "control_rate": sc.control_rate, "physics_rate": sc.physics_rate, "cutoff": sc.cutoff,
            "settings": {"effects": list(settings.effects or realism.EFFECTS), "steps": settings.steps,
                         "bracket": None if settings.bracket is None else list(settings.bracket),
                         "hi_factor": HI_FACTOR, "bisect": settings.bisect},
            "rungs": rows, "wall_time": time.perf_counter() - t0}


def _map(settings: Settings, scenarios: list, label: str) -> list[dict]:
    return pool_map(probe, scenarios, settings.workers, label, settings.progress) if scenarios else []


def _search(scen: dict, predicted: dict, base: dict, settings: Settings) -> dict[str, _Search]:
    """The delay bisection of every rung, a round at a time: the low ends (the rung's own run when
    the bracket starts at its delay), the high ends where the low end converged, then the steps."""
    searches = {n: _Search(*_search_start(scen[n], settings, predicted[n])) for n in scen}
    for n, srch in searches.items():
        if srch.lo == scen[n].network.delay.tau:
            srch.lo_ok = base[n]["converged"]
            srch.record(srch.lo, base[n])
    todo = [n for n, srch in searches.items() if srch.lo_ok is None]
    for n, r in zip(todo, _map(settings, [scen[n].with_delay(searches[n].lo) for n in todo], "ablate: low ends")):
        searches[n].lo_ok = r["converged"]
        searches[n].record(searches[n].lo, r)
    todo = [n for n, srch in searches.items() if srch.lo_ok]  # a failed low end: lost at or below it
    for n, r in zip(todo, _map(settings, [scen[n].with_delay(searches[n].hi) for n in todo], "ablate: high ends")):
        searches[n].hi_ok = r["converged"]
        searches[n].record(searches[n].hi, r)
    for k in range(settings.steps):
        active = [n for n in scen if searches[n].valid]
        taus = [searches[n].mid() for n in active]
        label = f"ablate: bisection step {k + 1}/{settings.steps}"
        for n, t, r in zip(active, taus, _map(settings, [scen[n].with_delay(t) for n, t in zip(active, taus)], label)):
            searches[n].record(t, r)
            searches[n].update(t, r["converged"])
    return searches


def _overrides(rung: str, effects) -> dict:
    """The key paths a rung sets on top of the scenario."""
    names = {"ideal": [], "all": list(effects or realism.EFFECTS)}.get(rung, [rung])
    return {k: list(v) if isinstance(v, tuple) else v for k, v in realism.combined(names).items()}


# --------------------------------------------------------------------------- the table and the figure
def _num(x, fmt=".4g") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return format(x, fmt)


def table_rows(result: dict) -> list[list[str]]:
    """One row of :data:`COLUMNS` per rung, every cell a non-empty string."""
    out = []
    for r in result["rungs"]:
        sat = r.get("saturated_fraction")
        lost = r.get("convergence_lost")
        out.append([
            r["rung"], r["status"], _num(r["t_c"]) if r["t_c"] is not None else "never",
            _num(r["l2_norm"]), _num(r["final_error"]), _num(r["max_tilt_deg"]),
            "n/a (no rotor limits)" if sat is None else _num(100.0 * sat, ".3g"), _num(r["min_separation"]),
            "not searched" if lost is None else lost["text"], _num(r["linear_margin"]),
        ])
    return out


def markdown(result: dict) -> str:
    s = result["settings"]
    head = [f"# Realism ladder of {result['scenario']}", "",
            f"- delay {result['delay']:g} s, {result['duration']:g} s at {result['control_rate']:g} Hz control, "
            f"{result['physics_rate']:g} Hz physics, cutoff {result['cutoff']:g} m; wall time {result['wall_time']:.0f} s",
            "- converged: the run completed and its consensus error settled below the cutoff within the duration",
            f"- convergence lost: bisection over network.delay.tau, {s['steps']} steps from the bracket "
            + (f"{s['bracket']} s" if s["bracket"] else f"[delay, {s['hi_factor']:g} x linear margin]")
            + "; the loss lies between the last converged and the first failed probe",
            "- linear margin: mjquad margin with the rung's motor lag (the mean of spin-up and spin-down)", ""]
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(row) + " |" for row in table_rows(result)]
    return "\n".join(head + lines) + "\n"


def figure(result: dict, path: Path) -> Path:
    """Four panels per rung: t_c, peak tilt, minimum separation, and the delay bracket with the
    linear margin."""
    from matplotlib.figure import Figure  # detached: no pyplot, no global backend

    rows = result["rungs"]
    x = list(range(len(rows)))
    labels = [r["rung"] for r in rows]
    fig = Figure(figsize=(9, 6))
    axes = fig.subplots(2, 2).ravel()
    nan = float("nan")
    panels = (("t_c [s]", [r["t_c"] if r["t_c"] is not None else nan for r in rows]),
              ("peak tilt [deg]", [r["max_tilt_deg"] if r["max_tilt_deg"] is not None else nan for r in rows]),
              ("min separation [m]", [r["min_separation"] if r["min_separation"] is not None else nan for r in rows]))
    for ax, (title, ys) in zip(axes, panels):
        ax.bar(x, ys, color="tab:blue")
        ax.set_title(title, fontsize=9)
    ax = axes[3]
    for i, r in enumerate(rows):
        lost = r.get("convergence_lost")
        if lost and None not in lost["bracket"]:
            lo, hi = lost["bracket"]
            ax.plot([i, i], [lo, hi], color="tab:red", lw=6, solid_capstyle="butt", label="bracket" if i == 0 else None)
        ax.plot(i, r["linear_margin"], "k_", ms=14, mew=2, label="linear margin" if i == 0 else None)
    ax.set_title("delay at which convergence is lost [s]", fontsize=9)
    ax.legend(fontsize=7)
    for ax in axes:
        ax.set_xticks(x, labels, rotation=30, ha="right", fontsize=7)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"Realism ladder of {result['scenario']}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def write(result: dict, out_dir: str | Path) -> list[Path]:
    """``ablate.md``, ``ablate.json`` and ``ablate.png`` into ``out_dir``."""
    import json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "ablate.md").write_text(markdown(result))
    (out / "ablate.json").write_text(json.dumps(_finite(result), indent=1) + "\n")
    figure(result, out / "ablate.png")
    return [out / f for f in FILES]


def _finite(x):
    """JSON-ready: non-finite floats (an infinite margin) as null, tuples as lists."""
    if isinstance(x, dict):
        return {str(k): _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
