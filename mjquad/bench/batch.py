"""Batched fleets (``mjquad bench --only batch``): the cost per fleet-tick of :func:`mjquad.sim.batch.run_batch`
against bare ``mj_step`` of one fleet of the same model, measured alternately in the same run.

B copies of thesis-f, each with its own delay (``tau`` spread over 0.3-0.7 s) and seed, tick in
lockstep on ``nthread`` physics threads (default one, and every CPU for the largest B). The first
0.75 s (past the largest delay, while the fleets read the initial fill) run untimed; the rest of the
run is cut into slices (three per repeat); in each slice, in turn: bare ``mj_step`` of one fleet on its own
MjData for the slice's steps (the baseline), the batched loop over the slice's ticks
(construction excluded: compile and resolve are per batch, not per tick), and the batch's physics
alone (``mujoco.batch.Batch.step``, no controller or network), which splits a fleet-tick into
physics and the rest (state extraction, network, controller, recording). Ratios are taken within
a slice (so load that comes and goes on a shared machine largely cancels) and reported as median,
min and max over the slices, for wall time and for the process's CPU time (``cpu_*``: on a
machine shared with other work, CPU time is the steadier measure of cost); times are medians in
microseconds. Not part of the tests.

Measured 2026-12-13 on the project's 2-core CPU machine while four other helpers ran tests and
benches (load average 11-13), ``scripts/bench --only batch`` (1.25 s, 9 slices):

=================  =========  ==============  ================  ===============  ==========
B, nthread         bare [us]  fleet-tick      batch physics     CPU ratio        wall ratio
                   (CPU)      (CPU) [us]      alone (CPU) [us]  median (range)   median
=================  =========  ==============  ================  ===============  ==========
16, 1              22.2       50.1            21.8              2.28 (2.06-2.48) 6.7
64, 1              23.9       35.8            21.6              1.48 (1.44-1.66) 0.67
256, 1             22.2       33.1            22.1              1.47 (1.35-1.60) 4.6
256, 2             22.2       32.3            21.9              1.44 (1.23-1.50) 4.3
=================  =========  ==============  ================  ===============  ==========

(Before the network's interpolated reads wrote into reused buffers: 2.15, 1.56, 1.53, 1.48.)
Where the rest goes (CPU, steady state, physics stubbed out): the numpy tick costs 431 us at
B=64 (6.7 us a fleet) and 1110 us at B=256 (4.3 us a fleet; the thesis controller about 2/5,
the network about 1/4, state extraction 1/8); interleaved with the numpy tick, MuJoCo's steps
cost a few us more than alone (cache traffic between the steps). Wall time here swings with the
load (a sixth of a core per process): its ratios range from 0.67 to 6.7 and are not the figure.
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import time

import mujoco
import mujoco.batch  # Batch: the physics-only reference of the batched loop
import numpy as np

from mjquad.scenario import config as scenario
from mjquad.sim import batch as sim_batch
from mjquad.sim import loop as sim

GOAL_RATIO = 1.5  # issue 12, goal 3: a fleet-tick at most 1.5x bare mj_step of one fleet
MAX_TAU = 0.7  # s, the largest delay of the bench's fleets


def warmup_ticks(sc) -> int:
    """Ticks run before timing: past the largest delay, the steady state a long run spends its time in."""
    return int(round((MAX_TAU + 0.05) * sc.control_rate))


def _scenarios(n: int, sim_seconds: float) -> list[scenario.Scenario]:
    base = dataclasses.replace(scenario.preset("thesis-f"), duration=sim_seconds)
    return [scenario.override(base, {"network.delay.tau": 0.3 + (MAX_TAU - 0.3) * i / max(n - 1, 1), "seed": i})
            for i in range(n)]


def _timed(fn) -> np.ndarray:
    """(wall, CPU) seconds of ``fn()``; CPU is the process's (every thread's), which the other
    processes of a shared machine do not inflate the way they inflate wall time."""
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return np.array([time.perf_counter() - w0, time.process_time() - c0])


def _chunks(scs, setups, nthread: int, chunks: int) -> list[dict]:
    """Seconds per step / fleet-tick of bare mj_step, the batched loop and the batch's physics,
    measured in turn over ``chunks`` slices of the run (each slice: bare, batch, physics)."""
    sc, b = scs[0], len(scs)
    spc, n_ticks = sc.steps_per_control, int(round(sc.duration * sc.control_rate))
    plant = sim.make_plant(setups[0])
    loop = sim_batch._BatchLoop(scs, setups, None, nthread)
    phys = mujoco.batch.Batch(plant.model, b, nthread)
    phys.reset(keyframe=plant.fleet.hover_key)
    if plant.fleet.actuated:
        phys.bind("ctrl")[:] = np.tile(plant.fleet.hover_ctrl.ravel(), (b, 1))

    def batched(ks):
        for k in ks:  # _BatchLoop.run's body: tick, then step every fleet
            loop.tick(k)
            if k < n_ticks:
                loop.plant.step(spc)

    warm = warmup_ticks(sc)  # untimed: the first max-delay seconds read the initial fill
    batched(range(warm))
    out, size = [], -(-(n_ticks + 1 - warm) // chunks)
    for k0 in range(warm, n_ticks + 1, size):
        ks = range(k0, min(k0 + size, n_ticks + 1))
        bare = _timed(lambda: mujoco.mj_step(plant.model, plant.data, nstep=len(ks) * spc)) / len(ks)
        run = _timed(lambda: batched(ks)) / (b * len(ks))
        physics = _timed(lambda: phys.step(nstep=len(ks) * spc)) / (b * len(ks))
        out.append({"bare": bare, "fleet_tick": run, "physics": physics})
    if not loop.alive.all():  # pragma: no cover - thesis-f is stable at these delays
        raise RuntimeError(f"bench fleets did not complete: {loop.status}")
    return out


def _row(reps: list[dict], threads: int) -> dict:
    """Medians [us] and per-slice ratios of wall (index 0) and CPU (index 1) times."""
    med = {k: [1e6 * float(statistics.median(r[k][j] for r in reps)) for j in (0, 1)] for k in ("bare", "fleet_tick", "physics")}
    ratio = [[float(r["fleet_tick"][j] / r["bare"][j]) for r in reps] for j in (0, 1)]
    return {
        "nthread": threads,
        "cpu_bare_mj_step_us": med["bare"][1],
        "cpu_fleet_tick_us": med["fleet_tick"][1],
        "cpu_of_which_physics_us": med["physics"][1],
        "cpu_ratio_to_bare_mj_step": statistics.median(ratio[1]),
        "cpu_ratio_min": min(ratio[1]),
        "cpu_ratio_max": max(ratio[1]),
        "wall_bare_mj_step_us": med["bare"][0],
        "wall_fleet_tick_us": med["fleet_tick"][0],
        "wall_of_which_physics_us": med["physics"][0],
        "wall_ratio_to_bare_mj_step": statistics.median(ratio[0]),
        "wall_ratio_min": min(ratio[0]),
        "wall_ratio_max": max(ratio[0]),
        "slices": len(reps),
    }


def bench(batches=(16, 64, 256), repeats: int = 3, sim_seconds: float = 1.25, nthread: int = 1) -> dict:
    """Per fleet-tick cost of B batched thesis-f fleets against bare mj_step of one fleet, per B.

    ``nthread`` physics threads (default 1: a fleet-tick's cost against one mj_step, both on one
    core); with more than one CPU the largest B is also run on every CPU (``B=..,nthread=..``),
    whose wall time is what a batch takes there (its CPU time counts every thread). The headline
    ``ratio_to_bare_mj_step`` is the CPU-time ratio of the largest B at ``nthread`` (wall beside
    it): under load a short bare slice tends to run within one scheduler quantum while the longer
    batched slice is preempted, which biases wall time against the batch; CPU time has no such
    bias. The per-tick numpy cost is paid once per batch, so the ratio falls with B towards
    physics / bare.
    """
    cpus = os.cpu_count() or 1
    out = {"scenario": "thesis-f", "sim_seconds": sim_seconds, "goal_ratio": GOAL_RATIO, "cpus": cpus}
    runs = [(b, nthread, f"B={b}") for b in batches]
    if cpus > 1 and nthread != cpus:
        runs.append((max(batches), cpus, f"B={max(batches)},nthread={cpus}"))
    for b, threads, label in runs:
        scs = _scenarios(b, sim_seconds)
        setups = [sim.resolve(s) for s in scs]
        out[label] = _row(_chunks(scs, setups, threads, chunks=max(3, 3 * repeats)), threads)  # 3 slices a repeat
    top = out[f"B={max(batches)}"]
    out.update(headline_batch=max(batches), ratio_to_bare_mj_step=top["cpu_ratio_to_bare_mj_step"],
               wall_ratio_to_bare_mj_step=top["wall_ratio_to_bare_mj_step"],
               within_goal=bool(top["cpu_ratio_to_bare_mj_step"] <= GOAL_RATIO))
    return out
