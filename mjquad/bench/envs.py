"""The vector env (``mjquad bench --only envs``): the cost per fleet-step of
:class:`mjquad.envs.vector.FleetVectorEnv` against the batched tick alone, measured alternately.

B fleets of thesis-f (one seed each) in both: the vector env steps them with the hover action
(``ticks`` control ticks a step: sensing, network, the agents' wrenches, physics, rewards and
observations); the batched tick alone (:class:`mjquad.sim.batch._BatchLoop`, as ``run_batch``
ticks it: sense, network, the thesis controller, record, physics) runs the same number of control
ticks. The first 0.75 s (past the delay) run untimed in both. The rest is cut into slices; in each
slice, in turn, the env's steps and the batch's ticks, so that load that comes and goes on a
shared machine largely cancels in the per-slice ratio, reported as median, min and max, for CPU
time (the process's, every thread's) and wall time. Not part of the tests.
"""

from __future__ import annotations

import dataclasses
import statistics
import time

import numpy as np

from mjquad.scenario import config as scenario
from mjquad.sim import batch as sim_batch
from mjquad.sim import loop as sim

GOAL_RATIO = 1.5  # the vector env's fleet-step at most 1.5x the batched tick's (its ticks alone)


def _timed(fn) -> np.ndarray:
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return np.array([time.perf_counter() - w0, time.process_time() - c0])


def bench(n_fleets: int = 64, ticks: int = 10, slices: int = 9, steps_per_slice: int = 10, nthread: int | None = None) -> dict:
    """Per fleet-step seconds of the vector env and of the batched tick alone, and their ratio."""
    import gymnasium as gym

    import mjquad.envs  # noqa: F401 - registers mjquad/Fleet-v0

    sc = scenario.preset("thesis-f")
    warm_ticks = int(round(0.75 * sc.control_rate))
    total = warm_ticks + slices * steps_per_slice * ticks
    sc = dataclasses.replace(sc, duration=(total + ticks) / sc.control_rate)
    env = gym.make_vec("mjquad/Fleet-v0", num_envs=n_fleets, vectorization_mode="vector_entry_point",
                       scenario=sc, ticks=ticks, nthread=nthread)
    _, info = env.reset(seed=0)
    hover = info["hover"]
    scs = [dataclasses.replace(sc, seed=i) for i in range(n_fleets)]
    loop = sim_batch._BatchLoop(scs, [sim.resolve(x) for x in scs], None, env.threads)
    spc, state = sc.steps_per_control, {"k": 0}

    def batched(n: int) -> None:
        for k in range(state["k"], state["k"] + n):
            loop.tick(k)
            loop.plant.step(spc)
        state["k"] += n

    def stepped(n: int) -> None:
        for _ in range(n):
            env.step(hover)

    batched(warm_ticks)
    stepped(warm_ticks // ticks)
    rows = []
    for _ in range(slices):
        e = _timed(lambda: stepped(steps_per_slice)) / (n_fleets * steps_per_slice)
        b = _timed(lambda: batched(steps_per_slice * ticks)) / (n_fleets * steps_per_slice)
        rows.append((e, b))
    if not loop.alive.all():  # pragma: no cover - thesis-f is stable
        raise RuntimeError(f"bench fleets did not complete: {loop.status}")
    ratio = [[float(e[j] / b[j]) for e, b in rows] for j in (0, 1)]
    med = lambda i, j: 1e6 * float(statistics.median(r[i][j] for r in rows))  # noqa: E731
    return {
        "fleets": n_fleets, "ticks_per_step": ticks, "nthread": env.threads, "slices": slices,
        "cpu_env_fleet_step_us": med(0, 1), "cpu_batched_ticks_us": med(1, 1),
        "cpu_ratio": statistics.median(ratio[1]), "cpu_ratio_min": min(ratio[1]), "cpu_ratio_max": max(ratio[1]),
        "wall_env_fleet_step_us": med(0, 0), "wall_batched_ticks_us": med(1, 0),
        "wall_ratio": statistics.median(ratio[0]), "wall_ratio_min": min(ratio[0]), "wall_ratio_max": max(ratio[0]),
        "goal_ratio": GOAL_RATIO,
    }
