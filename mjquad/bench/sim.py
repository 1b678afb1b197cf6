"""Speed of the closed loop (called by ``scripts/bench``): wall time per simulated second of
``thesis-f`` and its ratio to bare ``mj_step`` of the same fleet, measured in the same run, plus
where a control tick's time goes, and the realistic loop (``thesis-f-realistic``: rotors, limits,
motor lag and whatever effects that preset has on) against the ideal one. Medians over repeats;
plain dicts, seconds."""

from __future__ import annotations

import dataclasses
import statistics
import time

import mujoco
import numpy as np

from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim
from mjquad.bench.design import median_seconds
from mjquad.control.thesis import ConsensusController, ControllerConfig, ThesisController


def _stage_times(sc: scenario.Scenario, ticks: int) -> dict:
    """Median microseconds per control tick of each stage of the loop (instrumented copy)."""
    setup = sim.resolve(sc)
    topo = setup.topology
    pl = sim.make_plant(setup)
    x0 = sim.initial_state(setup.positions, setup.euler)
    net = sim.make_network(sc, topo, x0)
    ctrl = ThesisController(sim.controller_context(setup, net.own_delay))
    stages = {k: [] for k in ("state", "publish", "deliver", "control", "torque_map", "mj_step")}
    clock = time.perf_counter
    for k in range(ticks):
        t = k / sc.control_rate
        t0 = clock(); s = pl.state()
        t1 = clock(); net.publish(t, s)
        t2 = clock(); d = net.deliver(t)
        t3 = clock(); cmd = ctrl.law(s, d.stacked)
        t4 = clock(); w = ctrl.wrench(cmd, s, pl.body_rates()); pl.apply(w.thrust, w.torques)
        t5 = clock(); pl.step(sc.steps_per_control)
        t6 = clock()
        for key, a, b in zip(stages, (t0, t1, t2, t3, t4, t5), (t1, t2, t3, t4, t5, t6)):
            stages[key].append(b - a)
    return {k: 1e6 * statistics.median(v) for k, v in stages.items()}


def _batched_control_us(sc: scenario.Scenario, batches=(1, 16, 64), ticks: int = 2000) -> dict:
    """Median microseconds of one controller evaluation for B fleets at once, and per fleet:
    the law is vectorised over a leading batch axis, so its Python overhead is paid once."""
    setup = sim.resolve(sc)
    topo = setup.topology
    ctrl = ConsensusController(ControllerConfig(setup.gains, sc.gravity), topo.receivers, topo.senders, topo.weights, topo.n_agents)
    rng = np.random.default_rng(0)
    out = {}
    for b in batches:
        s = rng.normal(scale=0.1, size=(b, topo.n_agents, 12))
        stacked = rng.normal(scale=0.1, size=(b, topo.n_agents + topo.n_channels, 12))
        times = []
        for _ in range(ticks):
            t0 = time.perf_counter()
            ctrl(s, stacked)
            times.append(time.perf_counter() - t0)
        med = 1e6 * statistics.median(times)
        out[b] = {"per_call_us": med, "per_fleet_us": med / b}
    return out


REALISTIC_GOAL = 1.5  # issue 10: the realistic loop costs at most 1.5x the ideal one


def _effects(sc: scenario.Scenario) -> list[str]:
    """What the realistic preset has on beyond the ideal loop (fleet keys and effect tables)."""
    f = sc.fleet
    on = [f"actuation={f.actuation}"] + (["rotor limits"] if f.actuator_limits else [])
    on += [f"motor_tau={f.motor_tau:g}"] if f.motor_tau else []
    on += [t for t in ("aero", "wind", "sensing", "mismatch") if getattr(getattr(sc, t, None), "enabled", False)]
    return on


def realistic(repeats: int = 5, sim_seconds: float = 5.0) -> dict:
    """``thesis-f-realistic`` against ``thesis-f`` for ``sim_seconds`` each, run alternately
    (ideal, realistic, ideal, ...) after one warm-up of each, so that a machine shared with other
    work loads both alike: the median ratio of each pair, its spread, and the medians."""
    ideal = dataclasses.replace(scenario.preset("thesis-f"), duration=sim_seconds)
    real = dataclasses.replace(scenario.preset("thesis-f-realistic"), duration=sim_seconds)
    sim.run(ideal), sim.run(real)  # warm-up: compiled vehicle specs, imports
    t_ideal, t_real = [], []
    for _ in range(repeats):
        for runs, sc in ((t_ideal, ideal), (t_real, real)):
            t0 = time.perf_counter()
            sim.run(sc)
            runs.append(time.perf_counter() - t0)
    ratios = [r / i for r, i in zip(t_real, t_ideal)]
    return {
        "effects": ", ".join(_effects(real)),
        "sim_seconds": sim_seconds,
        "repeats": repeats,
        "ideal_wall_per_sim_s": statistics.median(t_ideal) / sim_seconds,
        "realistic_wall_per_sim_s": statistics.median(t_real) / sim_seconds,
        "ratio_realistic_to_ideal": statistics.median(ratios),
        "ratio_min": min(ratios),
        "ratio_max": max(ratios),
        "goal_ratio": REALISTIC_GOAL,
    }


def bench(repeats: int = 3, sim_seconds: float = 10.0) -> dict:
    """thesis-f for ``sim_seconds`` on MuJoCo and on the reference plant, against bare mj_step."""
    sc = dataclasses.replace(scenario.preset("thesis-f"), duration=sim_seconds)
    loop = median_seconds(lambda: sim.run(sc), repeats) / sim_seconds
    ref = median_seconds(lambda: sim.run(sc, plant="reference"), repeats) / sim_seconds
    plant = sim.make_plant(sim.resolve(sc))
    steps = int(round(sim_seconds * sc.physics_rate))

    def bare():
        for _ in range(steps):
            mujoco.mj_step(plant.model, plant.data)

    bare_s = median_seconds(bare, repeats) / sim_seconds
    return {
        "scenario": "thesis-f",
        "sim_seconds": sim_seconds,
        "mujoco_wall_per_sim_s": loop,
        "reference_wall_per_sim_s": ref,
        "bare_mj_step_wall_per_sim_s": bare_s,
        "ratio_to_bare_mj_step": loop / bare_s,
        "real_time_factor": 1.0 / loop,
        "thesis_f_120s_wall_s": 120.0 * loop,
        "goal_120s_wall_s": 2.4,
        "per_tick_us": _stage_times(sc, 3000),
        "batched_control": _batched_control_us(sc),
        "realistic": realistic(max(5, repeats), sim_seconds),
    }
