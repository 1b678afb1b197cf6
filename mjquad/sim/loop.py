"""The closed loop: physics, the delayed-message layer and the consensus controller.

Every control tick (``t = k / control_rate``): read each vehicle's state, publish it to the
network, let the network deliver the delayed states, evaluate the consensus law, map it to thrust
and body torques, and step the physics until the next tick with those commands held. A recorder
samples at ``record_rate``. A run that diverges (non-finite state, roll or pitch beyond 85 deg,
consensus error beyond 1e3 m, or a MuJoCo instability warning) stops with status ``diverged`` and
its time; Ctrl-C stops it with status ``interrupted``. Either way a valid :class:`Result` returns.
"""

from __future__ import annotations

import dataclasses
import math
import platform
import time

import mujoco
import numpy as np

import mjquad
from mjquad.vehicles import fleet as fleet_mod
from mjquad.core import metrics
from mjquad.network import topology
from mjquad.control.thesis import Command, ConsensusController, ControllerConfig, body_torque
from mjquad.core.errors import ConfigError
from mjquad.control.gains import Gains
from mjquad.network.layer import Network
from mjquad.core.progress import Progress
from mjquad.vehicles.reference import ReferencePlant
from mjquad.core.result import Result
from mjquad.core.rotation import W, body_rate_to_euler_rate, euler_to_quat, quat_to_euler
from mjquad.scenario.config import Scenario, build_gains, build_topology

MAX_TILT = math.radians(85.0)  # roll or pitch beyond this: the decoupling (5.2)-(5.4) has failed
MAX_CONSENSUS_ERROR = 1e3  # m


