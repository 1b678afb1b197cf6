"""Speed of the closed loop (called by ``scripts/bench``): wall time per simulated second of
``thesis-f`` against bare ``mj_step`` of the same model and integrator, measured in the same run.

Subject and baseline alternate (loop, bare, loop, bare, ...) and repeat until the median ratio
moves by less than 2 % between rounds (at least ``repeats`` rounds), so that a shared machine's
load falls on both alike; medians and the spread (min, max) of the ratios are reported, of wall
time and of this process's CPU time (the figure that holds on a loaded machine).

Figures: the presets' path (RK4 at 1 kHz, the fused tick, golden bits), the same with
``integrator = "Euler"`` (one model evaluation a step instead of four), and for each integrator the largest position gap to the reference
plant (3.24) over the full 120 s run (the goal: 1 cm). Plain dicts, seconds.
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import time

import mujoco
import numpy as np

from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim

GOAL_RATIO, GOAL_REAL_TIME = 1.5, 50.0


def load() -> dict:
    """The machine's load when measured (the bench's figures are ratios; load shifts them a little)."""
    one, five, _ = os.getloadavg()
    return {"cpus": os.cpu_count(), "loadavg_1min": one, "loadavg_5min": five}


def alternate(subject, baseline, repeats: int = 3, max_rounds: int = 15, tol: float = 0.02) -> dict:
    """Seconds of ``subject()`` and ``baseline()`` called alternately; rounds until the median
    ratio is stable to ``tol`` (at least ``repeats``, at most ``max_rounds``). One warm-up each.

    Wall and CPU time (``time.process_time``, this process) both: on a loaded machine a short
    baseline slice often runs within one scheduler quantum while the longer subject is preempted,
    so wall ratios read high; CPU ratios do not count the waiting."""
    subject(), baseline()
    subj, base, ratios, cpu_ratios, subj_cpu, base_cpu = [], [], [], [], [], []
    previous = None
    clock, cpu = time.perf_counter, time.process_time
    for k in range(max_rounds):
        t0, c0 = clock(), cpu()
        subject()
        t1, c1 = clock(), cpu()
        baseline()
        t2, c2 = clock(), cpu()
        subj.append(t1 - t0), base.append(t2 - t1), ratios.append((t1 - t0) / (t2 - t1))
        cpu_ratios.append((c1 - c0) / (c2 - c1)), subj_cpu.append(c1 - c0), base_cpu.append(c2 - c1)
        med = statistics.median(ratios)
        if k + 1 >= repeats and previous is not None and abs(med - previous) <= tol * previous:
            break
        previous = med
    return {"subject_s": statistics.median(subj), "baseline_s": statistics.median(base),
            "ratio": statistics.median(ratios), "ratio_min": min(ratios), "ratio_max": max(ratios), "rounds": len(ratios),
            "subject_cpu_s": statistics.median(subj_cpu), "baseline_cpu_s": statistics.median(base_cpu),
            "cpu_ratio": statistics.median(cpu_ratios), "cpu_ratio_min": min(cpu_ratios), "cpu_ratio_max": max(cpu_ratios)}


def hover_steps(sc: scenario.Scenario, steps: int):
    """mj_step alone on a plant of the scenario's model, from the hover keyframe each call and
    holding hover (site motors: the keyframe's ctrl; xfrc: m g upwards written once), so that no
    call falls to the floor and pays for contacts the closed loop never makes."""
    plant = sim.make_plant(sim.resolve(sc))
    fleet, model, data = plant.fleet, plant.model, plant.data

    def bare():
        mujoco.mj_resetDataKeyframe(model, data, fleet.hover_key)
        if not fleet.actuated:
            data.xfrc_applied[fleet.body_rows, 2] = fleet.mass * sc.gravity
        for _ in range(steps):
            mujoco.mj_step(model, data)

    return bare


def loop_vs_bare(sc: scenario.Scenario, repeats: int, controller=None) -> dict:
    """Wall per simulated second of ``sim.run(sc)`` (with ``controller``, a factory, where given)
    against bare mj_step, alternated."""
    steps = int(round(sc.duration * sc.physics_rate))
    r = alternate(lambda: sim.run(sc, controller=controller), hover_steps(sc, steps), repeats)
    return {"integrator": sc.integrator, "loop_wall_per_sim_s": r["subject_s"] / sc.duration,
            "bare_mj_step_wall_per_sim_s": r["baseline_s"] / sc.duration, "ratio_to_bare_mj_step": r["ratio"],
            "ratio_spread": [r["ratio_min"], r["ratio_max"]], "rounds": r["rounds"],
            "cpu_ratio_to_bare_mj_step": r["cpu_ratio"], "cpu_ratio_spread": [r["cpu_ratio_min"], r["cpu_ratio_max"]],
            "real_time_factor": sc.duration / r["subject_s"], "cpu_real_time_factor": sc.duration / r["subject_cpu_s"]}


def reference_gap(sc: scenario.Scenario, reference=None) -> tuple[float, object]:
    """Largest position difference [m] between MuJoCo and the reference plant over the run."""
    ref = reference if reference is not None else sim.run(sc, plant="reference")
    mj = sim.run(sc)
    return float(np.abs(mj.states[..., :3] - ref.states[..., :3]).max()), ref


def bench(repeats: int = 3, sim_seconds: float = 10.0, gap: bool = True) -> dict:
    """thesis-f for ``sim_seconds``: RK4 and Euler, each against bare mj_step of its own model; the
    reference-plant gaps over 120 s when ``gap``."""
    base = scenario.preset("thesis-f")
    sc = dataclasses.replace(base, duration=sim_seconds)
    out = {"scenario": "thesis-f", "sim_seconds": sim_seconds, "load": load(),
           "goal_ratio": GOAL_RATIO, "goal_real_time_factor": GOAL_REAL_TIME}
    out["rk4_fused"] = loop_vs_bare(sc, repeats)
    out["euler_fused"] = loop_vs_bare(dataclasses.replace(sc, integrator="Euler"), repeats)
    if gap:
        g_rk4, ref = reference_gap(base)
        g_euler, _ = reference_gap(dataclasses.replace(base, integrator="Euler"), ref)
        out["reference_gap_120s_m"] = {"RK4": g_rk4, "Euler": g_euler, "goal": 0.01}
    out["goals_met"] = {"rk4_ratio_le_1.5": out["rk4_fused"]["ratio_to_bare_mj_step"] <= GOAL_RATIO,
                        "rk4_cpu_ratio_le_1.5": out["rk4_fused"]["cpu_ratio_to_bare_mj_step"] <= GOAL_RATIO,
                        "euler_real_time_ge_50": out["euler_fused"]["real_time_factor"] >= GOAL_REAL_TIME,
                        "euler_cpu_real_time_ge_50": out["euler_fused"]["cpu_real_time_factor"] >= GOAL_REAL_TIME,
                        "rk4_real_time_ge_50": out["rk4_fused"]["real_time_factor"] >= GOAL_REAL_TIME}
    out["threads"] = threads(sc)
    out["realistic"] = realistic(max(5, repeats), min(sim_seconds, 5.0))
    out["load_after"] = load()
    return out


def path(sc: scenario.Scenario) -> str:
    """How the tick flies a run of ``sc``: ``compiled``, or ``compiled around a Python controller``
    (its controller stage called between the compiled halves of each tick)."""
    fused = sim._Loop(sim.resolve(sc), None).fused
    return "compiled" if fused.python is None else "compiled around a Python controller"


def presets(repeats: int = 3, sim_seconds: float = 5.0) -> dict:
    """Each preset for ``sim_seconds`` on its default path against bare mj_step of the same
    compiled model and integrator (:func:`loop_vs_bare`), and which path it took; then
    :func:`variants`."""
    out = {"sim_seconds": sim_seconds, "load": load(), "goal_ratio": GOAL_RATIO}
    for name in scenario.PRESETS:
        sc = scenario.preset(name)
        # faults inside the timed window (faults-f's first is at 5 s): the faulted path is what is timed
        faults = tuple(dataclasses.replace(fl, until=min(fl.until, 0.9 * sim_seconds) if fl.until is not None else None,
                                           time=min(fl.time, sim_seconds / 2)) for fl in sc.faults
                       if fl.time < sc.duration)[:1]
        sc = dataclasses.replace(sc, duration=sim_seconds, faults=faults)
        row = loop_vs_bare(sc, repeats)
        out[name] = {"path": path(sc), "ratio_to_bare_mj_step": row["ratio_to_bare_mj_step"],
                     "ratio_spread": row["ratio_spread"], "cpu_ratio_to_bare_mj_step": row["cpu_ratio_to_bare_mj_step"]}
    out["at_most_goal"] = sorted(n for n in scenario.PRESETS if out[n]["cpu_ratio_to_bare_mj_step"] <= GOAL_RATIO)
    out["variants"] = variants(repeats, sim_seconds)
    out["python_stage"] = python_stage(repeats, sim_seconds)
    out["load_after"] = load()
    return out


VARIANTS = {  # features beyond the presets, each against bare mj_step
    "crazyflie-f (rotors)": ("crazyflie-f", {}),
    "thesis-tv-random packets": ("thesis-tv-random", {"network.semantics": "packet"}),
    "thesis-tv-random packets 50 Hz 5 % loss": ("thesis-tv-random", {
        "network.semantics": "packet", "network.message_rate": 50.0, "network.loss.model": "bernoulli",
        "network.loss.p": 0.05}),
    "formation-v (offsets, separation and contact monitors)": ("formation-v", {}),
    "radio-f on packets at 100 Hz (a gated packet network)": ("radio-f", {
        "network.semantics": "packet", "network.message_rate": 100.0}),
    "thesis-f mismatch (inertia, mass)": ("thesis-f", {"mismatch.inertia": [0.05, 0.05, 0.05], "mismatch.mass": 0.05}),
    "thesis-f sensing (thesis-f-realistic's)": ("thesis-f", {
        "sensing.position_noise": 0.005, "sensing.attitude_noise": 0.0087, "sensing.velocity_noise": 0.02,
        "sensing.rate_noise": 0.01, "sensing.rate": 100.0, "sensing.latency": 0.01}),
    "crazyflie-f on the firmware's pid stacks": ("crazyflie-f", {"flight_stack.kind": "pid"}),
    "formation-v turning with its physical leader (yawed 40 deg)": ("formation-v", {
        "formation.frame": "leader", "initial.positions": [[0.0, 0.0, 1.0], [-3.0, 2.0, 1.0], [-3.0, -2.0, 1.5],
                                                           [-6.0, 0.0, 1.0]],
        "initial.euler_deg": [[0.0, 0.0, 40.0], [0.0, 0.0, 0.0], [0.0, 0.0, 10.0], [0.0, 0.0, -20.0]]}),
    "radio-f on packets at 100 Hz with 6 dB shadowing": ("radio-f", {
        "network.semantics": "packet", "network.message_rate": 100.0, "network.radio.shadowing": 6.0}),
}


def _hover(ctx):
    """A user's controller that only holds hover (the Python stage's own cost is then nil)."""
    from mjquad.control.protocol import Wrench

    w = np.zeros((ctx.topology.n_agents, 4))
    w[:, 0] = ctx.mass * ctx.gravity
    return lambda t, m, d, nu: Wrench(w.copy())


def python_stage(repeats: int = 3, sim_seconds: float = 5.0) -> dict:
    """A hover controller in Python on thesis-f and thesis-f-realistic, called between the compiled
    halves of each tick, against bare mj_step; microseconds a tick beside the ratios."""
    out = {}
    for name in ("thesis-f", "thesis-f-realistic"):
        sc = dataclasses.replace(scenario.preset(name), duration=sim_seconds)
        rows = {"default": loop_vs_bare(sc, repeats, controller=_hover)}
        out[name] = {f"{k}_{m}": row[m] for k, row in rows.items() for m in ("ratio_to_bare_mj_step", "ratio_spread")}
        out[name].update({f"{k}_us_per_tick": 1e6 * row["loop_wall_per_sim_s"] / sc.control_rate for k, row in rows.items()})
    return out


def variants(repeats: int = 3, sim_seconds: float = 5.0) -> dict:
    """Each of :data:`VARIANTS` for ``sim_seconds`` against bare mj_step of the same model
    (:func:`loop_vs_bare`)."""
    out = {}
    for name, (base, sets) in VARIANTS.items():
        sc = scenario.override(dataclasses.replace(scenario.preset(base), duration=sim_seconds), sets)
        rows = {"default": loop_vs_bare(sc, repeats)}
        out[name] = {"path": path(sc),
                     **{f"{k}_{m}": row[m] for k, row in rows.items()
                        for m in ("ratio_to_bare_mj_step", "ratio_spread", "cpu_ratio_to_bare_mj_step")}}
    return out


def threads(sc: scenario.Scenario, runs: int = 4) -> dict:
    """``runs`` runs of ``sc`` (seeds 0..runs-1) one after another, then on two threads
    (:func:`mjquad.sim.loop.run_many`), alternated twice: wall and CPU time, and whether the
    threaded results equal the sequential ones bit for bit."""
    scs = [dataclasses.replace(sc, seed=i) for i in range(runs)]
    rows, same = [], True
    for _ in range(2):
        for label, go in (("sequential", lambda: [sim.run(x) for x in scs]), ("threads_2", lambda: sim.run_many(scs, threads=2))):
            t0, c0 = time.perf_counter(), time.process_time()
            res = go()
            rows.append((label, time.perf_counter() - t0, time.process_time() - c0, res))
    seq = [r for r in rows if r[0] == "sequential"]
    thr = [r for r in rows if r[0] == "threads_2"]
    for a, b in zip(seq[-1][3], thr[-1][3]):
        same = same and np.array_equal(a.states, b.states)
    wall = {k: statistics.median(r[1] for r in rows if r[0] == k) for k in ("sequential", "threads_2")}
    cpu = {k: statistics.median(r[2] for r in rows if r[0] == k) for k in ("sequential", "threads_2")}
    return {"runs": runs, "sim_seconds_each": sc.duration, "wall_s": wall, "cpu_s": cpu,
            "speedup_wall": wall["sequential"] / wall["threads_2"], "bit_identical": bool(same)}


def hover_threads(sc: scenario.Scenario, fleets: int, steps: int, nthread: int):
    """:func:`hover_steps` of ``fleets`` fleets (``steps`` each) shared out over ``nthread``
    threads, each its own plant (MjData): what bare ``mj_step`` costs with the machine as busy as
    the threaded runs make it (the bindings release the GIL in mj_step)."""
    from concurrent.futures import ThreadPoolExecutor

    share = [fleets // nthread + (j < fleets % nthread) for j in range(nthread)]
    bares = [hover_steps(sc, steps) for _ in range(nthread)]

    def go():
        with ThreadPoolExecutor(nthread) as pool:
            list(pool.map(lambda j: [bares[j]() for _ in range(share[j])], range(nthread)))

    return go


def fleets(base: str = "thesis-f-realistic", b: int = 64, nthread: int = 2, sim_seconds: float = 5.0,
           repeats: int = 3) -> dict:
    """B runs of ``base`` (seeds 0..B-1, ``sim_seconds`` each) on ``nthread`` threads
    (:func:`mjquad.sim.loop.run_many`: compiled chunks release the GIL) against two baselines,
    each alternated with them (:func:`alternate`): bare ``mj_step`` of one fleet of the same
    compiled model for the B runs' steps on one thread, and the same steps shared out over the
    same threads (:func:`hover_threads`). The CPU ratio is the cost of a fleet-tick, every
    thread's CPU time counted, to a bare step's (each run's setup, about 3 ms of a cached model,
    included). Against one thread it also counts what two busy cores cost each other (shared
    cache and memory: bare mj_step itself costs about 13 % more CPU a step on two threads here);
    against the same threads it is the loop's own cost. The wall ratio is what the threads buy."""
    sc = dataclasses.replace(scenario.preset(base), duration=sim_seconds)
    scs = [dataclasses.replace(sc, seed=i) for i in range(b)]
    steps = int(round(sim_seconds * sc.physics_rate))
    go = lambda: sim.run_many(scs, threads=nthread)  # noqa: E731
    r = alternate(go, hover_steps(sc, b * steps), repeats)
    t = alternate(go, hover_threads(sc, b, steps, nthread), repeats)
    return {"scenario": base, "fleets": b, "nthread": nthread, "sim_seconds_each": sim_seconds,
            "cpu_per_fleet_tick_over_bare_same_threads": t["cpu_ratio"],
            "cpu_ratio_spread_same_threads": [t["cpu_ratio_min"], t["cpu_ratio_max"]],
            "cpu_per_fleet_tick_over_bare": r["cpu_ratio"], "cpu_ratio_spread": [r["cpu_ratio_min"], r["cpu_ratio_max"]],
            "bare_same_threads_cpu_over_one_thread": t["baseline_cpu_s"] / r["baseline_cpu_s"],
            "wall_over_bare": r["ratio"], "wall_ratio_spread": [r["ratio_min"], r["ratio_max"]],
            "wall_over_bare_divided_by_threads": r["ratio"] * nthread, "rounds": [r["rounds"], t["rounds"]],
            "fleets_wall_s": r["subject_s"], "bare_wall_s": r["baseline_s"], "load": load()}


