"""The thesis's own plant (3.24), the ideal twin of every MuJoCo run.

``xi_dd = u1 R(eta) e3 - g e3`` and ``eta_dd = (u2, u3, u4)``: the rotational dynamics already
feedback-linearised (3.15). Integrated with fixed-step RK4, the input held over each control
period, exactly as the MuJoCo loop holds its actuator commands. Driven by the same controller and
the same network as the MuJoCo plant (see :mod:`mjquad.sim`), and like it commanded with a wrench:
``u1 = T / m`` and the ``eta_dd`` that the body torques produce on the rigid vehicle at the instant
of the command (the inverse of the exact torque map), held over the control period.
"""

from __future__ import annotations

import numpy as np

from mjquad.control.torque import euler_acceleration
from mjquad.vehicles.plant import PlantContext


def derivative(state: np.ndarray, u: np.ndarray, g: float) -> np.ndarray:
    """Time derivative of ``(..., N, 12)`` thesis states under held inputs ``(..., N, 4)`` (3.24)."""
    phi, theta, psi = state[..., 3], state[..., 4], state[..., 5]
    cp, sp, ct, st, cs, ss = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    out = np.empty_like(state)
    out[..., 0:6] = state[..., 6:12]
    u1 = u[..., 0]
    out[..., 6] = u1 * (cs * st * cp + ss * sp)
    out[..., 7] = u1 * (ss * st * cp - cs * sp)
    out[..., 8] = u1 * ct * cp - g
    out[..., 9:12] = u[..., 1:4]
    return out


def rk4_step(state: np.ndarray, u: np.ndarray, g: float, dt: float) -> np.ndarray:
    """One classical Runge-Kutta step of (3.24) with ``u`` held [s]."""
    k1 = derivative(state, u, g)
    k2 = derivative(state + 0.5 * dt * k1, u, g)
    k3 = derivative(state + 0.5 * dt * k2, u, g)
    k4 = derivative(state + dt * k3, u, g)
    return state + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class ReferencePlant:
    """(3.24) for N agents, stepped like the MuJoCo plant (a :class:`~mjquad.vehicles.plant.Plant`).

    ``mass`` [kg] and ``inertia`` [kg m^2] (the vehicle's) turn the commanded wrench back into
    ``u``: with the exact torque map and the nominal figures, ``u`` is the controller's own.
    """

    name = "reference"

    def __init__(self, state0: np.ndarray, dt: float, g: float, mass, inertia):
        self.x = np.array(state0, dtype=float)
        self.dt, self.g = float(dt), float(g)
        self.mass, self.inertia = np.asarray(mass, float), np.asarray(inertia, float)
        self.u = np.zeros(self.x.shape[:-1] + (4,))
        self.u[..., 0] = g
        self.n_agents = self.x.shape[-2]

    @classmethod
    def from_context(cls, ctx: PlantContext) -> "ReferencePlant":
        return cls(ctx.state0, ctx.timestep, ctx.gravity, ctx.vehicle.mass, ctx.vehicle.inertia)

    def state(self) -> np.ndarray:
        return self.x.copy()

    def body_rates(self) -> np.ndarray:
        """``(..., N, 3)`` body rates ``nu = W(eta) eta_d`` [rad/s] of the current state."""
        eta, eta_d = self.x[..., 3:6], self.x[..., 9:12]
        cp, sp, ct, st = np.cos(eta[..., 0]), np.sin(eta[..., 0]), np.cos(eta[..., 1]), np.sin(eta[..., 1])
        return np.stack([eta_d[..., 0] - st * eta_d[..., 2], cp * eta_d[..., 1] + ct * sp * eta_d[..., 2],
                         -sp * eta_d[..., 1] + ct * cp * eta_d[..., 2]], axis=-1)

    def apply(self, thrust: np.ndarray, torques: np.ndarray) -> None:
        """Hold ``u1 = T / m`` and the ``eta_dd`` the torques [N m] produce now, until the next apply."""
        u = np.empty(self.x.shape[:-1] + (4,))
        u[..., 0] = np.asarray(thrust, float) / self.mass
        u[..., 1:4] = euler_acceleration(self.x[..., 3:6], self.x[..., 9:12], np.asarray(torques, float),
                                         self.body_rates(), self.inertia)
        self.u = u

    def step(self, n: int) -> None:
        for _ in range(n):
            self.x = rk4_step(self.x, self.u, self.g, self.dt)

    def set_agent_state(self, i: int, s: np.ndarray) -> None:
        self.x[i] = s

    def problem(self) -> str:
        """A plant-level reason to stop (none for this model)."""
        return ""
