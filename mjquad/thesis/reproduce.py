"""``mjquad reproduce``: regenerate the thesis's evidence and write ``report.md`` with figures.

Every number in the report is computed here, on this machine; only the thesis's own numbers are
constants (with their table or section). Each row carries a verdict: ``matches`` (within the
stated tolerance), ``differs by X``, or ``qualitative`` (the thesis gives a trend or a figure only,
and the row says whether the trend holds).

Modes. Full: the MuJoCo plant at the presets' rates (1 kHz). Quick (``--quick``, a few minutes):
the thesis's own plant (3.24) (``reference``) at a 100 Hz control and physics rate for chapter 5,
coarser grids, shorter chapter-6 runs; the errata section always runs on MuJoCo (at a 200 Hz
control rate in quick mode). The report's header says which settings produced it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

import mjquad
from mjquad.thesis import experiments as ex
from mjquad.scenario import config as S
from mjquad.core.parallel import pool_map
from mjquad.thesis import constants as C

# --------------------------------------------------------------------------- the thesis's numbers
THESIS_TAU_MAX_MS, THESIS_TC_S, THESIS_GAINS_AT_05 = C.TAU_MAX_MS, C.TC_S, C.GAINS_AT_05
THESIS_RING6_TC, THESIS_CASE2_FAIL, TABLE_5_5_TAUS = C.RING6_TC, C.CASE2_FAIL, C.TABLE_5_5_TAUS
DESIGN_TAU = 0.5  # s: mjquad's own gains for Tables 5.2-5.4 and 5.4.2

# --------------------------------------------------------------------------- tolerances
TOL_TAU_MAX = 0.002  # s: THESIS.md: the reconstruction reproduces every tau_max within 2 ms
TOL_TC = 0.01  # relative: 1 % (THESIS.md: ring(6) t_c to about 1 %)
TOL_SPREAD = 0.01  # absolute, on a relative spread (6.2.2): 1 percentage point


@dataclasses.dataclass(frozen=True)
class Settings:
    """How hard to try. ``plant``: chapter 5-6 runs; errata always run on MuJoCo."""

    quick: bool = False
    plant: str = "mujoco"
    workers: int | None = None
    progress: bool = False

    @property
    def ch5_rate(self) -> float | None:
        """Control (and, on the reference plant, physics) rate [Hz]; None: the presets' 1 kHz."""
        return 100.0 if self.quick else None

    @property
    def ch6_duration(self) -> float:
        return 60.0 if self.quick else 100.0

    @property
    def ch6_rate(self) -> float | None:
        """Control rate [Hz] of the chapter-6 runs; None: the presets' 1 kHz."""
        return 200.0 if self.quick else None

    def ch5(self, sc: S.Scenario) -> S.Scenario:
        """``sc`` on this mode's plant and rates (chapter 5)."""
        sc = dataclasses.replace(sc, plant=self.plant)
        if self.ch5_rate is None:
            return sc
        physics = self.ch5_rate if self.plant == "reference" else sc.physics_rate
        return dataclasses.replace(sc, control_rate=self.ch5_rate, physics_rate=physics, record_rate=10.0)

    def errata(self, sc: S.Scenario) -> S.Scenario:
        sc = dataclasses.replace(sc, plant="mujoco")
        return dataclasses.replace(sc, control_rate=200.0, record_rate=10.0) if self.quick else sc

    def describe(self) -> str:
        if not self.quick:
            return f"full: plant {self.plant} at the presets' rates (1 kHz physics and control)"
        return (f"quick: plant {self.plant}, {self.ch5_rate:g} Hz control for chapter 5, chapter-6 runs of "
                f"{self.ch6_duration:g} s at {self.ch6_rate:g} Hz control, coarse grids; errata on MuJoCo at 200 Hz control, 1 kHz physics")


@dataclasses.dataclass
class Table:
    """One report table: every cell a non-empty string."""

    title: str
    columns: list[str]
    rows: list[list[str]] = dataclasses.field(default_factory=list)
    notes: list[str] = dataclasses.field(default_factory=list)
    figures: list[str] = dataclasses.field(default_factory=list)

    def add(self, *cells) -> None:
        row = [_cell(c) for c in cells]
        if len(row) != len(self.columns):
            raise ValueError(f"{self.title}: {len(row)} cells for {len(self.columns)} columns")
        self.rows.append(row)

    def markdown(self) -> str:
        out = [f"## {self.title}", ""]
        out += [f"![{Path(f).stem}]({f})" for f in self.figures] + ([""] if self.figures else [])
        out += ["| " + " | ".join(self.columns) + " |", "|" + "---|" * len(self.columns)]
        out += ["| " + " | ".join(r) + " |" for r in self.rows]
        return "\n".join(out + [""] + [f"- {n}" for n in self.notes] + [""])


def _cell(x) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float):
        return "n/a" if not math.isfinite(x) else f"{x:.4g}"
    s = str(x).strip()
    return s if s else "n/a"


# --------------------------------------------------------------------------- verdicts and formats
def verdict(thesis: float, ours: float | None, tol: float, unit: str, relative: bool = False) -> str:
    """``matches`` within ``tol`` (relative to ``thesis`` if ``relative``), else ``differs by X``."""
    if ours is None or not math.isfinite(ours):
        return "differs: mjquad has no value (never settled or failed)"
    d = ours - thesis
    if abs(d) <= (tol * abs(thesis) if relative else tol) + 1e-12:
        return "matches"
    rel = f" ({d / thesis:+.1%})" if thesis else ""
    return f"differs by {d:+.4g} {unit}{rel}".replace("  ", " ")


