"""The fleet as MuJoCo rigid bodies, commanded with thrust and body torques (registered ``"mujoco"``)."""

from __future__ import annotations

import mujoco
import numpy as np

from mjquad.core.rotation import W, body_rate_to_euler_rate, euler_to_quat, quat_to_euler, quat_to_matrix
from mjquad.vehicles import fleet as fleet_mod
from mjquad.vehicles.plant import PlantContext


class MujocoPlant:
    """N free bodies of one compiled :class:`~mjquad.vehicles.fleet.Fleet` (a :class:`Plant`)."""

    name = "mujoco"

    def __init__(self, fleet: fleet_mod.Fleet):
        self.fleet = fleet
        self.model = fleet.model
        self.data = fleet.make_data()
        self.n_agents = fleet.n_agents
        n = self.n_agents
        self._qpos = self.data.qpos.reshape(n, 7)  # views: layout guaranteed by fleet.build
        self._qvel = self.data.qvel.reshape(n, 6)
        self._ctrl = self.data.ctrl.reshape(n, 4) if fleet.actuated else None
        self._nu = np.zeros((n, 3))
        self._wrench = None  # xfrc mode: the last applied (thrust, torques)
        self._badqacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
        self._warnings = self.data.warning.number  # a live view: one index per tick, not a struct

    @classmethod
    def from_context(cls, ctx: PlantContext) -> "MujocoPlant":
        spec = fleet_mod.FleetSpec(
            positions=ctx.positions, euler=ctx.euler, actuator_limits=ctx.actuator_limits,
            vehicle_contacts=ctx.vehicle_contacts, gravity=ctx.gravity, timestep=ctx.timestep, vehicle=ctx.vehicle,
            integrator=ctx.integrator, actuation=ctx.transmission,
        )
        return cls(fleet_mod.build_cached(spec))

    def state(self) -> np.ndarray:
        """(N, 12) thesis-order states from the free joints (world linear, body angular velocity)."""
        q, v = self._qpos, self._qvel
        eta = quat_to_euler(q[:, 3:7])
        self._nu = v[:, 3:6].copy()
        return np.concatenate([q[:, 0:3], eta, v[:, 0:3], body_rate_to_euler_rate(eta, self._nu)], axis=1)

    def body_rates(self) -> np.ndarray:
        """(N, 3) body angular velocity [rad/s] read by the last :meth:`state`."""
        return self._nu

    def apply(self, thrust: np.ndarray, torques: np.ndarray) -> None:
        """Site motors (ctrl) or, in xfrc mode, the same wrench written into ``xfrc_applied``."""
        if self._ctrl is not None:
            self._ctrl[:, 0] = thrust
            self._ctrl[:, 1:4] = torques
        else:  # written by step(n), which knows how long it is held
            self._wrench = (np.asarray(thrust, dtype=float), np.asarray(torques, dtype=float))

    def step(self, n: int) -> None:
        if self._ctrl is None and self._wrench is not None:
            self._write_xfrc(*self._wrench, 0.5 * n * self.model.opt.timestep)
        mujoco.mj_step(self.model, self.data, nstep=n)

    def _write_xfrc(self, thrust: np.ndarray, torques: np.ndarray, half_hold: float) -> None:
        """xfrc_applied held over the next steps: the body wrench turned to the attitude
        ``half_hold`` [s] ahead at the current body rate (a site motor turns with the body inside
        RK4's substeps; the mid-hold attitude matches their average to second order)."""
        nu = self._qvel[:, 3:6]
        rate = np.linalg.norm(nu, axis=1)
        axis = nu / np.where(rate > 0, rate, 1.0)[:, None]
        c, sn = np.cos(rate * half_hold)[:, None], np.sin(rate * half_hold)[:, None]
        force = np.zeros((self.n_agents, 3))
        force[:, 2] = thrust
        turned = [v * c + np.cross(axis, v) * sn + axis * np.sum(axis * v, axis=1, keepdims=True) * (1.0 - c)
                  for v in (force, torques)]
        R = quat_to_matrix(self._qpos[:, 3:7])  # the pose the step starts from (data.xmat: the last one's)
        xfrc = self.data.xfrc_applied[self.fleet.body_rows]
        xfrc[:, :3] = np.einsum("nij,nj->ni", R, turned[0])
        xfrc[:, 3:] = np.einsum("nij,nj->ni", R, turned[1])

    def set_agent_state(self, i: int, s: np.ndarray) -> None:
        """Prescribe agent i's state (a virtual leader): pose and velocities of its free joint."""
        self._qpos[i, 0:3] = s[0:3]
        self._qpos[i, 3:7] = euler_to_quat(s[3:6])
        self._qvel[i, 0:3] = s[6:9]
        self._qvel[i, 3:6] = W(s[3:6]) @ s[9:12]

    def problem(self) -> str:
        if self._warnings[self._badqacc] > 0:
            return "MuJoCo reported an unstable acceleration (mjWARN_BADQACC)"
        return ""