class MujocoPlant:
    """The fleet as MuJoCo rigid bodies, commanded with thrust and body torques."""

    name = "mujoco"

    def __init__(self, fleet: fleet_mod.Fleet, torque_map: str):
        self.fleet = fleet
        self.model = fleet.model
        self.data = fleet.make_data()
        self.n_agents = fleet.n_agents
        self.torque_map = torque_map
        n = self.n_agents
        self._qpos = self.data.qpos.reshape(n, 7)  # views: layout guaranteed by fleet.build
        self._qvel = self.data.qvel.reshape(n, 6)
        self._ctrl = self.data.ctrl.reshape(n, 4) if fleet.actuated else None
        self._nu = np.zeros((n, 3))
        self._badqacc = int(mujoco.mjtWarning.mjWARN_BADQACC)

    def state(self) -> np.ndarray:
        """(N, 12) thesis-order states from the free joints (world linear, body angular velocity)."""
        q, v = self._qpos, self._qvel
        eta = quat_to_euler(q[:, 3:7])
        self._nu = v[:, 3:6].copy()
        return np.concatenate([q[:, 0:3], eta, v[:, 0:3], body_rate_to_euler_rate(eta, self._nu)], axis=1)

    def apply(self, u: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Thrust ``T = m u1`` and the body torques realising ``eta_dd = u[1:4]``; returns (N, 4)."""
        act = np.empty_like(u)
        act[:, 0] = self.fleet.mass * u[:, 0]
        act[:, 1:4] = body_torque(state[:, 3:6], state[:, 9:12], u[:, 1:4], self._nu, self.fleet.inertia, self.torque_map)
        if self._ctrl is not None:
            self._ctrl[:] = act
        else:
            fleet_mod.apply_body_wrench(self.data, self.fleet, act[:, 0], act[:, 1:4], self.data.xmat[self.fleet.body_rows])
        return act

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


class _ReferenceAdapter(ReferencePlant):
    def apply(self, u, state):  # same signature as MujocoPlant.apply
        return super().apply(u)

    def set_agent_state(self, i: int, s: np.ndarray) -> None:
        self.x[i] = s


@dataclasses.dataclass(frozen=True)
class Setup:
    """The pieces a run is built from (resolved from a :class:`Scenario`)."""

    scenario: Scenario
    topology: topology.Topology
    gains: Gains
    positions: np.ndarray
    euler: np.ndarray
    leader: object = None  # a trajectory.LeaderMotion for a virtual leader


def resolve(scenario: Scenario, gains: Gains | None = None) -> Setup:
    """Resolve the scenario's topology, gains and initial conditions (raises ConfigError)."""
    topo = build_topology(scenario.topology)
    if gains is None:
        gains = build_gains(scenario, topo)  # "designed" solves its LMI (cvxpy) here
    pos, eul = scenario.initial.arrays(topo.n_agents)
    motion = scenario.leader.build(scenario.gravity)
    if motion is not None:  # a virtual leader starts on its trajectory
        s0 = motion.state(0.0)
        pos, eul = pos.copy(), eul.copy()
        pos[0], eul[0] = s0[0:3], s0[3:6]
    return Setup(scenario, topo, gains, pos, eul, motion)


def initial_state(positions: np.ndarray, euler: np.ndarray, leader=None) -> np.ndarray:
    """(N, 12) hovering at rest at the given poses (a virtual leader: its state at t = 0)."""
    s = np.zeros((positions.shape[0], 12))
    s[:, 0:3], s[:, 3:6] = positions, euler
    if leader is not None:
        s[0] = leader.state(0.0)
    return s


def make_plant(setup: Setup, plant: str | None = None):
    sc = setup.scenario
    plant = plant or sc.plant
    spec = fleet_mod.FleetSpec(
        positions=setup.positions,
        euler=setup.euler,
        actuator_limits=sc.fleet.actuator_limits,
        vehicle_contacts=sc.fleet.vehicle_contacts,
        gravity=sc.gravity,
        timestep=sc.physics_dt,
    )
    fl = fleet_mod.build(spec)
    if plant == "mujoco":
        return MujocoPlant(fl, sc.fleet.torque_map)
    if plant == "reference":
        x0 = initial_state(setup.positions, setup.euler, setup.leader)
        return _ReferenceAdapter(x0, sc.physics_dt, sc.gravity, fl.mass, fl.inertia)
    raise ConfigError(f"plant = {plant!r}: expected mujoco or reference")


def make_network(sc: Scenario, topo: topology.Topology, x0: np.ndarray) -> Network:
    """The scenario's delayed-message layer, seeded from the scenario's one RNG."""
    nc = sc.network
    return Network(
        topo.receivers, topo.senders, topo.n_agents, nc.delay.build(), 1.0 / sc.control_rate, x0,
        nc.initial_history, np.random.default_rng(sc.seed), loss=nc.loss.build(), semantics=nc.semantics,
        message_period=None if nc.message_rate is None else 1.0 / nc.message_rate,
    )


def _overdue_age(sc: Scenario, net: Network) -> float:
    """Age [s] beyond which a channel's newest message is overdue, i.e. packets are being lost:
    the largest delay plus one message period (and a tick of slack)."""
    if net.semantics != "packet":
        return np.inf
    return net.delay.max_delay + net.message_period + 1.5 / sc.control_rate


def _feedforward(leader, ctrl: ConsensusController, t: float):
    """A virtual leader's state and the input beyond its local law, ``r = u_L - l x_L`` (6.4.2)."""
    if leader is None:
        return None, None
    s = leader.state(t)
    return s, leader.chain_input(t) - ctrl.local_law(s)


def _divergence(state: np.ndarray) -> str:
    if not math.isfinite(state.sum()):  # one reduction: any inf or NaN makes the sum non-finite
        return "non-finite state"
    if np.abs(state[:, 3:5]).max() > MAX_TILT:
        return "roll or pitch beyond 85 deg"
    return ""


class _Recorder:
    """Samples of the loop at the recording rate, preallocated for the whole run."""

    def __init__(self, n: int, n_agents: int, n_channels: int, overdue: float):
        self.times = np.zeros(n)
        self.states = np.zeros((n, n_agents, 12))
        self.inputs = np.zeros((n, n_agents, 4))
        self.actuators = np.zeros((n, n_agents, 4))
        self.delays = np.zeros((n, n_channels))
        self.lost = np.zeros((n, n_channels), dtype=bool)
        self.overdue = overdue  # age [s] beyond which a channel counts as losing packets
        self.n = 0

    def add(self, t: float, state: np.ndarray, cmd: Command | None, act, delivery) -> None:
        r = self.n
        self.times[r], self.states[r] = t, state
        if cmd is not None:  # a diverged tick records its state only
            self.inputs[r], self.actuators[r], self.delays[r] = cmd.u, act, delivery.delays
            self.lost[r] = delivery.delays > self.overdue
        self.n = r + 1

    def arrays(self) -> dict:
        k = slice(0, self.n)
        return {"times": self.times[k], "states": self.states[k], "inputs": self.inputs[k], "actuators": self.actuators[k],
                "extra": {"delays": self.delays[k], "lost": self.lost[k]}}


class _Loop:
    """One run's plant, network, controller and recorder, stepped tick by tick."""

    def __init__(self, setup: Setup, plant: str | None):
        sc, topo = setup.scenario, setup.topology
        self.setup, self.sc = setup, sc
        self.plant = make_plant(setup, plant)
        x0 = initial_state(setup.positions, setup.euler, setup.leader)
        if setup.leader is not None:
            self.plant.set_agent_state(0, x0[0])
        self.net = make_network(sc, topo, x0)
        self.ctrl = ConsensusController(
            ControllerConfig(setup.gains, sc.gravity, sc.fleet.torque_map, sc.fleet.derivative_source),
            topo.receivers, topo.senders, topo.weights, topo.n_agents,
        )
        self.n_ticks = int(round(sc.duration * sc.control_rate))
        n_rec = self.n_ticks // sc.controls_per_record + 2  # every record tick, and the final tick
        self.rec = _Recorder(n_rec, topo.n_agents, topo.n_channels, _overdue_age(sc, self.net))

    def tick(self, k: int) -> str:
        """Control tick k: sense, publish, deliver, control, record; a divergence reason or ''."""
        t = k / self.sc.control_rate
        lead, ff = _feedforward(self.setup.leader, self.ctrl, t)
        if lead is not None:
            self.plant.set_agent_state(0, lead)
        s = self.plant.state()
        reason = _divergence(s) or self.plant.problem()
        cmd = act = d = None
        if not reason:
            self.net.publish(t, s)
            d = self.net.deliver(t)
            cmd = self.ctrl(s, d.stacked, ff)
            act = self.plant.apply(cmd.u, s)
        if k % self.sc.controls_per_record == 0 or reason or k == self.n_ticks:
            self.rec.add(t, s, cmd, act, d)
            if not reason and metrics.consensus_error(s) > MAX_CONSENSUS_ERROR:
                reason = f"consensus error beyond {MAX_CONSENSUS_ERROR:g} m"
        return reason

    def run(self, progress: bool) -> tuple[str, float | None, str]:
        """(status, status time [s], reason)."""
        sc = self.sc
        k = 0
        with Progress(sc.duration, f"{sc.name} ({self.plant.name})", " s", force=progress) as bar:
            try:
                for k in range(self.n_ticks + 1):
                    reason = self.tick(k)
                    if reason:
                        return "diverged", k / sc.control_rate, reason
                    if k % sc.controls_per_record == 0:
                        bar.update(k / sc.control_rate)
                    if k < self.n_ticks:
                        self.plant.step(sc.steps_per_control)
            except KeyboardInterrupt:
                return "interrupted", k / sc.control_rate, ""
        return "completed", None, ""

    def result(self, status: str, status_time, reason: str, wall_time: float) -> Result:
        sc, topo = self.sc, self.setup.topology
        return Result(
            **self.rec.arrays(), status=status, status_time=status_time, reason=reason, plant=self.plant.name,
            cutoff=sc.cutoff, channels=self.net.channel_report(),
            meta={
                "scenario": sc.name, "topology": topo.name, "gains": self.setup.gains.as_dict(),
                "delay": sc.network.delay.tau, "delay_model": sc.network.delay.model, "semantics": sc.network.semantics,
                "loss_model": sc.network.loss.model, "leader_motion": sc.leader.motion, "seed": sc.seed,
                "wall_time": wall_time,
                "versions": {"mjquad": mjquad.__version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
                             "python": platform.python_version()},
            },
        )


def run(scenario: Scenario, *, plant: str | None = None, gains: Gains | None = None, progress: bool = False) -> Result:
    """Simulate ``scenario`` and return its :class:`Result` (never raises for a divergent run)."""
    wall0 = time.perf_counter()
    loop = _Loop(resolve(scenario, gains), plant)
    status, status_time, reason = loop.run(progress)
    return loop.result(status, status_time, reason, time.perf_counter() - wall0)
