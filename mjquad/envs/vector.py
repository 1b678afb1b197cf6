"""``gymnasium.make_vec("mjquad/Fleet-v0", num_envs=B)``: B fleets of one scenario in one process,
stepped together by the batched tick (:mod:`mjquad.sim.batch`: one MuJoCo batch on threads, one
vectorised network), not B environments in subprocesses.

Each sub-environment is :class:`~mjquad.envs.fleet.FleetEnv`'s: the same spaces (per fleet), the
same observation (the states, what the network delivered, its ages, the episode time), the same
reward (minus the consensus error times the step's duration) and termination (the run's divergence
checks, with ``crash_penalty``), truncated at the scenario's duration. Autoreset is Gymnasium's
``NEXT_STEP``: the step after a fleet's episode ended returns its reset observation (reward 0) and
ignores its action, while the other fleets fly on; its vehicles start over from the initial state
and its network from an empty history (its delay and loss draws go on from its stream).

What the batched tick flies is what the vector env offers: the ideal vehicle with wrench
actuation, any delay or loss model and message rate, signal or packet semantics, the mujoco or
reference plant. A scenario with another feature (sensing, wind, rotors, formations, faults, a
prescribed leader motion, ...) is refused with a ValueError naming its key; its fleets run one by
one with ``vectorization_mode="sync"``.
"""

from __future__ import annotations

import dataclasses
import os

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mjquad.control.protocol import Wrench
from mjquad.core.errors import ConfigError
from mjquad.envs.episode import scenario_of
from mjquad.envs.fleet import check_action, check_common, hover, observation_space, wrench_box


def _refusal(sc) -> str | None:
    from mjquad.sim import batch

    key = batch.unsupported(sc)
    if key is None and sc.leader.motion != "physical":
        key = "leader.motion"  # a prescribed motion runs on one clock; the fleets' episodes do not
    return key


