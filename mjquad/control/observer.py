"""Onboard position-velocity observer: the law flies on estimates when only position is measured.

Per vehicle and world axis, ``p'' = a`` with ``a = (T / m) R(eta) e3 - g e3`` from the vehicle's own
commanded thrust T, its nominal mass m and its sensed attitude eta (the IMU), corrected by the
sensed position y with the gains ``(l1, l2)`` of :func:`mjquad.design.observer.design_observer`::

    p^ <- p^ + h v^ + h^2 a / 2 + h l1 (y - p^),   v^ <- v^ + h a + h l2 (y - p^)

once a control tick (h): the prediction is exact for a held a, the correction is the continuous
observer's, Euler-discretised (the loop refuses a bandwidth above a tenth of the control rate).
The estimate replaces the sensed position and velocity of the state the law and the network see;
attitude and rates stay as sensed. Drag and wind are not in the model: they bias v^ by the
acceleration they cause over l2. Pure Python and numpy; never imports mujoco.
"""

from __future__ import annotations

import math

import numpy as np


class PositionObserver:
    """Estimates of ``(N, 3)`` positions [m] and velocities [m/s] from sensed positions.

    Args:
        l1, l2: observer gains [1/s], [1/s^2].
        period: control period h [s].
        mass: nominal vehicle mass [kg]; gravity [m/s^2].
        position: ``(N, 3)`` the initial position estimate (the velocity estimate starts at rest).

    ``obs`` ``(N, 6)`` holds the estimates ``[p, v]`` (the compiled tick makes it a view of its
    workspace); :func:`estimate_rows` and :func:`advance_rows` are the arithmetic, one function each,
    which the tick compiles.
    """

    def __init__(self, l1: float, l2: float, period: float, mass: float, gravity: float, position: np.ndarray):
        self.l1, self.l2, self.h = float(l1), float(l2), float(period)
        self.mass, self.g = float(mass), float(gravity)
        p = np.array(position, dtype=float)
        self.obs = np.concatenate([p, np.zeros_like(p)], axis=1)
        self.shown = self.obs.copy()  # (N, 6) the estimate the law got last

    @property
    def p(self) -> np.ndarray:
        return self.obs[:, 0:3]

    @property
    def v(self) -> np.ndarray:
        return self.obs[:, 3:6]

    def estimate(self, m: np.ndarray) -> np.ndarray:
        """The sensed ``(N, 12)`` state with position and velocity replaced by the estimates."""
        out = np.array(m, dtype=float)
        estimate_rows(out, self.obs, self.shown, np.empty((out.shape[0], 6)))
        return out

    def advance(self, sensed_position: np.ndarray, attitude: np.ndarray, thrust: np.ndarray) -> int:
        """One control period on: this tick's sensed position, attitude [rad] and commanded thrust
        [N]; the first agent whose estimate is not finite, or -1."""
        sensed = np.concatenate([sensed_position, attitude], axis=1)
        return advance_rows(np.asarray(thrust, dtype=float)[:, None], self.obs, sensed,
                            np.array([self.l1, self.l2, self.h, self.mass, self.g]))


def estimate_rows(s, obs, shown, sensed):
    """The estimate onto the state ``s`` (N, 12): the sensed position and attitude kept
    (``sensed`` (N, 6)), what the law gets shown (``shown`` (N, 6)), and the state's position and
    velocity replaced by the estimates ``obs`` (N, 6)."""
    for i in range(s.shape[0]):
        for j in range(6):
            sensed[i, j] = s[i, j]
            shown[i, j] = obs[i, j]
        for j in range(3):
            s[i, j] = obs[i, j]
            s[i, 6 + j] = obs[i, 3 + j]


def advance_rows(act, obs, sensed, par):
    """One control period on from the sensed position and attitude (``sensed`` (N, 6)) and the
    commanded thrust ``act[:, 0]`` [N]; ``par`` = [l1, l2, h, mass, g]. Returns the first agent
    whose estimate is not finite, or -1."""
    l1, l2, h, mass, g = par[0], par[1], par[2], par[3], par[4]
    bad = -1
    for i in range(act.shape[0]):
        cp, ct, cs = math.cos(sensed[i, 3]), math.cos(sensed[i, 4]), math.cos(sensed[i, 5])
        sp, st, ss = math.sin(sensed[i, 3]), math.sin(sensed[i, 4]), math.sin(sensed[i, 5])
        f = act[i, 0] / mass
        a0, a1, a2 = f * (cs * st * cp + ss * sp), f * (ss * st * cp - cs * sp), f * (ct * cp) - g
        for j, a in ((0, a0), (1, a1), (2, a2)):
            r = sensed[i, j] - obs[i, j]
            obs[i, j] += h * obs[i, 3 + j] + (0.5 * h * h) * a + (h * l1) * r
            obs[i, 3 + j] += h * a + (h * l2) * r
        if bad < 0 and not math.isfinite(obs[i, 0] + obs[i, 1] + obs[i, 2] + obs[i, 3] + obs[i, 4] + obs[i, 5]):
            bad = i
    return bad