def qualitative(holds: bool, claim: str) -> str:
    return f"qualitative: {claim} {'holds' if holds else 'does NOT hold'}"


def s_or_never(x) -> str:
    return "never settles" if x is None else f"{x:.2f}"


def _vec(v) -> str:
    return "[" + ", ".join(f"{x:.4f}" for x in v) + "]"


def _delta(base: float | None, other: float | None, unit: str) -> str:
    if base is None or other is None:
        return "differs: " + ("baseline" if base is None else "variant") + " never settles"
    d = other - base
    return "matches" if abs(d) < 1e-9 else f"differs by {d:+.4g} {unit}"


# --------------------------------------------------------------------------- LMI work (pool)
def _tau_max_point(topology: str) -> dict:
    from mjquad.design import lmi as design

    return design.tau_max(topology).as_dict()


def _design_point(arg) -> tuple:
    from mjquad.design import lmi as design

    topology, tau = arg
    g = design.design_gains(topology, tau)
    return g.k2, g.k4


def explicit(k2, k4) -> str:
    """The exact gains spec of designed k2, k4 (repr floats round-trip)."""
    return f"k2={','.join(map(repr, k2))};k4={','.join(map(repr, k4))}"


# --------------------------------------------------------------------------- runs
def _runs(settings: Settings, jobs: dict[str, S.Scenario], label: str) -> dict[str, dict]:
    rows = ex.run_all(list(jobs.values()), workers=settings.workers, progress=settings.progress, label=label)
    return dict(zip(jobs, rows))


def _table_51(gains: str, topology: str, tau: float = DESIGN_TAU) -> S.Scenario:
    base = S.preset("thesis-f")
    return dataclasses.replace(base.with_delay(tau), name=f"t52-{topology}", topology=topology, gains=gains)


def _case_e(gains: str, tau: float, duration: float) -> S.Scenario:
    """Section 5.4: topology e, initial conditions (5.6), cutoff 0.1 m, constant delay ``tau``."""
    base = dataclasses.replace(S.preset("thesis-f"), topology="e", initial=S.InitialConfig(preset="sphere-5.6"))
    return dataclasses.replace(base.with_delay(tau), name=f"e-{tau:g}", gains=gains, duration=duration)


def case2_delays(settings: Settings) -> tuple[float, ...]:
    if settings.quick:
        return (0.5, 1.0, 1.3, 1.4)
    return (0.05, 0.3, 0.5, 0.75, 1.0, 1.1, 1.2, 1.25, 1.3, 1.33, 1.35, 1.4, 1.5)


ERRATA = (
    ("1", "delayed v', w' from current angles (Appendix A.3)", {"fleet": {"derivative_source": "current"}}),
    ("2", "torque map (3.13) as printed", {"fleet": {"torque_map": "thesis"}}),
    ("4", "zero initial history (Simulink)", {"network": {"initial_history": "zero"}}),
    ("5", "vehicle-vehicle contacts on (the thesis ignores collisions)", {"fleet": {"vehicle_contacts": True}}),
    ("6", "g = 9.81 m/s^2 instead of the thesis's 9.8", {"gravity": 9.81}),
)


def _variant(sc: S.Scenario, change: dict) -> S.Scenario:
    out = {}
    for key, v in change.items():
        out[key] = dataclasses.replace(getattr(sc, key), **v) if isinstance(v, dict) else v
    return dataclasses.replace(sc, **out)


def plan_runs(settings: Settings, designed: dict[tuple, tuple]) -> dict[str, S.Scenario]:
    """Every chapter-5 and errata run, keyed, so they share one process pool."""
    jobs: dict[str, S.Scenario] = {}
    for t in THESIS_TC_S:
        jobs[f"t52:{t}:mjquad"] = settings.ch5(_table_51(explicit(*designed[(t, DESIGN_TAU)]), t))
        if t in THESIS_GAINS_AT_05:
            jobs[f"t52:{t}:thesis"] = settings.ch5(_table_51(THESIS_GAINS_AT_05[t], t))
    jobs["ring6:thesis"] = settings.ch5(S.preset("thesis-ring6"))
    for tau in TABLE_5_5_TAUS:
        jobs[f"t55:{tau}:thesis"] = settings.ch5(_case_e(f"thesis-e-{tau}", tau, 400.0))
        jobs[f"t55:{tau}:mjquad"] = settings.ch5(_case_e(explicit(*designed[("e", tau)]), tau, 400.0))
    for tau in case2_delays(settings):
        jobs[f"c2:{tau}:thesis"] = settings.ch5(_case_e("thesis-e-0.5", tau, 200.0))
        jobs[f"c2:{tau}:mjquad"] = settings.ch5(_case_e(explicit(*designed[("e", DESIGN_TAU)]), tau, 200.0))
    base = settings.errata(S.preset("thesis-f"))
    jobs["errata:base"] = base
    for num, _, change in ERRATA:
        jobs[f"errata:{num}"] = _variant(base, change)
    return jobs