class FleetVectorEnv(VectorEnv):
    """``num_envs`` fleets of ``scenario`` (module docstring); ``ticks``, ``crash_penalty`` and
    ``overrides`` as for :class:`~mjquad.envs.fleet.FleetEnv`; ``nthread``: physics threads
    (default: every CPU, at most ``num_envs``)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, scenario="thesis-f", num_envs: int = 64, *, ticks: int = 10, crash_penalty: float = 100.0,
                 nthread: int | None = None, overrides: dict | None = None, render_mode: str | None = None):
        check_common(ticks, "direct", crash_penalty, None)
        if render_mode is not None:
            raise ValueError(f"render_mode = {render_mode!r}: the vector env does not render; expected None")
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r}: expected an integer >= 1")
        if nthread is not None and (isinstance(nthread, bool) or not isinstance(nthread, int) or nthread < 1):
            raise ValueError(f"nthread = {nthread!r}: expected an integer >= 1")
        self.sc = scenario_of(scenario, dict(overrides or {}))
        key = _refusal(self.sc)
        if key is not None:
            raise ValueError(f"scenario {self.sc.name!r} sets {key}, which the batched tick does not fly; "
                             "use gymnasium.make_vec(..., vectorization_mode='sync')")
        from mjquad.scenario.config import build_topology

        topo = build_topology(self.sc.topology)
        self.n, self.e = topo.n_agents, topo.n_channels
        self.num_envs, self.ticks, self.crash_penalty = num_envs, ticks, float(crash_penalty)
        self.threads = min(num_envs, os.cpu_count() or 1) if nthread is None else nthread
        self.single_action_space = wrench_box(self.sc, self.n, False)
        self.single_observation_space = observation_space(self.n, self.e)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.rate = float(self.sc.control_rate)
        self.limit = int(round(self.sc.duration * self.rate))  # an episode's ticks
        self.hover = hover(self.sc, self.n)
        self.loop, self.render_mode = None, None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Every fleet from its initial state, each with a seed drawn from ``seed``'s generator."""
        from mjquad.sim import batch
        from mjquad.sim import loop as solo

        super().reset(seed=seed)
        seeds = self.np_random.integers(0, 2**63 - 1, size=self.num_envs)
        scenarios = [dataclasses.replace(self.sc, seed=int(x)) for x in seeds]
        try:
            self.loop = batch._BatchLoop(scenarios, [solo.resolve(x) for x in scenarios], None, self.threads, record=False)
        except ConfigError as exc:
            raise ValueError(str(exc)) from None
        self.loop.ctrl = None  # the agent's actions are the controller stage
        self.k = 0
        self.start = np.zeros(self.num_envs, dtype=np.int64)  # each fleet's episode's first tick
        self.ended = np.zeros(self.num_envs, dtype=bool)  # its episode ended at the last step: reset at this one
        self.seen = self.loop.sense(0)
        return self._observation(), self._info(np.zeros(self.num_envs, dtype=bool))

    def step(self, actions):
        if self.loop is None:
            raise gym.error.ResetNeeded("step() before reset(): call reset() first")
        a = check_action(actions, self.action_space, "actions")
        loop, ended = self.loop, self.ended
        if ended.any():
            loop.plant.restart(np.nonzero(ended)[0])  # held at the initial state through this step
        flying = loop.alive & ~ended
        reward = np.zeros(self.num_envs)
        cmd = Wrench(np.where(ended[:, None, None], self.hover, a))  # a fleet starting over holds still
        for j in range(self.ticks):
            loop.apply(cmd)
            running = loop.alive & ~ended
            if running.any():
                loop.physics(self.k, running)  # a fleet MuJoCo refuses ends its episode (terminated)
            self.k += 1
            if j == self.ticks - 1 and ended.any():  # their episodes begin now: the network as fresh from this tick
                idx = np.nonzero(ended)[0]
                loop.restart(idx, self.k)
                self.start[idx] = self.k
            counted = flying & loop.alive  # a fleet's tick of divergence counts, the ticks after it do not
            self.seen = loop.sense(self.k)
            reward[counted] -= np.nan_to_num(_errors(self.seen[1][counted]), nan=0.0, posinf=0.0) / self.rate
        terminated = flying & ~loop.alive
        truncated = flying & loop.alive & (self.k - self.start >= self.limit)
        reward[terminated] -= self.crash_penalty
        self.ended = terminated | truncated
        return self._observation(), reward, terminated, truncated, self._info(terminated)

    def _observation(self) -> dict:
        t, s, d = self.seen
        if d is None:  # every fleet stopped: nothing delivered this tick
            neighbours, ages = np.zeros((self.num_envs, self.e, 12)), np.zeros((self.num_envs, self.e))
        else:
            neighbours, ages = np.array(d.neighbours, dtype=np.float64), np.array(d.delays, dtype=np.float64)
        return {"state": np.array(s, dtype=np.float64), "neighbours": neighbours, "ages": ages,
                "time": ((self.k - self.start) / self.rate)[:, None]}

    def _info(self, terminated: np.ndarray) -> dict:
        reasons = np.where(terminated, np.array(self.loop.reason, dtype=object), "")
        return {"reason": reasons, "error": np.nan_to_num(_errors(self.seen[1]), nan=0.0, posinf=0.0),
                "hover": np.broadcast_to(self.hover, (self.num_envs, self.n, 4)).copy()}

    def close_extras(self, **kwargs):
        self.loop = None


def _errors(states: np.ndarray) -> np.ndarray:
    from mjquad.core import metrics

    with np.errstate(all="ignore"):
        return np.asarray(metrics.consensus_error(states), dtype=float).reshape(states.shape[0])


def make_vec(scenario="thesis-f", num_envs: int = 64, **kw) -> FleetVectorEnv:
    """Gymnasium's ``vector_entry_point`` of ``mjquad/Fleet-v0``."""
    return FleetVectorEnv(scenario, num_envs, **kw)

