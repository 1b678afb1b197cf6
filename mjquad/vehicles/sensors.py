"""Measured states: what the controller and the network see instead of the true state.

Per state group (position [m], attitude [rad], world velocity [m/s], body rates [rad/s]): the
true value plus a constant bias plus white Gaussian noise of the given standard deviation,
independent per vehicle, axis and sample. The gyro group is the body rates; the measured Euler
rates follow from the measured attitude and body rates (the map W^-1 of (3.4)), so the two stay
consistent. A sample is taken every ``control_rate / rate`` control ticks and held in between;
the controller gets it ``latency`` later (rounded to whole control ticks). Until the first
sample is ``latency`` old, the sample taken at t = 0 is held (a sensor that has been on before
the run). Divergence checks, metrics and the recording keep the true state.

The noise comes from ``default_rng([seed, SENSOR_STREAM])``: a child stream of the scenario's
seed, drawn in blocks (one ``(block, N, 12)`` array per 256 samples).
"""

from __future__ import annotations

import numpy as np

from mjquad.core.rotation import body_rate_to_euler_rate

SENSOR_STREAM = 0x73656E73  # "sens"
_BLOCK = 256
GROUPS = ("position", "attitude", "velocity", "rate")


class Sensors:
    """Measured ``(N, 12)`` states and ``(N, 3)`` body rates of N vehicles, one call per control tick."""

    def __init__(self, cfg, n_agents: int, control_rate: float, seed: int):
        self.n = n_agents
        self.period = 1 if cfg.rate is None else int(round(control_rate / cfg.rate))  # ticks per sample
        self.latency = int(round(cfg.latency * control_rate))  # ticks
        self.std = np.repeat([getattr(cfg, f"{g}_noise") for g in GROUPS], 3)  # (12,): x y z, eta, v, nu
        self.bias = np.concatenate([np.asarray(getattr(cfg, f"{g}_bias"), dtype=float) for g in GROUPS])
        self.noisy = bool(self.std.any())
        self._rng = np.random.default_rng([seed, SENSOR_STREAM])
        self._noise = np.empty((0, n_agents, 12))
        self._j = 0
        depth = self.latency // self.period + 2  # samples that can be in flight at once
        self.ring = np.zeros((depth, n_agents, 12))  # [x y z, eta, v, nu] per sample
        self._taken = -1  # index of the newest sample taken
        self._held = -1  # index of the sample delivered now
        self._out, self._out_nu = np.empty((n_agents, 12)), np.empty((n_agents, 3))

    def _refill(self) -> None:
        """The next block of noise, once the current one is used up."""
        if self._j == len(self._noise):
            self._noise = self._rng.standard_normal((_BLOCK, self.n, 12)) * self.std
            self._j = 0

    def draw(self) -> np.ndarray:
        """The next sample's noise ``(N, 12)`` (a view of the block), in sample order."""
        self._refill()
        self._j += 1
        return self._noise[self._j - 1]

    def draws(self, count: int) -> np.ndarray:
        """The next ``count`` samples' noise ``(count, N, 12)``: what ``count`` calls of :meth:`draw` give."""
        out, done = np.empty((count, self.n, 12)), 0
        while done < count:
            self._refill()
            take = min(count - done, len(self._noise) - self._j)
            out[done:done + take] = self._noise[self._j:self._j + take]
            self._j += take
            done += take
        return out

    def _sample(self, s: np.ndarray, nu: np.ndarray) -> np.ndarray:
        m = np.concatenate([s[:, 0:9], nu], axis=1)
        m += self.bias
        if self.noisy:
            m += self.draw()
        return m

    def __call__(self, k: int, s: np.ndarray, nu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(measured state ``(N, 12)``, measured body rates ``(N, 3)``) at control tick ``k``, from the
        true state ``s`` and body rates ``nu`` (ticks 0, 1, 2, ... in order)."""
        if k % self.period == 0:
            self._taken = k // self.period
            self.ring[self._taken % len(self.ring)] = self._sample(s, nu)
        j = min(max((k - self.latency) // self.period, 0), self._taken)  # newest sample >= latency old
        if j != self._held:  # a new sample reaches the controller
            m = self.ring[j % len(self.ring)]
            self._out[:, 0:9] = m[:, 0:9]
            self._out_nu[:] = m[:, 9:12]
            self._out[:, 9:12] = body_rate_to_euler_rate(m[:, 3:6], self._out_nu)
            self._held = j
        return self._out.copy(), self._out_nu.copy()  # copies: the network keeps what it is given
