"""The predictor baseline against the thesis law on ``thesis-f`` (topology f, gains thesis-f-0.5,
120 s, MuJoCo): consensus time at the design delay and the *measured* delay margin.

The margin is bisected on the actual delay (``scenario.with_delay(tau)``, gains unchanged) to
0.01 s: a run counts as converged when it completes with a consensus time (``t_c``, cutoff of the
preset); ``--strict`` also asks that the consensus error not grow (its peak over the last sixth of
the run below its peak over the sixth before). The result names the last converged and the first
non-converged delay, both run. A finite horizon overstates the margin: just past it the unstable
mode grows so slowly that the error still dips below the cutoff (thesis law, tau = 1.6 s: 2 mm at
120-180 s, 2.3 m at 360-420 s). The *exact* linear margins are printed beside: the thesis law's
(``design.margin``) and the predictor's, which for a constant delay is the thesis law's with the
network gains ``k expm(A_cl tau)`` -- the smallest tau with ``tau = margin(k expm(A_cl tau))``.

Measured (MuJoCo, 2026-12-13)::

    controller  t_c @ 0.5 s  margin, 120 s t_c only  margin, 360 s + not growing  exact linear
    thesis      43.17 s      1.73 / 1.74 s           1.49 / 1.50 s                1.4916 s
    predictor   43.05 s      1.92 / 1.93 s           1.69 / 1.70 s                1.6948 s

Rerun::

    .venv/bin/python -m mjquad.bench.predictor            # both controllers, two processes
    .venv/bin/python -m mjquad.bench.predictor --json out.json --duration 360 --strict --bracket 140 180
"""

from __future__ import annotations

import argparse
import json

from mjquad.core.parallel import pool_map

PRESET = "thesis-f"
CONTROLLERS = ("thesis", "predictor")
BRACKET_CS = (50, 300)  # delay bracket [s / 100]: converges at the low end, not at the high end


def run_at(controller: str, tau: float | None = None, duration: float | None = None, strict: bool = False) -> dict:
    """One run of the preset with ``controller`` at actual delay ``tau`` [s] (None: the preset's)."""
    import dataclasses

    import numpy as np

    from mjquad.core import metrics
    from mjquad.scenario import config as scenario
    from mjquad.sim import loop as sim

    sc = scenario.preset(PRESET)
    if tau is not None:
        sc = sc.with_delay(tau)
    if duration is not None:
        sc = dataclasses.replace(sc, duration=duration)
    r = sim.run(sc, controller=controller)
    m = r.metrics()
    e = np.array([metrics.consensus_error(x) for x in r.states])
    k = len(e) // 6
    growing = bool(e[-k:].max() >= e[-2 * k:-k].max())
    converged = r.status == "completed" and m["t_c"] is not None and not (strict and growing)
    return {"tau": sc.network.delay.tau, "duration": sc.duration, "status": r.status, "status_time": r.status_time,
            "t_c": m["t_c"], "final_error": m["final_error"], "growing": growing, "converged": converged}


def exact_margins() -> dict:
    """Exact linear delay margins [s] of both laws for the preset's topology and gains."""
    import numpy as np
    from scipy.linalg import expm
    from scipy.optimize import brentq

    from mjquad.control.gains import Gains
    from mjquad.control.predictor import closed_loop_matrix
    from mjquad.design.margin import delay_margin
    from mjquad.scenario import config as scenario

    sc = scenario.preset(PRESET)
    topo, g = scenario.build_topology(sc.topology), scenario.build_gains(sc, scenario.build_topology(sc.topology))

    def effective(tau: float) -> Gains:
        k2 = np.asarray(g.k2) @ expm(closed_loop_matrix(g.l2) * tau)
        k4 = np.asarray(g.k4) @ expm(closed_loop_matrix(g.l4) * tau)
        return Gains(tuple(k2), tuple(k4), g.l2, g.l4, g.yaw_pd, name=f"{g.name} predicted")

    thesis = delay_margin(topo, g).margin
    gap = lambda tau: delay_margin(topo, effective(tau)).margin - tau  # noqa: E731
    return {"thesis": thesis, "predictor": brentq(gap, 0.0, 4.0 * thesis, xtol=1e-6)}


def margin(controller: str, bracket_cs: tuple[int, int] = BRACKET_CS, duration: float | None = None,
           strict: bool = False) -> dict:
    """Bisect the measured delay margin [s] of ``controller`` to 0.01 s; every run is kept."""
    lo, hi = bracket_cs
    run = lambda tau: run_at(controller, tau, duration, strict)  # noqa: E731
    runs = [run(lo / 100), run(hi / 100)]
    if not runs[0]["converged"] or runs[1]["converged"]:
        return {"controller": controller, "margin": None, "runs": runs, "note": "bracket does not straddle the margin"}
    while hi - lo > 1:
        mid = (lo + hi) // 2
        runs.append(run(mid / 100))
        lo, hi = (mid, hi) if runs[-1]["converged"] else (lo, mid)
    return {"controller": controller, "margin": lo / 100, "first_not_converged": hi / 100, "runs": runs}


def measure(job: tuple) -> dict:
    """t_c at the preset's delay (0.5 s) and the measured margin of one controller."""
    controller, bracket, duration, strict = job
    return {"at_design_delay": run_at(controller), **margin(controller, bracket, duration, strict)}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the full record here")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, help="run length [s] for the margin runs (default: the preset's 120 s)")
    ap.add_argument("--strict", action="store_true", help="converged also needs a non-growing error")
    ap.add_argument("--bracket", type=int, nargs=2, default=BRACKET_CS, metavar=("LO", "HI"),
                    help="delay bracket in hundredths of a second (default %(default)s)")
    args = ap.parse_args(argv)
    jobs = [(c, tuple(args.bracket), args.duration, args.strict) for c in CONTROLLERS]
    out = dict(zip(CONTROLLERS, pool_map(measure, jobs, workers=args.workers, label="margins")))
    exact = exact_margins()
    print(f"{'controller':<11} {'t_c @ 0.5 s':>12} {'margin (converged / not)':>26} {'exact linear':>13}")
    for name, rec in out.items():
        rec["exact_margin"] = exact[name]
        print(f"{name:<11} {rec['at_design_delay']['t_c']!s:>12.8} "
              f"{rec['margin']!s:>12} / {rec.get('first_not_converged')!s:<12} {exact[name]:>12.4f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=1)
    return out


if __name__ == "__main__":
    main()
