"""Timings of the LMI design (called by ``scripts/bench``); plain dicts, seconds."""

from __future__ import annotations

import statistics
import time

from mjquad.design import lmi as design
from mjquad.network import topology


def median_seconds(fn, repeats: int) -> float:
    """Median wall time [s] of ``fn()`` over ``repeats`` calls, after one warm-up call."""
    fn()  # warm-up: builds and caches the DPP problems
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench(repeats: int = 5, theta_scan: bool = False) -> dict:
    """Median seconds of one tau_max (case e, both subsystems, 1 ms) and decomposed vs full per N.

    ``theta_scan=True`` also times the full six-pair theta scan (Figs 5.27-5.38; minutes).
    """
    out = {"tau_max_e_s": median_seconds(lambda: design.tau_max("e"), repeats), "goal_s": 0.5}
    per_n = {}
    for n in range(4, 8):
        top = topology.ring(n)
        per_n[n] = {
            method: median_seconds(lambda m=method: design.tau_max(top, method=m), max(1, repeats // 2))
            for method in design.METHODS
        }
    out["ring_tau_max_s"] = per_n
    if theta_scan:
        from mjquad.design import scans

        t0 = time.perf_counter()
        scans.theta_scan(topology.case("e"))
        out["theta_scan_six_pairs_s"] = time.perf_counter() - t0
    return out


if __name__ == "__main__":  # pragma: no cover
    import json
    import sys

    print(json.dumps(bench(theta_scan="--theta-scan" in sys.argv), indent=1))
