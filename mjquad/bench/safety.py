"""Cost of collision avoidance: the closed loop of ``rendezvous-avoid`` with its
delay-aware filter against the same loop without it (``safety.mode = "off"``, contacts on in
both), measured alternately in the same run (A, B, A, B, ...) so that load drifts hit both;
the ratio's median and spread, and the filter's own cost per agent-tick (plain dicts, seconds
unless the key says us)."""

from __future__ import annotations

import dataclasses
import statistics
import time

import numpy as np

from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim


def _scenarios(sim_seconds: float) -> tuple[scenario.Scenario, scenario.Scenario]:
    on = dataclasses.replace(scenario.preset("rendezvous-avoid"), duration=sim_seconds)
    off = dataclasses.replace(on, safety=dataclasses.replace(on.safety, mode="off"))
    return on, off


def filter_cost_us(ticks: int = 2000) -> dict:
    """Median microseconds of one filtered tick minus the unfiltered law, per tick and per agent."""
    on, _ = _scenarios(1.0)
    setup = sim.resolve(on)
    x0 = sim.initial_state(setup.positions, setup.euler)
    net = sim.make_network(on, setup.topology, x0)
    inner = sim.make_controller(setup, own_delay=net.own_delay)
    filt = sim.make_controller(setup, own_delay=net.own_delay,
                               safety=sim.safety_settings(on, setup.topology, x0))
    rates = np.zeros((setup.topology.n_agents, 3))
    base, full = [], []
    for k in range(ticks):
        t = k / on.control_rate
        net.publish(t, x0)
        d = net.deliver(t)
        t0 = time.perf_counter()
        inner(t, x0, d, rates)
        t1 = time.perf_counter()
        filt(t, x0, d, rates)
        t2 = time.perf_counter()
        base.append(t1 - t0)
        full.append(t2 - t1)
    # the correction is recomputed every filt.every ticks: its cost on those ticks, and amortised
    every = filt.every
    upd = [f - b for k, (f, b) in enumerate(zip(full, base)) if k % every == 0]
    held = [f - b for k, (f, b) in enumerate(zip(full, base)) if k % every]
    per_update = 1e6 * statistics.median(upd)
    per_tick = 1e6 * (statistics.median(upd) + (every - 1) * statistics.median(held)) / every
    n = setup.topology.n_agents
    return {"law_us": 1e6 * statistics.median(base), "update_every_ticks": every,
            "filter_us_per_update": per_update, "filter_us_per_tick": per_tick,
            "filter_us_per_agent_tick": per_tick / n, "filter_us_per_agent_update": per_update / n, "n_agents": n}


def _block(lp, k0: int, ticks: int) -> float:
    """Wall time [s] of ``ticks`` control ticks of a loop (tick and physics), from tick ``k0``."""
    steps = lp.sc.steps_per_control
    t0 = time.perf_counter()
    for k in range(k0, k0 + ticks):
        lp.tick(k)
        lp.plant.step(steps)
    return time.perf_counter() - t0


def bench(repeats: int = 5, sim_seconds: float = 6.0, blocks: int = 12) -> dict:
    """The loop of rendezvous-avoid with and without the filter, built once each and stepped in
    alternating blocks of ticks (off, on, off, on, ...): the per-block wall-time ratio's median
    and spread (setup excluded; load drifts hit both sides alike)."""
    on, off = _scenarios(sim_seconds + 1.0)  # the recorder holds the warm-up ticks too
    loops = {name: sim._Loop(sim.resolve(sc), None) for name, sc in (("on", on), ("off", off))}
    n = int(round(sim_seconds * on.control_rate)) // blocks
    _block(loops["off"], 0, 50), _block(loops["on"], 0, 50)  # warm-up
    ratios, t_on, t_off = [], [], []
    for b in range(blocks):
        k0 = 50 + b * n
        a = _block(loops["off"], k0, n)
        c = _block(loops["on"], k0, n)
        t_off.append(a / n), t_on.append(c / n), ratios.append(c / a)
    return {
        "scenario": "rendezvous-avoid",
        "sim_seconds": sim_seconds,
        "blocks": blocks,
        "ticks_per_block": n,
        "tick_us_without": 1e6 * statistics.median(t_off),
        "tick_us_with": 1e6 * statistics.median(t_on),
        "ratio_median": statistics.median(ratios),
        "ratio_min": min(ratios),
        "ratio_max": max(ratios),
        "goal_ratio_max": 1.20,
        "filter": filter_cost_us(),
    }
