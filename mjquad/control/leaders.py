"""Leader motion: a physical leader, or a virtual one with a prescribed state (thesis 6.4).

A virtual leader has no dynamics of its own: its state is prescribed and goes through the network
like any agent's. Its "virtual control input" (the part of its chain input beyond the local law,
``r = u_L - l x_L``) is given undelayed to every follower, as the thesis assumes in 6.4.2, so the
followers' error dynamics stay those of (4.5). This module never imports mujoco.
"""

from __future__ import annotations

import abc
import dataclasses
import math

import numpy as np

from mjquad.core.errors import ConfigError, require_positive


class LeaderMotion(abc.ABC):
    """Prescribed leader: ``state(t)`` (12,) thesis order, ``chain_input(t)`` (3,) = chain
    accelerations ``(z'', y'''', x'''')`` driving its z, y and x integrator chains. Both take a
    time [s] or a 1-D array of times (then ``(T, 12)`` and ``(T, 3)``: a compiled run asks for a
    chunk of ticks at once)."""

    @abc.abstractmethod
    def state(self, t: float) -> np.ndarray: ...

    @abc.abstractmethod
    def chain_input(self, t: float) -> np.ndarray: ...


@dataclasses.dataclass(frozen=True)
class Waypoints(LeaderMotion):
    """A stationary leader that jumps to the next waypoint every ``dwell`` seconds (6.4.1) [m, s]."""

    points: tuple
    dwell: float = 30.0

    def __post_init__(self):
        pts = np.asarray(self.points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 1 or not np.all(np.isfinite(pts)):
            raise ConfigError(f"leader.waypoints: shape {pts.shape}; expected rows of 3 finite numbers [m]")
        require_positive("leader.dwell", self.dwell, "s")

    def state(self, t):
        t = np.asarray(t, dtype=float)
        k = np.minimum(np.floor(t / self.dwell + 1e-9).astype(np.int64), len(self.points) - 1)
        s = np.zeros(t.shape + (12,))
        s[..., :3] = np.asarray(self.points, dtype=float)[k]
        return s

    def chain_input(self, t):
        return np.zeros(np.shape(t) + (3,))


@dataclasses.dataclass(frozen=True)
class Helix(LeaderMotion):
    """(6.1): ``x = r cos(2 pi t / T)``, ``y = r sin(2 pi t / T)``, ``z = climb t`` [m, s, m/s].

    The leader's roll and pitch are those the decoupled model needs for its acceleration
    (``v = g tan(theta) = x''``, ``w = -g tan(phi) = y''``), yaw 0.
    """

    radius: float = 10.0
    period: float = 60.0
    climb: float = 0.1
    g: float = 9.8

    def __post_init__(self):
        require_positive("leader.radius", self.radius, "m")
        require_positive("leader.period", self.period, "s")
        if not math.isfinite(self.climb):
            raise ConfigError(f"leader.climb = {self.climb!r}: expected a finite number [m/s]")

    def _derivatives(self, t):
        w = 2.0 * math.pi / self.period
        c, s = np.cos(w * t), np.sin(w * t)
        r = self.radius
        x = [r * c, -r * w * s, -r * w**2 * c, r * w**3 * s, r * w**4 * c]
        y = [r * s, r * w * c, -r * w**2 * s, -r * w**3 * c, r * w**4 * s]
        return x, y

    def state(self, t):
        t = np.asarray(t, dtype=float)
        x, y = self._derivatives(t)
        g = self.g
        theta, phi = np.arctan(x[2] / g), np.arctan(-y[2] / g)
        out = np.zeros(t.shape + (12,))
        out[..., 0], out[..., 1], out[..., 2], out[..., 3], out[..., 4] = x[0], y[0], self.climb * t, phi, theta
        out[..., 6], out[..., 7], out[..., 8] = x[1], y[1], self.climb
        out[..., 9], out[..., 10] = -y[3] * np.cos(phi) ** 2 / g, x[3] * np.cos(theta) ** 2 / g
        return out

    def chain_input(self, t):
        x, y = self._derivatives(np.asarray(t, dtype=float))
        out = np.zeros(np.shape(t) + (3,))
        out[..., 1], out[..., 2] = y[4], x[4]
        return out
