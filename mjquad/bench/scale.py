"""Cost per vehicle-step from 4 to 1024 vehicles (``scripts/bench --only scale``).

For each N and each graph (``ring:N``, and ``rgg:N:R`` with R = 2.5 times the neighbour spacing
of the sphere-5.6 circle, so every follower keeps about four links at any N), the closed loop
(thesis-ring6's gains and delay, default settings: ``fleet.transmission = "auto"`` takes site
motors at 4 vehicles and xfrc_applied from 8, where site motors would make MuJoCo O(N^2)) is timed against bare ``mj_step`` of the same compiled model, alternated
(:func:`mjquad.bench.sim.alternate`). The per-vehicle cost is the loop's wall time per physics
step divided by N; the goal is that of 1024 vehicles within 2x that of 4. A fleet is composed
once per N (``fleet.build_cached``) and shared by both graphs. Last, one 1024-vehicle run of 10
simulated seconds on ``ring:1024``: status, wall time and peak resident memory.
"""

from __future__ import annotations

import dataclasses
import math
import resource
import time

from mjquad.bench.sim import alternate, load
from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim

SIZES = (4, 16, 64, 256, 1024)
GOAL_PER_VEHICLE_RATIO = 2.0


def rgg_radius(n: int) -> float:
    """2.5 chords of the followers' circle (radius 10 m, N - 1 followers) [m]: about four links each."""
    return 2.5 * 20.0 * math.sin(math.pi / (n - 1))


def scenario_for(n: int, graph: str, seconds: float, transmission: str = "auto") -> scenario.Scenario:
    base = scenario.preset("thesis-ring6")
    topo = f"ring:{n}" if graph == "ring" else f"rgg:{n}:{rgg_radius(n):.6g}"
    return dataclasses.replace(base, name=f"scale-{graph}-{n}", topology=topo, duration=seconds,
                               fleet=dataclasses.replace(base.fleet, transmission=transmission))


def _seconds(n: int) -> float:
    """Simulated seconds per timing: about 2e4 vehicle-steps, at least 0.1 s."""
    return max(0.1, round(20.0 / n, 1))


def per_vehicle(n: int, graph: str, repeats: int, transmission: str = "auto") -> dict:
    from mjquad.bench.sim import hover_steps

    sc = scenario_for(n, graph, _seconds(n), transmission)
    steps = int(round(sc.duration * sc.physics_rate))
    t0 = time.perf_counter()
    bare = hover_steps(sc, steps)  # composes (or reuses) the fleet
    compose = time.perf_counter() - t0
    r = alternate(lambda: sim.run(sc), bare, repeats)
    return {"topology": sim.resolve(sc).topology.name, "channels": sim.resolve(sc).topology.n_channels,
            "transmission": sc.fleet.transmission_for(n),
            "loop_us_per_vehicle_step": 1e6 * r["subject_s"] / (steps * n),
            "bare_us_per_vehicle_step": 1e6 * r["baseline_s"] / (steps * n),
            "loop_cpu_us_per_vehicle_step": 1e6 * r["subject_cpu_s"] / (steps * n),
            "bare_cpu_us_per_vehicle_step": 1e6 * r["baseline_cpu_s"] / (steps * n),
            "ratio_to_bare_mj_step": r["ratio"], "ratio_spread": [r["ratio_min"], r["ratio_max"]],
            "cpu_ratio_to_bare_mj_step": r["cpu_ratio"],
            "rounds": r["rounds"], "setup_s": compose}


def big_run(n: int = 1024, seconds: float = 10.0) -> dict:
    """One ``ring:n`` run of ``seconds``: status, wall time [s], peak RSS of this process [MB]."""
    sc = scenario_for(n, "ring", seconds)
    t0 = time.perf_counter()
    r = sim.run(sc)
    return {"n_agents": n, "sim_seconds": seconds, "status": r.status, "wall_s": time.perf_counter() - t0,
            "recorded_samples": int(r.times.size), "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def bench(repeats: int = 3, sizes=SIZES, big: bool = True) -> dict:
    out = {"load": load(), "transmission": "auto", "goal_1024_over_4": GOAL_PER_VEHICLE_RATIO}
    for graph in ("ring", "rgg"):
        rows = {n: per_vehicle(n, graph, repeats) for n in sizes}
        out[graph] = rows
        lo, hi = min(sizes), max(sizes)
        out[f"{graph}_per_vehicle_{hi}_over_{lo}"] = (rows[hi]["loop_us_per_vehicle_step"]
                                                      / rows[lo]["loop_us_per_vehicle_step"])
        out[f"{graph}_bare_per_vehicle_{hi}_over_{lo}"] = (rows[hi]["bare_us_per_vehicle_step"]
                                                           / rows[lo]["bare_us_per_vehicle_step"])
        out[f"{graph}_cpu_per_vehicle_{hi}_over_{lo}"] = (rows[hi]["loop_cpu_us_per_vehicle_step"]
                                                          / rows[lo]["loop_cpu_us_per_vehicle_step"])
    out["goal_met"] = all(out[f"{g}_per_vehicle_{max(sizes)}_over_{min(sizes)}"] <= GOAL_PER_VEHICLE_RATIO
                          for g in ("ring", "rgg"))
    out["xfrc_4"] = per_vehicle(min(sizes), "ring", repeats, "xfrc")  # the same route at every size
    if big:
        out["big_run"] = big_run()
    out["load_after"] = load()
    return out
