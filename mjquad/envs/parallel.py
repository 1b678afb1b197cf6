"""A PettingZoo ``ParallelEnv``: each follower is an agent flying its own vehicle on what it measures
and what the delayed, lossy network delivered to it (never another agent's true state).

Agents ``follower_1 .. follower_{N-1}`` (the vehicles' indices, 0 the leader); the leader is flown
by the scenario's own controller (``leader = "scripted"``) or is an agent too (``"agent"``).
Every step runs ``ticks`` control ticks of the run's own loop, each agent's action held.

Spaces, per agent (``K``: the largest in-degree of the graph; an agent with fewer channels sees
its rows padded with zeros and ``received`` 0):

- action ``Box((4,))``: its collective thrust [N] and body torques [N m] within the vehicle's
  limits (``controller = "residual"``: added to the scenario controller's command);
- observation ``Dict``: ``state`` ``(12,)`` its own state as measured; ``neighbours`` ``(K, 12)``
  the states its in-channels delivered, sender by sender; ``ages`` ``(K,)`` [s] their ages;
  ``received`` ``(K,)`` 1 where a channel exists; ``time`` ``(1,)`` [s].

Reward: minus the agent's distance [m] from its place (the leader's position plus its formation
slot) times the step's duration; every agent terminates when the run diverges, collides or a stage
fails (``crash_penalty`` subtracted), and is truncated at the scenario's duration.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from mjquad.envs.episode import Episode, scenario_of
from mjquad.envs.fleet import check_action, check_common, wrench_box
from mjquad.envs.view import Rendering

LEADERS = ("scripted", "agent")


class FollowerEnv(Rendering, ParallelEnv):
    """The followers as agents (module docstring); ``scenario``, ``ticks``, ``controller`` and
    ``overrides`` as for :class:`mjquad.envs.fleet.FleetEnv`."""

    metadata = {"name": "mjquad_followers_v0", "render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, scenario="thesis-f", *, ticks: int = 10, controller: str = "direct", leader: str = "scripted",
                 crash_penalty: float = 100.0, render_mode: str | None = None, overrides: dict | None = None):
        check_common(ticks, controller, crash_penalty, render_mode)
        if leader not in LEADERS:
            raise ValueError(f"leader = {leader!r}: expected one of {', '.join(LEADERS)}")
        self.sc = scenario_of(scenario, dict(overrides or {}))
        from mjquad.scenario.config import build_topology

        topo = build_topology(self.sc.topology)
        self.n = topo.n_agents
        first = 0 if leader == "agent" else 1
        self.rows = np.arange(first, self.n)
        self.possible_agents = [("leader" if i == 0 else f"follower_{i}") for i in self.rows]
        self.agents: list[str] = []
        self.ticks, self.residual, self.render_mode = ticks, controller == "residual", render_mode
        self.crash_penalty = float(crash_penalty)
        # each agent's in-channels, padded to the largest in-degree K
        counts = np.bincount(np.asarray(topo.receivers), minlength=self.n)[self.rows]
        self.k_in = max(1, int(counts.max()))
        starts = np.searchsorted(np.asarray(topo.receivers), self.rows)  # channels are receiver-sorted
        slot = np.arange(self.k_in)
        self._got = slot[None, :] < counts[:, None]  # (agents, K): a channel in that slot
        self._idx = np.where(self._got, starts[:, None] + slot[None, :], 0)
        self._box = wrench_box(self.sc, 1, self.residual)
        self.episode, self._renderer, self._rng = None, None, None

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Dict:
        inf, k = np.inf, self.k_in
        return spaces.Dict({
            "state": spaces.Box(-inf, inf, (12,), np.float64),
            "neighbours": spaces.Box(-inf, inf, (k, 12), np.float64),
            "ages": spaces.Box(0.0, inf, (k,), np.float64),
            "received": spaces.MultiBinary(k),
            "time": spaces.Box(0.0, inf, (1,), np.float64),
        })

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Box:
        return spaces.Box(self._box.low[0], self._box.high[0], dtype=np.float64)

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None or self._rng is None:
            self._rng = np.random.default_rng(seed)
        self.episode = Episode(self.sc, int(self._rng.integers(0, 2**63 - 1)), self.rows, self.residual)
        self.agents = list(self.possible_agents)
        return self._observations(), {a: {"t": 0.0} for a in self.agents}

    def step(self, actions: dict):
        if self.episode is None:
            raise RuntimeError("step() before reset(): call reset() first")
        if not self.agents:
            raise RuntimeError("step() after every agent's episode ended: call reset()")
        missing = [a for a in self.agents if a not in actions]
        unknown = [a for a in actions if a not in self.agents]
        if missing or unknown:
            raise ValueError(f"actions for {sorted(actions)}: expected one for each of {', '.join(self.agents)}"
                             + (f" (missing {', '.join(missing)})" if missing else "")
                             + (f" (not an agent now: {', '.join(unknown)})" if unknown else ""))
        space = self.action_space(self.agents[0])
        ep = self.episode
        for j, a in enumerate(self.possible_agents):
            ep.stage.action[j] = check_action(actions[a], space, f"actions[{a!r}]")
        cost, reason = np.zeros(self.rows.size), ""
        for _ in range(self.ticks):
            reason = ep.tick()
            cost += ep.errors()[self.rows] / self.sc.control_rate
            if reason or ep.last:
                break
        terminated, truncated = bool(reason), not reason and ep.last
        rewards = {a: float(-c - (self.crash_penalty if terminated else 0.0)) for a, c in zip(self.possible_agents, cost)}
        obs = self._observations()
        infos = {a: {"t": float(ep.seen.t), "reason": reason} for a in self.agents}
        terms = {a: terminated for a in self.agents}
        truncs = {a: truncated for a in self.agents}
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def _observations(self) -> dict:
        ep = self.episode
        m = ep.measured()[self.rows]
        neighbours, ages = ep.delivered()
        nb = np.where(self._got[..., None], neighbours[self._idx], 0.0)  # (agents, K, 12), one gather
        ag = np.where(self._got, ages[self._idx], 0.0)
        got = self._got.astype(np.int8)
        t = np.array([ep.seen.t])
        return {a: {"state": m[j].copy(), "neighbours": nb[j], "ages": ag[j], "received": got[j], "time": t.copy()}
                for j, a in enumerate(self.possible_agents)}
