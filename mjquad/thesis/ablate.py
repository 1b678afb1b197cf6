"""``mjquad ablate``: the realism ladder of a scenario on MuJoCo.

Rungs: the scenario as given (``ideal``), each effect of :data:`mjquad.scenario.realism.EFFECTS`
alone on top of it, then all of them together (``all``); with other controllers (``--controller``),
the whole ladder again for each (its rungs named ``"rung (label)"``). Per rung, one run at the scenario's own
delay gives t_c, the l2-norm, the final consensus error, the peak tilt, the fraction of time any
rotor is saturated and the minimum separation; then the delay at which convergence is lost is
bracketed by bisection over ``network.delay.tau`` (the gains are kept), every probe a real run.

Converged means: the run completed and its consensus error settled below the cutoff within the
scenario's duration (``t_c`` defined). A run just above the true margin that grows slowly, or one
just below it that settles after the duration, is therefore judged by what it did in that time.

The bracket starts at ``[tau, HI_FACTOR x the linear margin]`` (``tau`` the scenario's delay, the
margin from :func:`mjquad.design.margin.delay_margin` with the rung's motor lag), unless given.
Both ends are runs: if the low end fails the loss is reported as ``<= lo``, if the high end
converges as ``> hi``. Each bisection step halves the bracket; ``steps`` steps leave a bracket
of width ``(hi - lo) / 2**steps``. The rungs share one process pool; each submits its next probe
as soon as its last one returns.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
import os
import sys
import time
from pathlib import Path

from mjquad.core.errors import ConfigError
from mjquad.core.parallel import process_pool
from mjquad.scenario import realism
from mjquad.scenario.config import Scenario

HI_FACTOR = 1.25  # top of the default bracket: the rung's linear delay margin times this
DEFAULT_STEPS = 3
FILES = ("ablate.md", "ablate.json", "ablate.png")
METRICS = ("t_c", "l2_norm", "final_error", "max_tilt_deg", "saturated_fraction", "peak_rotor_thrust", "min_separation")
COLUMNS = ("rung", "status", "t_c [s]", "l2-norm [m s^0.5]", "final error [m]", "peak tilt [deg]",
           "rotor saturated [% of time]", "peak rotor thrust [N]", "min separation [m]", "convergence lost at [s]",
           "linear margin [s]")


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
    """The exact delay margin [s] of the rung's gains on its graph with its motor lag. Over a
    flight stack the law is the z chain's on every axis (control/thesis.py, ``setpoints``): the
    margin of that loop with an ideal stack (the stack's own dynamics and its sample-and-hold are
    not in it)."""
    from mjquad.design import margin
    from mjquad.scenario.config import build_gains, build_topology

    topo = build_topology(sc.topology)
    gains = build_gains(sc, topo)
    if sc.flight_stack.enabled:
        return margin.subsystem_margin("z", gains.l2, gains.k2, margin.loop_eigenvalues(topo)).margin
    return margin.delay_margin(topo, gains, motor_lag(sc)).margin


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
        self.probes.append({"tau": tau, "converged": r["converged"], "status": r["status"], "t_c": r["t_c"],
                            "wall_time": r["wall_time"]})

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


def with_controller(sc: Scenario, other: Scenario) -> Scenario:
    """``sc`` flown by ``other``'s controller: its name, its ``[controller]`` options and its stack."""
    return dataclasses.replace(sc, controller=other.controller, controller_options=other.controller_options,
                               flight_stack=other.flight_stack)


def ladder(sc: Scenario, settings: Settings = Settings(), controllers: dict | None = None) -> dict:
    """Every rung's figures and delay bracket (JSON-ready); see the module docstring.

    ``controllers``: ``{label: scenario}`` whose controller (``controller``, its ``[controller]``
    options and its ``[flight_stack]``) flies the whole ladder again, each rung then named
    ``"rung (label)"``; the scenario's own controller first, as ``"rung"``."""
    t0 = time.perf_counter()
    variants = {"": sc}
    for label, other in (controllers or {}).items():
        variants[label] = with_controller(sc, other)
    scen, effect = {}, {}
    for label, v in variants.items():
        for n, s in rungs(v, settings.effects).items():
            key = f"{n} ({label})" if label else n
            scen[key], effect[key] = s, n
    predicted = {n: linear_margin(s) for n, s in scen.items()}
    plans = {n: _plan(s, settings, predicted[n]) for n, s in scen.items()}
    done = _drive(plans, settings)
    rows = []
    for n, (base, search) in done.items():
        row = {"rung": n, "controller": scen[n].controller, "controller_options": dict(scen[n].controller_options),
               "flight_stack": scen[n].flight_stack.kind,
               "overrides": _overrides(effect[n], settings.effects), **base, "linear_margin": predicted[n],
               "motor_lag": motor_lag(scen[n])}
        if search is not None:
            row["convergence_lost"] = {**search.report(), "probes": search.probes}
        rows.append(row)
    return {"scenario": sc.name, "delay": float(sc.network.delay.tau), "duration": sc.duration,
            "control_rate": sc.control_rate, "physics_rate": sc.physics_rate, "cutoff": sc.cutoff,
            "settings": {"effects": list(settings.effects or realism.EFFECTS), "steps": settings.steps,
                         "bracket": None if settings.bracket is None else list(settings.bracket),
                         "hi_factor": HI_FACTOR, "bisect": settings.bisect},
            "rungs": rows, "wall_time": time.perf_counter() - t0}


