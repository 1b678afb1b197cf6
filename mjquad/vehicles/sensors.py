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

import math

import numpy as np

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
        self.cfg = np.array([1, self.period, self.latency, -1, -1, depth, int(self.noisy), -1], dtype=np.int64)
        self._quiet = np.zeros((n_agents, 12))  # the noise of a tick without a sample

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

    def __call__(self, k: int, s: np.ndarray, nu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(measured state ``(N, 12)``, measured body rates ``(N, 3)``) at control tick ``k``, from the
        true state ``s`` and body rates ``nu`` (ticks 0, 1, 2, ... in order): :func:`sense_rows`,
        the arithmetic the compiled tick runs."""
        m, m_nu = np.array(s, dtype=float), np.array(nu, dtype=float)
        noise = self.draw() if self.noisy and k % self.period == 0 else self._quiet
        n = self.n
        sense_rows(k, m, m_nu, np.empty(2 * n), np.empty((4, n)), np.empty((n, 12)), np.empty((n, 3)),
                   self.ring.reshape(-1), self.bias, noise, self.cfg)
        return m, m_nu


# the sensors' figures and state, one int64 array (``Sensors.cfg``; the compiled tick keeps it in its workspace)
SENSED, PERIOD, LATENCY, TAKEN, HELD, DEPTH, NOISY, BAD = range(8)


def sense_rows(k, s, nu, tanc, trig, truth, truth_nu, ring, bias, noise, cfg):
    """The sensors at tick k: the true state ``s`` and body rates ``nu`` kept in ``truth``,
    ``truth_nu``; a sample taken every ``cfg[PERIOD]`` ticks (true + bias + the tick's ``noise``)
    into the ``ring`` (flat (depth, N, 12)); ``s``, ``nu`` and their tangents ``tanc`` (2N) and
    cosines ``trig`` (4, N) become the newest sample ``cfg[LATENCY]`` ticks old (the Euler rates
    from its attitude and body rates), what the law and the network see. Returns the first agent
    whose measured values are not finite, or -1."""
    n = s.shape[0]
    depth, period = cfg[DEPTH], cfg[PERIOD]
    for i in range(n):
        for j in range(12):
            truth[i, j] = s[i, j]
        for j in range(3):
            truth_nu[i, j] = nu[i, j]
    if k % period == 0:
        cfg[TAKEN] = k // period
        base = (cfg[TAKEN] % depth) * n * 12
        for i in range(n):
            for j in range(12):
                x = (s[i, j] if j < 9 else nu[i, j - 9]) + bias[j]
                ring[base + 12 * i + j] = x + noise[i, j] if cfg[NOISY] != 0 else x
    cfg[HELD] = min(max((k - cfg[LATENCY]) // period, 0), cfg[TAKEN])
    base = (cfg[HELD] % depth) * n * 12
    for i in range(n):
        row = base + 12 * i
        for j in range(9):
            s[i, j] = ring[row + j]
        p, q, r = ring[row + 9], ring[row + 10], ring[row + 11]
        nu[i, 0], nu[i, 1], nu[i, 2] = p, q, r
        phi, theta = s[i, 3], s[i, 4]
        cp, sp, ct = math.cos(phi), math.sin(phi), math.cos(theta)
        a = sp * q + cp * r
        tt = math.tan(theta)
        s[i, 9], s[i, 10], s[i, 11] = p + tt * a, cp * q - sp * r, a / ct
        tanc[i], tanc[n + i] = math.tan(phi), tt
        trig[0, i], trig[1, i], trig[2, i], trig[3, i] = cp, sp, ct, math.sin(theta)
    for i in range(n):
        total = nu[i, 0] + nu[i, 1] + nu[i, 2]
        for j in range(12):
            total += s[i, j]
        if not math.isfinite(total):
            return i
    return -1
