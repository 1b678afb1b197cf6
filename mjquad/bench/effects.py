"""Cost of issue 10 C's effects in the closed loop (``mjquad bench --only effects``): thesis-f
(4 agents, 1 kHz) with each of aerodynamics' terms, wind, sensing and mismatch alone and all
together, against the same loop without them, measured alternately in one run. Microseconds per
control tick (tick plus its physics steps; the loop's own timing, no recording overhead differs),
the minimum over repeats (the least disturbed), and the ratio to the ideal loop."""

from __future__ import annotations

import dataclasses
import time

from mjquad.scenario import config as scenario
from mjquad.scenario import schema as S
from mjquad.sim import loop as sim

_SENSING = S.SensingConfig(position_noise=0.005, attitude_noise=0.0087, velocity_noise=0.02, rate_noise=0.01,
                           rate=100.0, latency=0.01)


def cases(sim_seconds: float) -> dict:
    base = dataclasses.replace(scenario.preset("thesis-f"), duration=sim_seconds)
    wind = S.WindConfig(mean=(2.0, 0.0, 0.0), sigma=0.5)
    one = {
        "ideal": {},
        "body_drag": {"aero": S.AeroConfig(body_drag=True)},
        "rotor_drag": {"aero": S.AeroConfig(rotor_drag=True)},
        "ground_effect": {"aero": S.AeroConfig(ground_effect=True)},
        "downwash": {"aero": S.AeroConfig(downwash=True)},
        "dryden_wind+body_drag": {"aero": S.AeroConfig(body_drag=True), "wind": wind},
        "sensing": {"sensing": _SENSING},
        "mismatch": {"mismatch": S.MismatchConfig(mass=0.05, spread=0.02)},
        "all": {"aero": S.AeroConfig(rotor_drag=True, body_drag=True, ground_effect=True, downwash=True),
                "wind": wind, "sensing": _SENSING, "mismatch": S.MismatchConfig(inertia=(0.05, 0.05, 0.05))},
    }
    return {k: dataclasses.replace(base, **v) for k, v in one.items()}


def _us_per_tick(sc) -> float:
    lp = sim._Loop(sim.resolve(sc), None)
    clock = time.perf_counter
    t0 = clock()
    for k in range(lp.n_ticks):
        lp.tick(k)
        lp.plant.step(sc.steps_per_control)
    return (clock() - t0) / lp.n_ticks * 1e6


def bench(repeats: int = 3, sim_seconds: float = 2.0) -> dict:
    runs = cases(sim_seconds)
    best = {k: float("inf") for k in runs}
    for _ in range(max(repeats, 1)):
        for name, sc in runs.items():
            best[name] = min(best[name], _us_per_tick(sc))
    ideal = best["ideal"]
    return {name: {"us_per_tick": us, "ratio_to_ideal": us / ideal, "extra_us": us - ideal} for name, us in best.items()}
