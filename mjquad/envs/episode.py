"""One episode of a learning environment: the run's own closed loop with the agents' command as its
controller stage, stepped tick by tick (shared by :mod:`mjquad.envs.fleet` and
:mod:`mjquad.envs.parallel`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.control.protocol import Wrench
from mjquad.core.errors import ConfigError


def scenario_of(scenario, overrides: dict):
    """The environment's scenario; a bad one is the ValueError the APIs prescribe."""
    from mjquad.scenario import config

    try:
        sc = config.from_spec(scenario)
        return config.override(sc, {k.replace("__", "."): v for k, v in overrides.items()}) if overrides else sc
    except ConfigError as exc:
        raise ValueError(str(exc)) from None


def action_bounds(sc) -> tuple[float, float]:
    """(largest collective thrust [N], largest body torque about any axis [N m]) of the vehicle:
    its rotor limits summed, through its allocation."""
    from mjquad.sim.loop import vehicle_spec

    rotors = vehicle_spec(sc).rotors
    f_max = rotors.f_max if sc.fleet.rotor_max_thrust is None else np.full(rotors.f_max.shape, sc.fleet.rotor_max_thrust)
    tau = float(np.abs(rotors.allocation()[1:] * f_max).sum(axis=1).max())
    return float(f_max.sum()), tau


class _Stage:
    """The controller stage: the scenario's own controller's command where no agent acts (or, for
    ``residual``, under every agent's action), the agents' actions in their rows."""

    def __init__(self, inner, n: int, rows: np.ndarray, residual: bool):
        self.inner, self.rows, self.residual = inner, rows, residual
        terms = getattr(inner, "terms", None)
        if residual and terms is not None and any(terms.observe):
            raise ConfigError("controller.disturbance_bandwidth: the law's observers would cancel a residual policy's "
                             "actions as a disturbance; set it to [0, 0] for residual = True")
        self.action = np.zeros((rows.size, 4))

    def __call__(self, t, state, delivery, body_rates) -> Wrench:
        full = self.rows.size == state.shape[0] and not self.residual
        if full:
            return Wrench(self.action.copy())
        w = self.inner(t, state, delivery, body_rates)
        act = w.actuators.copy()
        act[self.rows] = act[self.rows] + self.action if self.residual else self.action
        return Wrench(act, w.u, w.virtual)


@dataclasses.dataclass(frozen=True)
class Sensed:
    """A tick's state up to the agents' stage: time [s], the true state ``(N, 12)``, what the law
    would get (measured, or the observer's estimates), the body rates ``(N, 3)``, the network's
    delivery; ``reason`` when the episode stopped there (then only ``t`` and ``s`` are set)."""

    t: float
    s: np.ndarray
    m: np.ndarray | None
    nu: np.ndarray | None
    d: object
    reason: str


class Episode:
    """The loop of ``sc`` at ``seed``; ``rows``: the vehicles the agents command. The compiled tick
    flies it, the agents' stage called between its halves: an observation is what the first half
    of the next tick gives the stage."""

    def __init__(self, sc, seed: int, rows: np.ndarray, residual: bool):
        from mjquad.sim import loop as sim

        self.sc = dataclasses.replace(sc, seed=seed)
        setup = sim.resolve(self.sc)
        n = setup.topology.n_agents
        self.loop = sim._Loop(setup, None, stage=lambda inner: _Stage(inner, n, rows, residual))
        self.stage, self.fused = self.loop.ctrl, self.loop.fused
        self.k = 0
        self.seen = self._sense(0)

    @property
    def last(self) -> bool:
        return self.k >= self.loop.n_ticks

    def _sense(self, k: int) -> Sensed:
        """Tick k up to the agents' stage: the first half's state, delivery and code."""
        fu = self.fused
        self._front = fu.front(k)
        t = k / fu.rate
        truth = fu.state.copy()
        if self._front[0] != fu.CALL:  # stopped before the stage: diverged (its reason in the back half)
            return Sensed(t, truth, None, None, None, "stopped")
        m, delivery, nu = fu.stage_inputs(t, self._front[1])
        return Sensed(t, truth, m, nu, delivery, "")

    def tick(self) -> str:
        """The current tick with the held action, the physics to the next and its sensing; a
        reason the episode ends (divergence, a stage's non-finite output, a collision) or ''."""
        fu, k = self.fused, self.k
        end = fu.outcome(k, k, fu.back(k, *self._front), False)  # as a run's tick from Python ends
        if end is None:
            code = fu.physics()
            if code:  # MuJoCo's error in the steps after tick k
                end = fu.outcome(k + 1, k + 1, code, False)
        if end is not None:
            return end[2] or end[0]
        self.k = k + 1
        self.seen = self._sense(self.k)
        if self.seen.reason:  # stopped before the stage: the back half records it and says why
            return self.tick()
        c = self.loop.contacts
        return "" if c is None or c.first_collision is None else f"collision: {c.first_collision['bodies']}"

    def measured(self) -> np.ndarray:
        """``(N, 12)`` what the law would get (measured, or the observer's estimates)."""
        return self.seen.m if self.seen.m is not None else self.seen.s

    def delivered(self) -> tuple[np.ndarray, np.ndarray]:
        """``(E, 12)`` each channel's sender state as received, and ``(E,)`` its age [s]."""
        d = self.seen.d
        e = self.loop.setup.topology.n_channels
        if d is None:  # a diverged tick: nothing delivered
            return np.zeros((e, 12)), np.zeros(e)
        return np.array(d.neighbours, dtype=np.float64), np.array(d.delays, dtype=np.float64)

    def errors(self) -> np.ndarray:
        """``(N,)`` each vehicle's distance [m] from its place: the leader's position plus its
        formation slot, turned with the leader's heading in a leader-frame formation (the
        leader's own row: 0); 0 where the state is not finite (the episode ends there)."""
        from mjquad.core import metrics

        s = self.seen.s
        f = self.sc.formation.build(s.shape[0])
        target = metrics.slots(s, None if f is None else f.offsets, "world" if f is None else f.frame)
        return np.nan_to_num(np.linalg.norm(s[:, 0:3] - target, axis=1), nan=0.0, posinf=0.0)
