"""Onboard position-velocity observer: the law flies on estimates when only position is measured.

Per vehicle and world axis, ``p'' = a`` with ``a = (T / m) R(eta) e3 - g e3`` from the vehicle's own
commanded thrust T, its nominal mass m and its sensed attitude eta (the IMU), corrected by the
sensed position y with the gains ``(l1, l2)`` of :func:`mjquad.design.observer.design_observer`::

    p^ <- p^ + h v^ + h^2 a / 2 + h l1 (y - p^),   v^ <- v^ + h a + h l2 (y - p^)

once a control tick (h): the prediction is exact for a held a, the correction is the continuous
observer's, Euler-discretised (the loop refuses a bandwidth above a tenth of the control rate).
The estimate replaces the sensed position and velocity of the state the law and the network see;
attitude and rates stay as sensed. Drag and wind are not in the model: they bias v^ by the
acceleration they cause over l2. Pure numpy; never imports mujoco.
"""

from __future__ import annotations

import numpy as np

from mjquad.core.rotation import euler_to_matrix


class PositionObserver:
    """Estimates of ``(N, 3)`` positions [m] and velocities [m/s] from sensed positions.

    Args:
        l1, l2: observer gains [1/s], [1/s^2].
        period: control period h [s].
        mass: nominal vehicle mass [kg]; gravity [m/s^2].
        position: ``(N, 3)`` the initial position estimate (the velocity estimate starts at rest).
    """

    def __init__(self, l1: float, l2: float, period: float, mass: float, gravity: float, position: np.ndarray):
        self.l1, self.l2, self.h = float(l1), float(l2), float(period)
        self.mass, self.g = float(mass), float(gravity)
        self.p = np.array(position, dtype=float)
        self.v = np.zeros_like(self.p)
        self.shown = np.concatenate([self.p, self.v], axis=1)  # (N, 6) the estimate the law got last

    def estimate(self, m: np.ndarray) -> np.ndarray:
        """The sensed ``(N, 12)`` state with position and velocity replaced by the estimates."""
        out = m.copy()
        out[:, 0:3], out[:, 6:9] = self.p, self.v
        self.shown = np.concatenate([self.p, self.v], axis=1)
        return out

    def advance(self, sensed_position: np.ndarray, attitude: np.ndarray, thrust: np.ndarray) -> None:
        """One control period on: this tick's sensed position, attitude [rad] and commanded thrust [N]."""
        a = (thrust / self.mass)[:, None] * euler_to_matrix(attitude)[..., :, 2]
        a[:, 2] -= self.g
        r = sensed_position - self.p
        h = self.h
        self.p += h * self.v + (0.5 * h * h) * a + (h * self.l1) * r
        self.v += h * a + (h * self.l2) * r