# --------------------------------------------------------------------------- tables
def table_tau_max(tm: dict[str, dict], runs: dict, figures: Path) -> Table:
    t = Table("Tables 5.2-5.4: tau_max and t_c per topology (tau = 0.5 s, Table 5.1, cutoff 0.1 m)",
              ["case", "thesis tau_max [ms]", "mjquad tau_max [ms]", "tau_max verdict", "thesis t_c [s]",
               "t_c, mjquad gains [s]", "verdict (mjquad gains)", "t_c, thesis gains [s]", "verdict (thesis gains)"])
    for c in THESIS_TC_S:
        ours = tm[c]["tau_max"]
        tc_m = runs[f"t52:{c}:mjquad"]["t_c"]
        thesis_run = runs.get(f"t52:{c}:thesis")
        tc_t = thesis_run["t_c"] if thesis_run else None
        t.add(c, f"{THESIS_TAU_MAX_MS[c]:.0f}", f"{ours * 1e3:.0f}",
              verdict(THESIS_TAU_MAX_MS[c] / 1e3, ours, TOL_TAU_MAX, "s"), f"{THESIS_TC_S[c]:.1f}", s_or_never(tc_m),
              verdict(THESIS_TC_S[c], tc_m, TOL_TC, "s", relative=True),
              s_or_never(tc_t) if thesis_run else "gains not published",
              verdict(THESIS_TC_S[c], tc_t, TOL_TC, "s", relative=True) if thesis_run else "qualitative: no thesis gains")
    fastest = min(THESIS_TC_S, key=lambda c: runs[f"t52:{c}:mjquad"]["t_c"] or math.inf)
    t.add("trend", "n/a (trend row)", "n/a (trend row)", "n/a (trend row)", "d fastest", f"{fastest} fastest",
          qualitative(fastest == "d", "centralised case d is fastest"), "n/a (trend row)",
          "qualitative: thesis gains published for e and f only")
    from mjquad.viz import plots

    t.figures.append(str(plots.tau_max_bars(list(THESIS_TC_S), [tm[c]["tau_max"] for c in THESIS_TC_S],
                                            figures / "tau_max_cases.png", thesis_ms=THESIS_TAU_MAX_MS).name))
    t.notes += [f"tau_max: Theorem 1 (4.11), theta_i = 1, 1 ms grid; 'matches' within {TOL_TAU_MAX * 1e3:.0f} ms.",
                f"t_c: 'matches' within {TOL_TC:.0%}. mjquad gains: design_gains(topology, {DESIGN_TAU} s) (Clarabel); "
                "an LMI has many feasible points, so these gains differ from the thesis's and so does t_c.",
                "Thesis gains are published for case f (section 5.2) and case e (Table 5.5, tau = 0.5 s)."]
    return t


def table_ring(tm: dict[str, dict], runs: dict, figures: Path) -> Table:
    t = Table("Fig. 5.11: ring tau_max for 4-10 agents (the thesis gives a figure only)",
              ["agents", "mjquad tau_max [ms]", "verdict"])
    ns = list(range(4, 11))
    vals = [tm[f"ring:{n}"]["tau_max"] for n in ns]
    for k, (n, v) in enumerate(zip(ns, vals)):
        if n == 4:
            v_e = verdict(THESIS_TAU_MAX_MS["e"] / 1e3, v, TOL_TAU_MAX, "s")
            t.add(n, f"{v * 1e3:.0f}", f"{v_e} (ring(4) is case e: thesis {THESIS_TAU_MAX_MS['e']} ms)")
        else:
            t.add(n, f"{v * 1e3:.0f}", qualitative(v < vals[k - 1], "strict decrease from N - 1"))
    r6 = runs["ring6:thesis"]["t_c"]
    t.add("6: t_c, thesis gains (tau 0.3 s, cutoff 0.5 m)", f"t_c {s_or_never(r6)} s (thesis {THESIS_RING6_TC} s)",
          verdict(THESIS_RING6_TC, r6, TOL_TC, "s", relative=True))
    t.figures.append(_line_figure(figures / "ring_tau_max.png", {"mjquad": (ns, np.asarray(vals) * 1e3)},
                                  "agents N", "tau_max [ms]", "Ring topology: tau_max vs fleet size"))
    return t


def table_5_5(designed: dict, runs: dict, figures: Path) -> Table:
    from mjquad.control.gains import PRESETS

    t = Table("Table 5.5 / Fig. 5.18: gains designed at the actual delay, case e, (5.6), cutoff 0.1 m",
              ["tau [s]", "thesis k2", "thesis k4", "mjquad k2", "mjquad k4", "t_c thesis gains [s]",
               "t_c mjquad gains [s]", "verdict"])
    prev = {"thesis": math.inf, "mjquad": math.inf}
    for tau in TABLE_5_5_TAUS:
        g = PRESETS[f"thesis-e-{tau}"]
        k2, k4 = designed[("e", tau)]
        tc = {w: runs[f"t55:{tau}:{w}"]["t_c"] for w in ("thesis", "mjquad")}
        falls = all((tc[w] or math.inf) <= prev[w] for w in tc)
        t.add(f"{tau:g}", _vec(g.k2), _vec(g.k4), _vec(k2), _vec(k4), s_or_never(tc["thesis"]), s_or_never(tc["mjquad"]),
              qualitative(falls, "t_c falls as the design delay grows") if tau > TABLE_5_5_TAUS[0] else
              "qualitative: gains compared by what they do (THESIS.md), first row of the trend")
        prev = {w: tc[w] or math.inf for w in tc}
    tcs = {w: [runs[f"t55:{tau}:{w}"]["t_c"] or np.nan for tau in TABLE_5_5_TAUS] for w in ("thesis", "mjquad")}
    t.figures.append(_line_figure(figures / "table_5_5_tc.png", {f"{w} gains": (TABLE_5_5_TAUS, v) for w, v in tcs.items()},
                                  "design = actual delay tau [s]", "t_c [s]", "Case I: t_c vs delay (topology e)"))
    t.notes.append("Runs last 400 s (tau = 0.1 s gains are slow: their slowest root is about -0.006 1/s).")
    return t