def _plan(sc: Scenario, settings: Settings, predicted: float):
    """One rung as a generator: it yields the scenarios to run, is sent each one's :func:`probe`
    result, and returns ``(the run at the scenario's delay, its _Search or None)``."""
    base = yield sc
    if not settings.bisect:
        return base, None
    srch = _Search(*_search_start(sc, settings, predicted))
    low = base if srch.lo == sc.network.delay.tau else (yield sc.with_delay(srch.lo))
    srch.lo_ok = low["converged"]
    srch.record(srch.lo, low)
    if not srch.lo_ok:  # lost at or below the low end: nothing to bisect
        return base, srch
    high = yield sc.with_delay(srch.hi)
    srch.hi_ok = high["converged"]
    srch.record(srch.hi, high)
    for _ in range(settings.steps if srch.valid else 0):
        tau = srch.mid()
        r = yield sc.with_delay(tau)
        srch.record(tau, r)
        srch.update(tau, r["converged"])
    return base, srch


def _drive(plans: dict, settings: Settings) -> dict:
    """Run every rung's plan: in this process for one worker, else on one process pool that the
    rungs share as they go (a rung's next probe is submitted when its last one returns, so both
    cores stay busy without waiting for a round). Returns ``{rung: plan's return value}``."""
    out, count = {}, 0

    def advance(name, result=None):
        try:
            return plans[name].send(result)
        except StopIteration as stop:
            out[name] = stop.value
            return None

    def note(name, sc, r):
        nonlocal count
        count += 1
        if settings.progress:
            tc = "never" if r["t_c"] is None else f"{r['t_c']:.1f} s"
            print(f"ablate: {count} runs done; {name} at tau = {sc.network.delay.tau:.4g} s: {r['status']}, "
                  f"t_c {tc} ({r['wall_time']:.0f} s)", file=sys.stderr, flush=True)

    workers = max(1, min(settings.workers or os.cpu_count() or 1, len(plans)))
    if workers == 1:
        for name in plans:
            sc = advance(name)
            while sc is not None:
                r = probe(sc)
                note(name, sc, r)
                sc = advance(name, r)
        return {n: out[n] for n in plans}
    with process_pool(workers) as pool:
        pending = {}
        for name in plans:  # every rung's run at the scenario's delay first (the pool's queue is FIFO)
            sc = advance(name)
            pending[pool.submit(probe, sc)] = (name, sc)
        while pending:
            finished, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for fut in finished:
                name, sc = pending.pop(fut)
                note(name, sc, fut.result())
                nxt = advance(name, fut.result())
                if nxt is not None:
                    pending[pool.submit(probe, nxt)] = (name, nxt)
    return {n: out[n] for n in plans}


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
            "n/a (no rotors)" if sat is None else _num(100.0 * sat, ".3g"),
            "n/a (no rotors)" if r.get("peak_rotor_thrust") is None else _num(r["peak_rotor_thrust"]),
            _num(r["min_separation"]),
            "not searched" if lost is None else lost["text"], _num(r["linear_margin"]),
        ])
    return out


def markdown(result: dict) -> str:
    s = result["settings"]
    head = [f"# Realism ladder of {result['scenario']}", "",
            f"- delay {result['delay']:g} s, {result['duration']:g} s at {result['control_rate']:g} Hz control, "
            f"{result['physics_rate']:g} Hz physics, cutoff {result['cutoff']:g} m; wall time {result['wall_time']:.0f} s",
            "- converged: the run completed and its consensus error settled below the cutoff within the duration",
            (f"- convergence lost: bisection over network.delay.tau, {s['steps']} steps from the bracket "
             + (f"{s['bracket']} s" if s["bracket"] else f"[delay, {s['hi_factor']:g} x linear margin]")
             + "; the loss lies between the last converged and the first failed probe") if s["bisect"]
            else "- convergence lost: not searched (--no-bisect)",
            "- linear margin: mjquad margin with the rung's motor lag (the mean of spin-up and spin-down), of the "
            "thesis law (without [controller] options); over a flight stack, of the z chain's law on every axis with an "
            "ideal stack", ""]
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
