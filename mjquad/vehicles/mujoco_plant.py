"""The fleet as MuJoCo rigid bodies (registered ``"mujoco"``), driven by the controller's wrench:
directly (body-wrench site motors, ``fleet.actuation = "wrench"``) or through the mixer into four
rotor actuators per vehicle (``"rotors"``), with rotor limits and a first-order motor lag.

Besides the :class:`~mjquad.vehicles.plant.Plant` protocol it offers what the effects of a real
vehicle need: :meth:`MujocoPlant.rotor_commands`, :meth:`~MujocoPlant.rotor_thrusts`,
:meth:`~MujocoPlant.saturated`, :meth:`~MujocoPlant.rotation` and
:meth:`~MujocoPlant.apply_external` (a world-frame wrench at each centre of mass).
"""

from __future__ import annotations

import copy
import dataclasses

import mujoco
import numpy as np

from mjquad.control.mixer import Mixer
from mjquad.core.rotation import W, body_rate_to_euler_rate, euler_to_quat, quat_to_euler, quat_to_matrix
from mjquad.vehicles import fleet as fleet_mod
from mjquad.vehicles import mjwarnings
from mjquad.vehicles.plant import PlantContext

def _actuation(ctx: PlantContext) -> str:
    """FleetSpec.actuation from the scenario's fleet.actuation and fleet.transmission: rotor
    actuators (always MuJoCo actuators: their lag is MuJoCo's actuator state), else the wrench
    through site motors or xfrc_applied."""
    return "rotors" if ctx.actuation == "rotors" else ctx.transmission


@dataclasses.dataclass(frozen=True)
class PlantArrays:
    """A MuJoCo plant's arrays for a compiled tick (views into its MjData, shared, not copies).

    Attributes:
        qpos, qvel: (N, 7) and (N, 6) the free joints' rows.
        ctrl: (N, 4) actuator commands (site motors or rotors), or None (xfrc transmission).
        xfrc: (N, 6) the vehicles' xfrc_applied rows (xfrc transmission), or None.
        warnings: MuJoCo's warning counters (``data.warning.number``); fatal: the indices that stop a run.
        model, data: the MjModel (the run's private copy) and MjData.
        mixer: rotor mode: the :class:`~mjquad.control.mixer.Mixer` that turns each wrench into
            the rotors' ctrl; else None.
        lag: rotor mode with separate spin-up and spin-down constants: ``(up, down)`` [s], the
            time constant a rotor gets when its command is at or above (below) its thrust ``act``;
            else None.
        act: (N * 4,) the rotors' lag state (``data.act``; empty without a lag); dynprm: the
            model's ``actuator_dynprm`` (column 0: each rotor's time constant).
        xmat: (N, 9) the vehicle bodies' rotation matrices (``data.xmat``, as :meth:`MujocoPlant.rotation`
            reads them); qfrc: (N, 6) the free joints' ``qfrc_applied`` (:meth:`MujocoPlant.apply_joint_wrench`).
    """

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray | None
    xfrc: np.ndarray | None
    warnings: np.ndarray
    fatal: np.ndarray
    model: mujoco.MjModel
    data: mujoco.MjData
    mixer: Mixer | None = None
    lag: tuple[float, float] | None = None
    act: np.ndarray | None = None
    dynprm: np.ndarray | None = None
    xmat: np.ndarray | None = None
    qfrc: np.ndarray | None = None


