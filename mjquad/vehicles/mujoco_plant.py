"""The fleet as MuJoCo rigid bodies, commanded with thrust and body torques (registered ``"mujoco"``)."""

from __future__ import annotations

import mujoco
import numpy as np

from mjquad.core.rotation import W, body_rate_to_euler_rate, euler_to_quat, quat_to_euler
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
        self._badqacc = int(mujoco.mjtWarning.mjWARN_BADQACC)

    @classmethod
    def from_context(cls, ctx: PlantContext) -> "MujocoPlant":
        spec = fleet_mod.FleetSpec(
            positions=ctx.positions, euler=ctx.euler, actuator_limits=ctx.actuator_limits,
            vehicle_contacts=ctx.vehicle_contacts, gravity=ctx.gravity, timestep=ctx.timestep, vehicle=ctx.vehicle,
        )
        return cls(fleet_mod.build(spec))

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
        else:
            fleet_mod.apply_body_wrench(self.data, self.fleet, thrust, torques, self.data.xmat[self.fleet.body_rows])

    def step(self, n: int) -> None:
        mujoco.mj_step(self.model, self.data, nstep=n)

    def set_agent_state(self, i: int, s: np.ndarray) -> None:
        """Prescribe agent i's state (a virtual leader): pose and velocities of its free joint."""
        self._qpos[i, 0:3] = s[0:3]
        self._qpos[i, 3:7] = euler_to_quat(s[3:6])
        self._qvel[i, 0:3] = s[6:9]
        self._qvel[i, 3:6] = W(s[3:6]) @ s[9:12]

    def problem(self) -> str:
        if self.data.warning[self._badqacc].number > 0:
            return "MuJoCo reported an unstable acceleration (mjWARN_BADQACC)"
        return ""
