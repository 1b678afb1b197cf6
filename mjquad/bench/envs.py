"""The vector env (``mjquad bench --only envs``): the cost of a fleet-tick of
:class:`mjquad.envs.vector.FleetVectorEnv` against bare ``mj_step`` of one fleet of the same model,
alternated (:func:`mjquad.bench.sim.alternate`: median and spread, CPU beside wall).

B fleets of a preset (thesis-f by default) are stepped with the hover action, ``ticks`` control
ticks a step: sensing, network, the agent's wrenches as the controller stage, physics, rewards and
observations. Each round steps every fleet ``steps`` times and, in turn, runs bare ``mj_step`` for
the same number of physics steps (B fleets' worth). The first 0.75 s of every fleet (past the
delay) run untimed; episodes are long enough that none ends while timed. Not part of the tests.
"""

from __future__ import annotations

import dataclasses

from mjquad.bench.sim import alternate, hover_steps, load
from mjquad.scenario import config as scenario

WARM_S = 0.75  # s of each fleet before timing: past the delay, into the steady state


def bench(base: str = "thesis-f", n_fleets: int = 16, ticks: int = 10, steps: int = 10, repeats: int = 3) -> dict:
    """Per fleet-tick seconds of the vector env against bare mj_step's, and their ratio."""
    import gymnasium as gym

    import mjquad.envs  # noqa: F401 - registers mjquad/Fleet-v0

    sc = scenario.preset(base)
    rate = float(sc.control_rate)
    warm = int(round(WARM_S * rate / ticks))
    rounds = 15 + 1  # the subject steps in alternate's warm-up and in at most 15 rounds
    sc = dataclasses.replace(sc, duration=(warm + rounds * steps + 1) * ticks / rate)
    env = gym.make_vec("mjquad/Fleet-v0", num_envs=n_fleets, vectorization_mode="vector_entry_point",
                       scenario=sc, ticks=ticks)
    _, info = env.reset(seed=0)
    hover = info["hover"]

    def stepped() -> None:
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(hover)
            if term.any() or trunc.any():  # pragma: no cover - the episodes outlast the rounds
                raise RuntimeError("bench fleets ended while timed")

    for _ in range(warm):
        env.step(hover)
    r = alternate(stepped, hover_steps(sc, n_fleets * steps * ticks * sc.steps_per_control), repeats)
    return {"scenario": base, "fleets": n_fleets, "ticks_per_step": ticks, "rounds": r["rounds"],
            "cpu_fleet_tick_over_bare": r["cpu_ratio"], "cpu_ratio_spread": [r["cpu_ratio_min"], r["cpu_ratio_max"]],
            "wall_fleet_tick_over_bare": r["ratio"], "wall_ratio_spread": [r["ratio_min"], r["ratio_max"]],
            "fleet_tick_wall_us": 1e6 * r["subject_s"] / (n_fleets * steps * ticks), "load": load()}
