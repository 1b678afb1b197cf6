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
    accelerations ``(z'', y'''', x'''')`` driving its z, y and x integrator chains."""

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
        k = min(int(math.floor(t / self.dwell + 1e-9)), len(self.points) - 1)
        s = np.zeros(12)
        s[:3] = self.points[k]
        return s

    def chain_input(self, t):
        return np.zeros(3)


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
        c, s = math.cos(w * t), math.sin(w * t)
        r = self.radius
        x = [r * c, -r * w * s, -r * w**2 * c, r * w**3 * s, r * w**4 * c]
        y = [r * s, r * w * c, -r * w**2 * s, -r * w**3 * c, r * w**4 * s]
        return x, y

    def state(self, t):
        x, y = self._derivatives(t)
        g = self.g
        theta, phi = math.atan(x[2] / g), math.atan(-y[2] / g)
        return np.array(
            [x[0], y[0], self.climb * t, phi, theta, 0.0, x[1], y[1], self.climb, 0.0, 0.0, 0.0]
        ) + np.array([0.0] * 9 + [-y[3] * math.cos(phi) ** 2 / g, x[3] * math.cos(theta) ** 2 / g, 0.0])

    def chain_input(self, t):
        x, y = self._derivatives(t)
        return np.array([0.0, y[4], x[4]])