REALISTIC_GOAL = 1.5  # the realistic loop costs at most 1.5x the ideal one


def _effects(sc: scenario.Scenario) -> list[str]:
    """What the realistic preset has on beyond the ideal loop (fleet keys and effect tables)."""
    f = sc.fleet
    on = [f"actuation={f.actuation}"] + (["rotor limits"] if f.actuator_limits else [])
    on += [f"motor_tau={f.motor_tau:g}"] if f.motor_tau else []
    on += [t for t in ("aero", "wind", "sensing", "mismatch") if getattr(getattr(sc, t, None), "enabled", False)]
    return on


def realistic(repeats: int = 5, sim_seconds: float = 5.0) -> dict:
    """``thesis-f-realistic`` against ``thesis-f``, alternated (:func:`alternate`): what the realistic
    run's extra stages (mixer, lag, aerodynamics, wind, sensing, mismatch) cost on the one tick."""
    ideal = dataclasses.replace(scenario.preset("thesis-f"), duration=sim_seconds)
    real = dataclasses.replace(scenario.preset("thesis-f-realistic"), duration=sim_seconds)
    r = alternate(lambda: sim.run(real), lambda: sim.run(ideal), repeats)
    return {
        "effects": ", ".join(_effects(real)), "sim_seconds": sim_seconds,
        "realistic_wall_per_sim_s": r["subject_s"] / sim_seconds, "ideal_wall_per_sim_s": r["baseline_s"] / sim_seconds,
        "ratio_realistic_to_ideal": r["ratio"], "ratio_spread": [r["ratio_min"], r["ratio_max"]],
        "cpu_ratio_realistic_to_ideal": r["cpu_ratio"], "cpu_ratio_spread": [r["cpu_ratio_min"], r["cpu_ratio_max"]],
        "rounds": r["rounds"], "goal_ratio": REALISTIC_GOAL,
    }
