"""The predictor baseline against the thesis law on ``thesis-f`` (topology f, gains thesis-f-0.5,
120 s, MuJoCo): consensus time at the design delay and the *measured* delay margin.

The margin is bisected on the actual delay (``scenario.with_delay(tau)``, gains unchanged) to
0.01 s: a run counts as converged when it completes with a consensus time (``t_c``, cutoff of the
preset); the result names the last converged and the first non-converged delay, both run. Rerun::

    .venv/bin/python -m mjquad.bench.predictor            # both controllers, two processes
    .venv/bin/python -m mjquad.bench.predictor --json out.json
"""

from __future__ import annotations

import argparse
import json

from mjquad.core.parallel import pool_map

PRESET = "thesis-f"
CONTROLLERS = ("thesis", "predictor")
BRACKET_CS = (50, 300)  # delay bracket [s / 100]: converges at the low end, not at the high end


def run_at(controller: str, tau: float | None = None) -> dict:
    """One run of the preset with ``controller`` at actual delay ``tau`` [s] (None: the preset's)."""
    from mjquad.scenario import config as scenario
    from mjquad.sim import loop as sim

    sc = scenario.preset(PRESET)
    if tau is not None:
        sc = sc.with_delay(tau)
    r = sim.run(sc, controller=controller)
    m = r.metrics()
    return {"tau": sc.network.delay.tau, "status": r.status, "status_time": r.status_time, "t_c": m["t_c"],
            "final_error": m["final_error"], "converged": r.status == "completed" and m["t_c"] is not None}


def margin(controller: str, bracket_cs: tuple[int, int] = BRACKET_CS) -> dict:
    """Bisect the measured delay margin [s] of ``controller`` to 0.01 s; every run is kept."""
    lo, hi = bracket_cs
    runs = [run_at(controller, lo / 100), run_at(controller, hi / 100)]
    if not runs[0]["converged"] or runs[1]["converged"]:
        return {"controller": controller, "margin": None, "runs": runs, "note": "bracket does not straddle the margin"}
    while hi - lo > 1:
        mid = (lo + hi) // 2
        runs.append(run_at(controller, mid / 100))
        lo, hi = (mid, hi) if runs[-1]["converged"] else (lo, mid)
    return {"controller": controller, "margin": lo / 100, "first_not_converged": hi / 100, "runs": runs}


def measure(controller: str) -> dict:
    """t_c at the preset's delay (0.5 s) and the measured margin of one controller."""
    return {"at_design_delay": run_at(controller), **margin(controller)}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the full record here")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    out = dict(zip(CONTROLLERS, pool_map(measure, CONTROLLERS, workers=args.workers, label="margins")))
    print(f"{'controller':<11} {'t_c @ 0.5 s':>12} {'margin (converged / not)':>26}")
    for name, rec in out.items():
        print(f"{name:<11} {rec['at_design_delay']['t_c']!s:>12.8} "
              f"{rec['margin']!s:>12} / {rec.get('first_not_converged')!s:<12}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=1)
    return out


if __name__ == "__main__":
    main()