def table_case2(designed: dict, runs: dict, settings: Settings, figures: Path) -> Table:
    from mjquad.design import margin
    from mjquad.network import topology
    from mjquad.control.gains import PRESETS, parse_gains

    t = Table("Section 5.4.2: gains designed at 0.5 s under actual delays up to failure (case e, (5.6))",
              ["actual delay [s]", "t_c thesis gains [s]", "status thesis gains", "t_c mjquad gains [s]",
               "status mjquad gains", "verdict"])
    delays = case2_delays(settings)
    for tau in delays:
        r = {w: runs[f"c2:{tau}:{w}"] for w in ("thesis", "mjquad")}
        stable = tau <= THESIS_CASE2_FAIL
        agrees = r["thesis"]["converged"] == stable
        t.add(f"{tau:g}", s_or_never(r["thesis"]["t_c"]), r["thesis"]["status"], s_or_never(r["mjquad"]["t_c"]),
              r["mjquad"]["status"], qualitative(agrees, f"thesis: {'converges' if stable else 'fails'} at this delay;"))
    top = topology.resolve("e")
    for who, g in (("thesis", PRESETS["thesis-e-0.5"]), ("mjquad", parse_gains(explicit(*designed[("e", DESIGN_TAU)])))):
        ok = [runs[f"c2:{tau}:{who}"]["converged"] for tau in delays]
        first_fail = next((tau for tau, c in zip(delays, ok) if not c), None)
        last_ok = max((tau for tau, c in zip(delays, ok) if c), default=None)
        m = margin.delay_margin(top, g).margin
        t.add(f"exact delay margin, {who} gains", "n/a (analytic)", "margin.py (every eigenvalue of L)", f"{m:.4f} s",
              f"sim: last converging {last_ok} s, first failing {first_fail} s", verdict(THESIS_CASE2_FAIL, m, 0.01, "s"))
    series = {f"tau {tau:g} s": (np.arange(len(runs[f"c2:{tau}:thesis"]["e_c"])), runs[f"c2:{tau}:thesis"]["e_c"])
              for tau in delays[:: max(1, len(delays) // 5)]}
    t.figures.append(_line_figure(figures / "case2_error.png", series, "t [s]", "e_c [m]",
                                  "Case II: thesis gains (0.5 s design) under other delays", logy=True))
    t.notes.append(f"Thesis: fails beyond {THESIS_CASE2_FAIL} s (found by hand). 'converged' = completed and "
                   "settled below the cutoff within 200 s; the margin verdict allows 0.01 s.")
    return t


# --------------------------------------------------------------------------- chapter 6
def _ch6_kw(settings: Settings) -> dict:
    return {"plant": settings.plant, "duration": settings.ch6_duration, "rate": settings.ch6_rate,
            "workers": settings.workers, "progress": settings.progress}


def _l2(row) -> str:
    return "n/a (diverged)" if row["l2_norm"] is None or row["status"] != "completed" else f"{row['l2_norm']:.4f}"


def table_621(settings: Settings, figures: Path) -> Table:
    taus = (0.05, 0.2, 0.35) if settings.quick else (0.01, 0.1, 0.2, 0.3, 0.35, 0.4)
    rows = ex.nominal_delay_sweep(taus, **_ch6_kw(settings))
    t = Table("Section 6.2.1: nominal delay (Theorem 2 gains, tau = 0.1 s, d = 0.01 s design; sine delays)",
              ["nominal tau [s]", "l2-norm [m s^0.5]", "t_c [s]", "status", "verdict"])
    prev = -math.inf
    for r in rows:
        l2 = r["l2_norm"] if r["status"] == "completed" else math.inf
        t.add(f"{r['tau']:g}", _l2(r), s_or_never(r["t_c"]), r["status"], qualitative(l2 >= prev, "l2-norm grows with tau"))
        prev = l2
    res = 0.05 if settings.quick else 0.01
    kw = {k: v for k, v in _ch6_kw(settings).items() if k != "progress"}
    fail = ex.failure_delay(0.1, 0.6, resolution=res, **kw)
    t.add("failure delay", f"first failing {fail['tau_fail']:g} s, bracket {fail['bracket']}", "n/a (bisection)",
          f"thesis {ex.THESIS_FAILURE_TAU} s", verdict(ex.THESIS_FAILURE_TAU, fail["tau_fail"], res, "s"))
    t.figures.append(_line_figure(figures / "ch6_nominal.png", {"mjquad": ([r["tau"] for r in rows],
                                  [r["l2_norm"] if r["status"] == "completed" else np.nan for r in rows])},
                                  "nominal delay tau [s]", "l2-norm [m s^0.5]", "Fig. 6.5: l2-norm vs nominal delay"))
    t.notes.append(f"Thesis: fails above {ex.THESIS_FAILURE_TAU} s; failure delay by bisection to {res} s "
                   f"('matches' within the resolution). l2-norm = sqrt(int e_c^2 dt) over {settings.ch6_duration:g} s.")
    return t


def table_622(settings: Settings) -> Table:
    bounds = (0.01, 0.05, 0.09) if settings.quick else (0.01, 0.03, 0.05, 0.07, 0.09)
    rows = ex.bound_sweep(bounds, **_ch6_kw(settings))
    t = Table("Section 6.2.2: delay bound d at tau = 0.1 s", ["d [s]", "l2-norm [m s^0.5]", "t_c [s]", "status", "verdict"])
    for r in rows:
        t.add(f"{r['d']:g}", _l2(r), s_or_never(r["t_c"]), r["status"], "qualitative: see the spread row")
    l2 = [r["l2_norm"] for r in rows if r["l2_norm"] is not None]
    spread = (max(l2) - min(l2)) / min(l2) if l2 else None
    t.add("spread (max - min) / min", f"{spread:.2%}" if spread is not None else "n/a", "n/a (summary row)",
          f"thesis {ex.THESIS_D_SPREAD:.1%}", verdict(100 * ex.THESIS_D_SPREAD, None if spread is None else 100 * spread,
                                                     100 * TOL_SPREAD, "percentage points"))
    t.notes.append(f"Thesis: {ex.THESIS_D_SPREAD:.1%} between max and min; 'matches' within {TOL_SPREAD:.0%} point.")
    return t


def table_623(settings: Settings) -> Table:
    rows = ex.sine_vs_random(**_ch6_kw(settings))
    t = Table("Section 6.2.3: sinusoidal vs bounded random delay (d = 0.05 s, tau = 0.1 s)",
              ["delay type", "l2-norm [m s^0.5]", "t_c [s]", "status", "verdict"])
    l2 = [r["l2_norm"] or math.inf for r in rows]
    close = abs(l2[0] - l2[1]) / min(l2) < 0.05
    for r in rows:
        t.add(r["model"], _l2(r), s_or_never(r["t_c"]), r["status"],
              qualitative(close, "'very little impact' (l2-norms within 5 %)"))
    return t


def table_63(settings: Settings) -> Table:
    sets = {"Theorem 2 (Table 6.1, thesis-tv-e)": "thesis-tv-e", "Theorem 1 at 0.1 s (Table 5.5, thesis-e-0.1)": "thesis-e-0.1"}
    rows = ex.theorem_comparison(sets, **_ch6_kw(settings))
    t = Table("Section 6.3 / Fig. 6.10: time-varying vs constant-delay design (tau = 0.1 s, d = 0.01 s sine)",
              ["gains", "l2-norm [m s^0.5]", "t_c [s]", "status", "verdict"])
    l2 = [r["l2_norm"] or math.inf for r in rows]
    for r in rows:
        t.add(r["gains"], _l2(r), s_or_never(r["t_c"]), r["status"],
              qualitative(l2[0] < l2[1], "the time-varying design beats the constant one"))
    return t


def table_loss(settings: Settings) -> Table:
    rates = (0.1, 0.3) if settings.quick else (0.05, 0.1, 0.2, 0.3, 0.5)
    rows = ex.loss_sweep(rates, **_ch6_kw(settings))
    t = Table("Beyond the thesis: packet loss on thesis-f (packet semantics)",
              ["loss model", "loss rate", "l2-norm [m s^0.5]", "t_c [s]", "dropped / sent", "verdict"])
    for r in rows:
        ch = r["channels"]
        drop = f"{sum(ch.get('dropped', [0]))} / {sum(ch.get('sent', [0]))}"
        t.add(r["model"], f"{r['p']:g}", _l2(r), s_or_never(r["t_c"]), drop, "qualitative: no thesis value (beyond the thesis)")
    return t


def table_semantics(settings: Settings) -> Table:
    rates = (50.0,) if settings.quick else (20.0, 50.0, 100.0)
    rows = ex.semantics_comparison(rates, **_ch6_kw(settings))
    t = Table("Beyond the thesis: signal vs packet semantics on thesis-f",
              ["semantics", "message rate [Hz]", "delay [s]", "l2-norm [m s^0.5]", "t_c [s]", "verdict"])
    for r in rows:
        t.add(r["semantics"], "control rate" if r["message_rate"] is None else f"{r['message_rate']:g}",
              f"{r['tau']:g}", _l2(r), s_or_never(r["t_c"]), "qualitative: no thesis value (beyond the thesis)")
    t.notes.append("Each packet run is paired with a signal run at tau + 1/(2 rate), the mean extra age of a held packet.")
    return t


def table_errata(runs: dict) -> Table:
    t = Table("Errata (THESIS.md 'Known errata'): measured effect on MuJoCo, thesis-f (tau = 0.5 s)",
              ["erratum", "variant", "t_c [s] (baseline -> variant)", "l2-norm (baseline -> variant)",
               "min separation [m]", "verdict (t_c)"])
    b = runs["errata:base"]
    for num, what, _ in ERRATA:
        v = runs[f"errata:{num}"]
        t.add(num, what, f"{s_or_never(b['t_c'])} -> {s_or_never(v['t_c'])}", f"{_l2(b)} -> {_l2(v)}",
              f"{b['min_separation']:.3g} -> {v['min_separation']:.3g}" if v["min_separation"] is not None else "n/a",
              _delta(b["t_c"], v["t_c"], "s") + ("" if v["status"] == "completed" else f" ({v['status']})"))
    t.add("3", "(4.19) implemented as printed", "see section 6.3", "see section 6.3", "n/a (a design erratum)",
          "qualitative: judged by what the gains do (section 6.3 table)")
    t.notes += ["Baseline: exact torque map, delayed derivatives, held initial history, no contacts, g = 9.8.",
                "Erratum 5: the minimum separation shows how close consensus drives the vehicles (the thesis "
                "ignores collisions); the variant turns vehicle-vehicle contacts on."]
    return t


# --------------------------------------------------------------------------- beyond the thesis: real vehicles
MOTOR_LAGS = (0.0, 0.0125, 0.025, 0.05, 0.1, 0.15)  # s: the margin-vs-lag table's grid
REAL_TITLE = "Beyond the thesis: real vehicles"


def margin_vs_lag(lags: Sequence[float] = MOTOR_LAGS) -> dict[str, list[float]]:
    """The exact delay margin [s] with a first-order motor lag, for thesis-f's gains on f and each of
    Table 5.5's on e: ``{gain preset: [margin at each lag]}``."""
    from mjquad.control.gains import PRESETS
    from mjquad.design import margin
    from mjquad.network import topology

    sets = [("thesis-f-0.5", "f")] + [(f"thesis-e-{tau}", "e") for tau in TABLE_5_5_TAUS]
    return {name: [margin.delay_margin(topology.resolve(case), PRESETS[name], s).margin for s in lags]
            for name, case in sets}


def table_margin_lag() -> Table:
    table = margin_vs_lag()
    t = Table(f"{REAL_TITLE}: exact delay margin [s] vs motor lag",
              ["motor lag [s]", *[f"{n} ({'f' if n.startswith('thesis-f') else 'e'})" for n in table]])
    for i, lag in enumerate(MOTOR_LAGS):
        t.add(f"{lag:g}", *[f"{v[i]:.4f}" for v in table.values()])
    t.notes.append("A first-order lag S a' = u - a in front of every chain's input (thrust on z, torques on x, y), "
                   "linearised at hover: d_S(s) = S s^(n+1) + d(s) (mjquad.design.margin). "
                   "`mjquad margin --topology f --gains thesis-f-0.5 --motor-tau 0,0.0125,0.025,0.05,0.1,0.15` prints the first column.")
    return t


def real_vehicles_settings(settings: Settings):
    """The ladder's settings: quick mode runs each rung once at thesis-f's delay (no delay search)."""
    from mjquad.thesis import ablate

    return ablate.Settings(bisect=not settings.quick, workers=settings.workers, progress=settings.progress)


def real_vehicles_scenario(settings: Settings) -> S.Scenario:
    """thesis-f on MuJoCo; quick mode: 60 s at 200 Hz control (t_c is about 43 s)."""
    sc = dataclasses.replace(S.preset("thesis-f"), plant="mujoco")
    return dataclasses.replace(sc, control_rate=200.0, record_rate=10.0, duration=60.0) if settings.quick else sc


def real_vehicles_controllers(sc: S.Scenario) -> dict[str, S.Scenario]:
    """The laws the ladder is flown with beside the thesis's: its options for real vehicles
    (station-keeping, integrals, disturbance observers: REALISTIC_PI_OPTIONS), the law as a 50 Hz
    outer loop over the se3 stack (its demand sent as a position offset), and thesis-f-realistic-pi's
    law (the law flying an onboard reference that the se3 stack, with its position integral,
    tracks); each stack at the fastest rate up to 500 Hz that divides the control rate and that
    50 Hz divides."""
    from mjquad.scenario.presets import REALISTIC_PI_OPTIONS
    from mjquad.scenario.schema import FlightStackConfig

    # the fastest rate up to the firmware's 500 Hz that divides the control rate and that 50 Hz divides
    rates = [sc.control_rate / n for n in range(1, int(sc.control_rate) + 1)]
    rate = next((r for r in rates if r <= 500.0 and abs(r / 50.0 - round(r / 50.0)) < 1e-9), None)
    if rate is None:
        raise ValueError(f"control_rate = {sc.control_rate:g} Hz: no stack rate up to 500 Hz divides it with the "
                         "law at 50 Hz")
    pi = S.preset("thesis-f-realistic-pi")
    return {"options": dataclasses.replace(sc, controller_options=REALISTIC_PI_OPTIONS),
            "flight_stack=se3": dataclasses.replace(sc, flight_stack=FlightStackConfig(kind="se3", rate=rate,
                                                                                     outer_rate=50.0)),
            "thesis-f-realistic-pi": dataclasses.replace(pi, flight_stack=dataclasses.replace(pi.flight_stack,
                                                                                             rate=rate))}


def table_real_vehicles(settings: Settings, figures: Path, sc: S.Scenario | None = None, ladder=None,
                        controllers: dict | None = None) -> Table:
    """The ladder of thesis-f per law (:func:`real_vehicles_controllers`; quick mode: the thesis
    law's alone), or of ``sc`` with ablate Settings ``ladder`` and ``controllers`` (``{label:
    scenario}``, none by default), as a report table."""
    from mjquad.thesis import ablate

    if sc is None:
        sc = real_vehicles_scenario(settings)
        if controllers is None and not settings.quick:  # quick mode: the thesis law's ladder alone
            controllers = real_vehicles_controllers(sc)
    result = ablate.ladder(sc, real_vehicles_settings(settings) if ladder is None else ladder, controllers)
    t = Table(f"{REAL_TITLE}: the realism ladder of {sc.name}{' per law' if controllers else ''} (mjquad ablate)",
              list(ablate.COLUMNS))
    for row in ablate.table_rows(result):
        t.add(*row)
    t.figures.append(ablate.figure(result, figures / "ablate.png").name)
    t.notes += [f"{sc.duration:g} s at {sc.control_rate:g} Hz control on {sc.plant}; every rung but 'ideal' flies "
                "per-rotor actuation; the effects and their values: mjquad.scenario.realism.EFFECTS.",
                "converged = completed and settled below the cutoff within the duration; 'convergence lost at' "
                "brackets the delay by bisection over network.delay.tau (real runs), 'linear margin' is "
                "mjquad margin with the rung's motor lag (over a stack: the z chain's law with an ideal stack)."
                + (" Quick mode: no delay search, and the thesis law alone (the full report flies the ladder again "
                   "per law: the options, the se3 stack, and thesis-f-realistic-pi's reference over it)." if settings.quick else "")]
    if controllers:
        t.notes.append("Each rung again per law, named 'rung (label)': "
                       + "; ".join(f"{label}: {_law(other)}" for label, other in controllers.items()) + ".")
    return t


def _law(sc: S.Scenario) -> str:
    """A law as the ladder flies it: the controller, its [controller] options and its stack."""
    opts = ", ".join(f"{k} = {v}" for k, v in sc.controller_options)
    fs = sc.flight_stack
    flies = ", flying an onboard reference" if fs.setpoints == "reference" else ""
    gains = f", K_i {', '.join(f'{v:g}' for v in fs.integral_gain)}" if fs.integral_gain is not None else ""
    stack = f"over the {fs.kind} stack at {fs.rate:g} Hz{gains}, the law at {fs.outer_rate:g} Hz{flies}" if fs.enabled else ""
    return " ".join(x for x in (sc.controller, f"({opts})" if opts else "", stack) if x)


# --------------------------------------------------------------------------- the thesis's future work
FUTURE_TITLE = "Beyond the thesis: its future work (output feedback, design under loss, tuned gains)"
_NEAR = ((0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (0.0, 1.0, 1.5), (0.0, -1.0, 1.0))  # one follower 0.5 m up: z excited
_LOSS_MAP = {"integrator": "Euler", "physics_rate": 200.0, "control_rate": 200.0, "network.semantics": "packet",
             "network.message_rate": 20.0, "network.loss.model": "bernoulli"}  # scripts/map-delay-loss-f.toml's


def _future_scenarios(settings: Settings, obs_margin: float, certified: dict) -> dict[str, S.Scenario]:
    """The runs that confirm each future-work result: thesis-f on MuJoCo (quick: 200 Hz control)."""
    base = S.preset("thesis-f")
    fast = {"control_rate": 200.0, "record_rate": 10.0} if settings.quick else {}
    obs = {"observer.state_source": "observer"}
    jobs = {"full": S.override(base, fast), "observer": S.override(base, {**fast, **obs}),
            "observer+noise": S.override(base, {**fast, **obs, "sensing.position_noise": 0.005, "sensing.rate": 100.0})}
    near = dataclasses.replace(base.initial, preset=None, positions=_NEAR)
    for frac in (0.9, 1.1):
        sc = S.override(base, {**fast, **obs, "network.delay.tau": frac * obs_margin, "record_rate": 10.0})
        jobs[f"observer at {frac:g}x margin"] = dataclasses.replace(sc, initial=near)
    for p, tau in certified.items():
        if p > 0 and tau > 0:
            jobs[f"loss {p:g}"] = S.override(base, {**_LOSS_MAP, "network.loss.p": p, "network.delay.tau": 0.9 * tau})
    return jobs


def table_future_work(settings: Settings) -> Table:
    """The thesis's future-work items 3 and 5 and gains tuned on the exact margin, each with its runs."""
    from mjquad.control.gains import PRESETS
    from mjquad.design import lmi, loss, tune
    from mjquad.design import observer as obs
    from mjquad.network import topology

    top, g = topology.case("f"), PRESETS["thesis-f-0.5"]
    ob = obs.design_observer(2.0, 10.0)
    obs_margin, plain = obs.observer_loop_margin(top, g, ob)
    ps = (0.0, 0.1, 0.3) if settings.quick else (0.0, 0.1, 0.2, 0.3, 0.5)
    bounds = {p: loss.loss_bound(top, p, 20.0) for p in ps}
    certified = {p: lmi.tau_max(top, loss=b, gains=g).tau_max for p, b in bounds.items()}
    best = {p: lmi.tau_max(top, loss=b).tau_max for p, b in bounds.items()}
    jobs = _future_scenarios(settings, obs_margin, certified)
    tuned = tune.tune(top, 0.5)
    for name, a in (("lmi", tuned.lmi), ("tuned", tuned.tuned)):  # thesis-f flown on each gain set
        jobs[f"gains {name}"] = dataclasses.replace(jobs["full"], gains=explicit(a.gains.k2, a.gains.k4))
    runs = ex.run_all(list(jobs.values()), settings.workers, settings.progress, "future work")
    r = dict(zip(jobs, runs))
    tc = {name: r[f"gains {name}"]["t_c"] for name in ("lmi", "tuned")}
    t = Table(FUTURE_TITLE, ["item", "result", "confirming runs (thesis-f, MuJoCo)", "verdict"])
    tcs = {k: r[k]["t_c"] for k in ("full", "observer", "observer+noise")}
    t.add("(3) output feedback: position measured only, onboard observer (decay 2, bandwidth 10 1/s)",
          f"t_c {s_or_never(tcs['full'])} full state, {s_or_never(tcs['observer'])} on the observer, "
          f"{s_or_never(tcs['observer+noise'])} with 5 mm noise at 100 Hz",
          "three runs", qualitative(all(v is not None for v in tcs.values()), "converges on position only"))
    below, above = r["observer at 0.9x margin"], r["observer at 1.1x margin"]
    t.add("(3) the observer loop's exact margin (separation: the plain loop's)",
          f"{obs_margin:.4f} s (plain {plain.margin:.4f} s)",
          f"0.9x: {below['status']}, t_c {s_or_never(below['t_c'])}; 1.1x: {above['status']}, t_c {s_or_never(above['t_c'])}",
          qualitative(below["converged"] and not above["converged"], "bracketed by 0.9x and 1.1x"))
    t.add("(5) loss design at p = 0 is Theorem 1", f"{best[0.0] * 1000:.0f} ms", "none (an LMI)",
          verdict(THESIS_TAU_MAX_MS["f"] / 1000, best[0.0], TOL_TAU_MAX, "s"))
    for p in ps[1:]:
        key = f"loss {p:g}"
        run = r.get(key)
        t.add(f"(5) delay certified at loss {p:g} (20 Hz, held; runs <= {bounds[p].run})",
              f"best gains {best[p] * 1000:.0f} ms; thesis-f-0.5 {certified[p] * 1000:.0f} ms",
              "no certified delay for these gains" if run is None else
              f"0.9x certified: {run['status']}, t_c {s_or_never(run['t_c'])}",
              qualitative(run is None or run["converged"], "runs inside the certified region converge"))
    t.add("tuned gains, case f at 0.5 s (objective margin, same decay)",
          f"exact margin {tuned.lmi.margin:.3f} s (LMI) -> {tuned.tuned.margin:.3f} s (tuned); "
          f"decay {tuned.tuned.decay:.4f} 1/s", f"t_c {s_or_never(tc['lmi'])} (LMI), {s_or_never(tc['tuned'])} (tuned)",
          qualitative(tuned.tuned.margin >= tuned.lmi.margin, "the tuned margin is at least the LMI design's"))
    t.notes += ["Observer: mjquad/design/observer.py (LMI region, residual-checked), [observer] state_source = "
                "'observer'; bracket runs start one follower 0.5 m up (the z mode that sets case f's margin).",
                "Loss: mjquad/design/loss.py (loss runs bounded over 120 s at confidence 0.99, Theorem 1 plus one "
                "S-procedure block); the runs use the delay x loss map's settings (Euler, 200 Hz, packets at 20 Hz). "
                "`mjquad scan loss --topology f --out DIR --message-rate 20 --gains thesis-f-0.5` draws tau_max vs p.",
                "Tuning: mjquad/design/tune.py (`mjquad tune --topology f`)."]
    return t


# --------------------------------------------------------------------------- figures
def _line_figure(path: Path, series: dict, xlabel: str, ylabel: str, title: str, logy: bool = False) -> str:
    from matplotlib.figure import Figure  # a detached figure: no pyplot, no global backend

    fig = Figure(figsize=(5.5, 3.2))
    ax = fig.subplots()
    for label, (x, y) in series.items():
        ax.plot(x, y, marker="o" if len(x) < 20 else None, ms=3, label=label)
    if logy:
        ax.set_yscale("log")
    ax.set(xlabel=xlabel, ylabel=ylabel, title=title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path.name


# --------------------------------------------------------------------------- the report
def _stage(name: str, fn: Callable, log: list, progress: bool):
    t0 = time.perf_counter()
    if progress:
        print(f"reproduce: {name} ...", flush=True)
    out = fn()
    log.append((name, time.perf_counter() - t0))
    return out


def reproduce(out_dir: str | Path, settings: Settings) -> Path:
    """Compute every table, write ``out_dir/report.md`` (+ PNGs, ``report.json``); returns the path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0, log = time.perf_counter(), []
    tops = list(THESIS_TC_S) + [f"ring:{n}" for n in range(4, 11)]
    stage = lambda name, fn: _stage(name, fn, log, settings.progress)  # noqa: E731
    tm = stage("tau_max (LMI)", lambda: dict(zip(tops, pool_map(_tau_max_point, tops, settings.workers, "tau_max", settings.progress))))
    points = [(c, DESIGN_TAU) for c in THESIS_TC_S] + [("e", tau) for tau in TABLE_5_5_TAUS if tau != DESIGN_TAU]
    designed = stage("gain design (LMI)", lambda: dict(zip(points, pool_map(_design_point, points, settings.workers, "design", settings.progress))))
    runs = stage("chapter-5 and errata runs", lambda: _runs(settings, plan_runs(settings, designed), "chapter 5 + errata"))
    tables = [
        stage("tables 5.2-5.4", lambda: table_tau_max(tm, runs, out)),
        stage("ring", lambda: table_ring(tm, runs, out)),
        stage("table 5.5", lambda: table_5_5(designed, runs, out)),
        stage("5.4.2", lambda: table_case2(designed, runs, settings, out)),
        stage("6.2.1", lambda: table_621(settings, out)),
        stage("6.2.2", lambda: table_622(settings)),
        stage("6.2.3", lambda: table_623(settings)),
        stage("6.3", lambda: table_63(settings)),
        stage("packet loss", lambda: table_loss(settings)),
        stage("semantics", lambda: table_semantics(settings)),
        table_errata(runs),
        stage("margin vs motor lag", table_margin_lag),
        stage("real vehicles (ablate)", lambda: table_real_vehicles(settings, out)),
        stage("future work", lambda: table_future_work(settings)),
    ]
    wall = time.perf_counter() - t0
    (out / "report.md").write_text(render(tables, settings, wall, log))
    (out / "report.json").write_text(json.dumps({"settings": dataclasses.asdict(settings), "wall_time": wall,
                                                 "tables": [dataclasses.asdict(t) for t in tables]}, indent=1) + "\n")
    return out / "report.md"


def render(tables: Sequence[Table], settings: Settings, wall: float, log: list) -> str:
    import mujoco

    head = [
        "# mjquad reproduction report",
        "",
        f"- mode: {settings.describe()}",
        f"- mjquad {mjquad.__version__}, mujoco {mujoco.__version__}, numpy {np.__version__}, "
        f"python {platform.python_version()}, {os.cpu_count()} CPU cores, workers {settings.workers or 'all cores'}",
        f"- wall time: {wall:.0f} s ({', '.join(f'{n} {s:.0f} s' for n, s in log)})",
        "- verdicts: 'matches' within the tolerance stated under each table; 'differs by X' (mjquad - thesis); "
        "'qualitative' where the thesis gives a trend or a figure only (the row says whether it holds).",
        "- every number is computed by this run; thesis numbers are quoted from THESIS.md with their tables.",
        "",
    ]
    return "\n".join(head) + "\n" + "\n".join(t.markdown() for t in tables)
