"""``gymnasium.make_vec("mjquad/Fleet-v0", num_envs=B)``: B fleets of one scenario in one process, each
:class:`~mjquad.envs.fleet.FleetEnv`'s own episode (the run's compiled tick, the agent's actions its
controller stage), stepped in turn.

Each sub-environment is FleetEnv's: the same spaces (per fleet), the same observation (the states as
measured, what the network delivered, its ages, the episode time), the same reward and termination
(the run's divergence checks, with ``crash_penalty``), truncated at the scenario's duration; the same
``controller`` and ``reward`` options. Autoreset is Gymnasium's ``NEXT_STEP``: the step after a
fleet's episode ended returns its reset observation (reward 0) and ignores its action, while the
other fleets fly on; it starts over from the initial state with an empty network history, seeded by
the next draw of the vector env's generator. What FleetEnv flies, the vector env flies (rotors,
sensing, wind, formations, faults, leader motions, flight stacks).

There are no subprocesses: a fleet's tick is the compiled tick's, called from this thread
(``mjquad bench --only envs`` measures a fleet-tick against bare ``mj_step``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mjquad.envs.fleet import FleetEnv, check_action

_SEEDS = 2**63 - 1  # an episode's seed is drawn from [0, this)


class FleetVectorEnv(VectorEnv):
    """``num_envs`` fleets of ``scenario`` (module docstring); ``ticks``, ``controller``, ``reward``,
    ``crash_penalty`` and ``overrides`` as for :class:`~mjquad.envs.fleet.FleetEnv`."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, scenario="thesis-f", num_envs: int = 64, *, ticks: int = 10, controller: str = "direct",
                 reward: str = "consensus", crash_penalty: float = 100.0, overrides: dict | None = None,
                 render_mode: str | None = None):
        if render_mode is not None:
            raise ValueError(f"render_mode = {render_mode!r}: the vector env does not render; expected None")
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r}: expected an integer >= 1")
        first = FleetEnv(scenario, ticks=ticks, controller=controller, reward=reward, crash_penalty=crash_penalty,
                         overrides=overrides)
        # the others share its resolved scenario: one validation, the same fleet
        self.envs = [first] + [FleetEnv(first.sc, ticks=ticks, controller=controller, reward=reward,
                                        crash_penalty=crash_penalty) for _ in range(num_envs - 1)]
        self.sc, self.num_envs, self.render_mode = first.sc, num_envs, None
        self.single_action_space, self.single_observation_space = first.action_space, first.observation_space
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.ended = None  # each fleet's episode ended at the last step: reset at this one

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Every fleet from its initial state, each with a seed drawn from ``seed``'s generator."""
        super().reset(seed=seed)
        seeds = self.np_random.integers(0, _SEEDS, size=self.num_envs)
        obs, infos = zip(*(env.reset(seed=int(s)) for env, s in zip(self.envs, seeds)))
        self.ended = np.zeros(self.num_envs, dtype=bool)
        return _stack(obs), _infos(infos)

    def step(self, actions):
        if self.ended is None:
            raise gym.error.ResetNeeded("step() before reset(): call reset() first")
        a = check_action(actions, self.action_space, "actions")
        b = self.num_envs
        obs, infos = [None] * b, [None] * b
        reward, terminated, truncated = np.zeros(b), np.zeros(b, dtype=bool), np.zeros(b, dtype=bool)
        for i, env in enumerate(self.envs):
            if self.ended[i]:  # NEXT_STEP: its reset observation, its action ignored
                obs[i], infos[i] = env.reset(seed=int(self.np_random.integers(0, _SEEDS)))
            else:
                obs[i], reward[i], terminated[i], truncated[i], infos[i] = env.step(a[i])
        self.ended = terminated | truncated
        return _stack(obs), reward, terminated, truncated, _infos(infos)

    def close_extras(self, **kwargs):
        for env in self.envs:
            env.close()
        self.ended = None


def _stack(obs) -> dict:
    return {k: np.stack([o[k] for o in obs]) for k in obs[0]}


def _infos(infos) -> dict:
    """Each key of FleetEnv's info as an array over the fleets (``reason`` as strings, '' for none)."""
    return {"t": np.array([i["t"] for i in infos]), "reason": np.array([i["reason"] for i in infos], dtype=object),
            "error": np.array([i["error"] for i in infos]), "hover": np.stack([i["hover"] for i in infos])}


def make_vec(scenario="thesis-f", num_envs: int = 64, **kw) -> FleetVectorEnv:
    """Gymnasium's ``vector_entry_point`` of ``mjquad/Fleet-v0``."""
    return FleetVectorEnv(scenario, num_envs, **kw)
