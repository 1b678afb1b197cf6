"""``mjquad/Fleet-v0``: a Gymnasium environment in which one agent commands the whole fleet.

The environment steps the run's own closed loop (:class:`mjquad.sim.loop._Loop`): every step
senses (the scenario's sensors, faults and observer), publishes and delivers through the delayed,
lossy network, then applies the agent's action as the tick's command (the controller stage) and
steps the physics for ``ticks`` control ticks, the action held. What the agent observes is what
the vehicles measured and what the network actually delivered, with each message's age.

Spaces (N vehicles, E directed channels of the scenario's graph, receiver-sorted):

- action ``Box((N, 4))``: each vehicle's collective thrust [N] in ``[0, T_max]`` (the vehicle's
  rotor limits summed) and body torques [N m] in ``[-tau_max, tau_max]``, thesis order
  ``[T, tau_x, tau_y, tau_z]``. ``controller = "residual"``: the same box added to what the
  scenario's own controller commands (a policy learns a correction; zeros fly the scenario).
- observation ``Dict``: ``state`` ``(N, 12)`` as measured ``[x y z (m), phi theta psi (rad),
  xdot ydot zdot (m/s), phidot thetadot psidot (rad/s)]``; ``neighbours`` ``(E, 12)`` each
  channel's sender state as its receiver got it; ``ages`` ``(E,)`` [s] how old each of those is;
  ``time`` ``(1,)`` [s].

Reward: minus the consensus error (metres of spread of the followers about the leader,
:func:`mjquad.core.metrics.consensus_error`) times the step's duration, or with ``reward =
"formation"`` the error about the formation's slots; a run that diverges or collides terminates
with ``crash_penalty`` subtracted. Truncated at the scenario's duration.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from mjquad.envs.episode import Episode, action_bounds, scenario_of
from mjquad.envs.view import Rendering

REWARDS = ("consensus", "formation")
CONTROLLERS = ("direct", "residual")
RENDER_MODES = ("rgb_array",)


def check_common(ticks, controller, crash_penalty, render_mode) -> None:
    """The arguments both environments take; a bad one is a ValueError naming it."""
    if isinstance(ticks, bool) or not isinstance(ticks, int) or ticks < 1:
        raise ValueError(f"ticks = {ticks!r}: expected an integer >= 1 (control ticks a step)")
    if controller not in CONTROLLERS:
        raise ValueError(f"controller = {controller!r}: expected one of {', '.join(CONTROLLERS)}")
    if isinstance(crash_penalty, bool) or not isinstance(crash_penalty, (int, float)) \
            or not math.isfinite(crash_penalty) or crash_penalty < 0:
        raise ValueError(f"crash_penalty = {crash_penalty!r}: expected a finite number >= 0")
    if render_mode not in (None, *RENDER_MODES):
        raise ValueError(f"render_mode = {render_mode!r}: expected None or 'rgb_array'")


def check_action(a, space, who: str = "action") -> np.ndarray:
    """The action as float64, or the ValueError naming the value and the space it is outside."""
    a = np.asarray(a, dtype=np.float64)
    if a.shape != space.shape:
        raise ValueError(f"{who} of shape {a.shape}: expected {space.shape} ([T (N), tau_x, tau_y, tau_z (N m)] "
                         "per vehicle)")
    bad = ~(np.isfinite(a) & (a >= space.low) & (a <= space.high))
    if bad.any():
        i = tuple(int(x) for x in np.argwhere(bad)[0])
        raise ValueError(f"{who}{list(i)} = {float(a[i])!r}: outside the action space "
                         f"[{space.low[i]:g}, {space.high[i]:g}]")
    return a


def wrench_box(sc, rows: int, residual: bool) -> spaces.Box:
    """``(rows, 4)`` thrust [N] and body torques [N m] within the vehicle's limits (a residual's
    thrust may be negative: it is added to the scenario controller's)."""
    t_max, tau = action_bounds(sc)
    low = np.tile([-t_max if residual else 0.0, -tau, -tau, -tau], (rows, 1))
    high = np.tile([t_max, tau, tau, tau], (rows, 1))
    return spaces.Box(low, high, dtype=np.float64)