def free_joint_rows(states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A free joint's ``qpos`` (..., 7) and ``qvel`` (..., 6) rows for thesis-order states (..., 12):
    position, the ZYX Euler angles as a quaternion, world linear velocity, body angular velocity
    ``W(eta) eta_dot``."""
    s = np.asarray(states, dtype=float)
    qpos = np.concatenate([s[..., 0:3], euler_to_quat(s[..., 3:6])], axis=-1)
    qvel = np.concatenate([s[..., 6:9], np.matmul(W(s[..., 3:6]), s[..., 9:12, None])[..., 0]], axis=-1)
    return qpos, qvel


def fleet_spec(ctx: PlantContext) -> fleet_mod.FleetSpec:
    """The fleet a run on this plant composes and compiles (``mjquad model`` writes the same)."""
    return fleet_mod.FleetSpec(
        positions=ctx.positions, euler=ctx.euler, actuator_limits=ctx.actuator_limits,
        vehicle_contacts=ctx.vehicle_contacts, gravity=ctx.gravity, timestep=ctx.timestep, vehicle=ctx.vehicle,
        actuation=_actuation(ctx), motor_tau=ctx.motor_tau, integrator=ctx.integrator,
        motor_tau_down=ctx.motor_tau_down, rotor_max_thrust=ctx.rotor_max_thrust,
    )


class MujocoPlant:
    """N free bodies of one compiled :class:`~mjquad.vehicles.fleet.Fleet` (a :class:`Plant`).

    In rotor mode :meth:`apply` mixes each wrench into rotor thrusts (``allocation`` policy, box
    ``[0, f_max]`` when the fleet has actuator limits) and writes them to ``ctrl``; with separate
    spin-up and spin-down constants it sets each rotor's time constant by the sign of command
    minus actual thrust (exact for a command held over the tick: the first-order response moves
    monotonically towards it).
    """

    name = "mujoco"

    def __init__(self, fleet: fleet_mod.Fleet, allocation: str = "yaw-first"):
        self.fleet = fleet
        # A private copy: build_cached shares one compiled fleet between runs, and a run may write
        # into its model (the spin-up/down lag's dynprm, [mismatch]'s masses): never into another's.
        self.model = copy.copy(fleet.model)
        self.data = fleet.make_data()
        self.n_agents = fleet.n_agents
        n, spec = self.n_agents, fleet.spec
        self._qpos = self.data.qpos.reshape(n, 7)  # views: layout guaranteed by fleet.build
        self._qvel = self.data.qvel.reshape(n, 6)
        self._ctrl = self.data.ctrl.reshape(n, 4) if fleet.actuated else None
        self._nu = np.zeros((n, 3))
        self._fatal = mjwarnings.FATAL_INDEX  # the warnings that stop a run
        self._warnings = self.data.warning.number  # a live view: one index per tick, not a struct
        self.rotors = spec.actuation == "rotors"
        self._allocation = allocation
        self._mixer = None  # built on first use: a wrench-mode vehicle needs no rotor data
        self._wrench = self.mixer.wrench(fleet.hover_ctrl) if self.rotors else fleet.hover_ctrl.copy()
        self._rising = np.zeros(4 * n, dtype=bool)
        self._act = self.data.act.reshape(n, 4) if spec.lagged else None
        down = spec.motor_tau if spec.motor_tau_down is None else spec.motor_tau_down
        self._updown = (spec.motor_tau, down) if spec.lagged and down != spec.motor_tau else None
        self._dynprm = self.model.actuator_dynprm[:, 0]  # a view: the lag's time constant per rotor
        self._xfrc_pending = False  # xfrc mode: a wrench applied, written by step(n)
        self._external = None  # (N, 6) world force and torque held on every centre of mass, or None

    @property
    def mixer(self) -> Mixer:
        """The vehicle's mixer (rotor limits of the fleet; enforced when it has actuator limits)."""
        if self._mixer is None:
            spec = self.fleet.spec
            self._mixer = Mixer(spec.vehicle.rotors.allocation(), spec.f_max, limited=bool(spec.actuator_limits),
                                policy=self._allocation)
        return self._mixer

    @classmethod
    def from_context(cls, ctx: PlantContext) -> "MujocoPlant":
        return cls(fleet_mod.build_cached(fleet_spec(ctx)), ctx.allocation)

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
        """Rotor mode: the mixed rotor thrusts (ctrl); site mode: the wrench (ctrl); xfrc mode:
        the same wrench written into ``xfrc_applied`` (plus any :meth:`apply_external` wrench)."""
        w = self._wrench
        w[:, 0] = thrust
        w[:, 1:4] = torques
        if self.rotors:
            f = self.mixer(w, out=self._ctrl)  # straight into ctrl
            if self._updown is not None:  # spin-up where the command is above the actual thrust
                up, down = self._updown
                np.greater_equal(f.ravel(), self._act.ravel(), out=self._rising)
                self._dynprm[:] = down
                np.copyto(self._dynprm, up, where=self._rising)
        elif self._ctrl is not None:
            self._ctrl[:] = w
        else:  # xfrc: written by step(n), which knows how long it is held
            self._xfrc_pending = True

    def apply_external(self, force_world: np.ndarray, torque_world: np.ndarray) -> None:
        """Hold an extra world-frame force ``(N, 3)`` [N] and torque ``(N, 3)`` [N m] on each
        vehicle's centre of mass until the next call (``data.xfrc_applied``; in xfrc mode added
        to the commanded wrench when :meth:`step` writes it)."""
        ext = np.concatenate([np.asarray(force_world, dtype=float), np.asarray(torque_world, dtype=float)], axis=1)
        if self._ctrl is not None:
            self.data.xfrc_applied[self.fleet.body_rows] = ext
        self._external = ext

    def apply_joint_wrench(self, force_world: np.ndarray, torque_body: np.ndarray) -> None:
        """Hold an extra force ``(N, 3)`` [N, world frame] and torque ``(N, 3)`` [N m, body frame]
        at each vehicle's frame origin (the nominal centre of mass and thrust centre) until the next
        call, as the free joints' generalised forces (``qfrc_applied``: translational dofs in world
        axes, rotational ones in body axes). The same as :meth:`apply_external` when the centre of
        mass is at the origin, without the per-body Jacobians ``xfrc_applied`` costs MuJoCo each
        step (measured 8 us of a 36 us RK4 step of 4 vehicles). The realistic aerodynamics."""
        q = self.data.qfrc_applied.reshape(self.n_agents, 6)
        q[:, 0:3] = force_world
        q[:, 3:6] = torque_body

    def cut_rotors(self, stopped: np.ndarray) -> None:
        """Rotor mode: the rotors ``stopped`` ``(N, 4)`` get a zero command (a motor failure, issue
        13), spinning down with the lag's spin-down constant; call after :meth:`apply`."""
        self._ctrl[stopped] = 0.0
        if self._updown is not None:
            self._dynprm[stopped.ravel()] = self._updown[1]

    def rotor_commands(self) -> np.ndarray:
        """``(N, 4)`` commanded rotor thrusts [N]: the mixer's output in rotor mode; in wrench
        mode the exact rotor image ``A^-1 w`` of the commanded wrench (unlimited)."""
        return self._ctrl.copy() if self.rotors else self.mixer.exact(self._wrench)

    def rotor_thrusts(self) -> np.ndarray:
        """``(N, 4)`` actual rotor thrusts [N] now: the lag's state (``data.act``) or the held
        command; in wrench mode the rotor image of the wrench being applied."""
        if self._act is not None:
            return self._act.copy()
        if self.rotors:  # instant rotors: the command (within the box when the mixer enforced it)
            return self._ctrl.copy()
        return self.mixer.exact(self._applied_wrench())

    def _applied_wrench(self) -> np.ndarray:
        if self._ctrl is None or not self.fleet.spec.actuator_limits:
            return self._wrench
        r = self.model.actuator_ctrlrange.reshape(self.n_agents, 4, 2)
        return np.clip(self._wrench, r[..., 0], r[..., 1])

    def saturated(self) -> np.ndarray:
        """``(N,)`` True where a commanded rotor thrust is at or beyond its box [0, f_max]."""
        return self.mixer.at_limit(self.rotor_commands())

    def rotation(self) -> np.ndarray:
        """``(N, 3, 3)`` body-to-world rotation matrices (a copy of ``data.xmat``'s rows)."""
        return self.data.xmat[self.fleet.body_rows].reshape(self.n_agents, 3, 3).copy()

    def step(self, n: int) -> None:
        if self._ctrl is None and self._xfrc_pending:
            self._write_xfrc(self._wrench[:, 0], self._wrench[:, 1:4], 0.5 * n * self.model.opt.timestep)
            if self._external is not None:
                self.data.xfrc_applied[self.fleet.body_rows] += self._external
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
        self._qpos[i], self._qvel[i] = free_joint_rows(s)

    def arrays(self) -> PlantArrays:
        """Views of the state, command and warning arrays, for a compiled tick that writes the
        command and reads the state in place (see :class:`PlantArrays`)."""
        xfrc = self.data.xfrc_applied[self.fleet.body_rows] if self._ctrl is None else None
        return PlantArrays(self._qpos, self._qvel, self._ctrl, xfrc, self._warnings, self._fatal, self.model, self.data,
                           self.mixer if self.rotors else None, self._updown, self.data.act, self.model.actuator_dynprm,
                           self.data.xmat[self.fleet.body_rows], self.data.qfrc_applied.reshape(self.n_agents, 6))

    def bind_body_rates(self, rates: np.ndarray) -> None:
        """:meth:`body_rates` reads ``rates`` (N, 3) from now on (a compiled tick writes them)."""
        self._nu = rates

    def problem(self) -> str:
        """Why the physics can no longer be trusted (a fatal MuJoCo warning rose), or ''."""
        return mjwarnings.reason(self._warnings)

    def warnings(self) -> dict[str, int]:
        """``{name: count}`` of MuJoCo's warnings issued so far (data.warning)."""
        return mjwarnings.counts(self._warnings)