def observation_space(n: int, e: int) -> spaces.Dict:
    """The fleet's observation (module docstring): N vehicles, E channels."""
    inf = np.inf
    return spaces.Dict({
        "state": spaces.Box(-inf, inf, (n, 12), np.float64),
        "neighbours": spaces.Box(-inf, inf, (e, 12), np.float64),
        "ages": spaces.Box(0.0, inf, (e,), np.float64),
        "time": spaces.Box(0.0, inf, (1,), np.float64),
    })


def hover(sc, n: int) -> np.ndarray:
    """``(n, 4)``: each vehicle's thrust against gravity [N], no torque (the ``info["hover"]`` action)."""
    from mjquad.sim.loop import vehicle_spec

    out = np.zeros((n, 4))
    out[:, 0] = vehicle_spec(sc).mass * sc.gravity
    return out


class FleetEnv(Rendering, gym.Env):
    """One agent, the whole fleet (module docstring). ``scenario``: a preset, a TOML path or a
    :class:`~mjquad.scenario.config.Scenario`; ``ticks``: control ticks a step (the action held);
    ``overrides``: scenario keys (``{"network.delay.tau": 0.7}``)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 25}

    def __init__(self, scenario="thesis-f", *, ticks: int = 10, controller: str = "direct",
                 reward: str = "consensus", crash_penalty: float = 100.0, render_mode: str | None = None,
                 overrides: dict | None = None):
        check_common(ticks, controller, crash_penalty, render_mode)
        if reward not in REWARDS:
            raise ValueError(f"reward = {reward!r}: expected one of {', '.join(REWARDS)}")
        self.sc = scenario_of(scenario, dict(overrides or {}))
        if reward == "formation" and not self.sc.formation.active:
            raise ValueError(f"reward = 'formation': scenario {self.sc.name!r} has no [formation]")
        self.ticks, self.residual, self.reward_kind = ticks, controller == "residual", reward
        self.crash_penalty, self.render_mode = float(crash_penalty), render_mode
        from mjquad.scenario.config import build_topology

        topo = build_topology(self.sc.topology)
        self.n, self.e = topo.n_agents, topo.n_channels
        self.action_space = wrench_box(self.sc, self.n, self.residual)
        self.observation_space = observation_space(self.n, self.e)
        self.episode, self._done, self._renderer = None, True, None
        self.hover = hover(self.sc, self.n)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.episode = Episode(self.sc, int(self.np_random.integers(0, 2**63 - 1)), np.arange(self.n), self.residual)
        self._done = False
        return self._observation(), self._info("")

    def step(self, action):
        if self.episode is None:
            raise gym.error.ResetNeeded("step() before reset(): call reset() first")
        if self._done:
            raise gym.error.ResetNeeded("step() after the episode ended (terminated or truncated): call reset()")
        ep = self.episode
        ep.stage.action[:] = check_action(action, self.action_space)
        reward, reason = 0.0, ""
        for _ in range(self.ticks):
            reason = ep.tick()
            reward -= self._error() / self.sc.control_rate
            if reason or ep.last:
                break
        terminated = bool(reason)
        truncated = not terminated and ep.last
        self._done = terminated or truncated
        return self._observation(), float(reward - (self.crash_penalty if terminated else 0.0)), terminated, \
            truncated, self._info(reason)

    def _error(self) -> float:
        """The fleet's error [m]: the consensus error, or the largest distance from a formation slot."""
        from mjquad.sim import kernel

        if self.reward_kind == "formation":
            return float(self.episode.errors().max())
        e = float(kernel.consensus_error(self.episode.seen.s))  # compiled: a tick's (N, 12), to rounding
        return e if math.isfinite(e) else 0.0  # a non-finite state ends the episode with the crash penalty

    def _observation(self) -> dict:
        ep = self.episode
        neighbours, ages = ep.delivered()
        return {"state": np.array(ep.measured(), dtype=np.float64), "neighbours": neighbours, "ages": ages,
                "time": np.array([ep.seen.t])}

    def _info(self, reason: str) -> dict:
        return {"t": float(self.episode.seen.t), "reason": reason, "error": self._error(), "hover": self.hover.copy()}
