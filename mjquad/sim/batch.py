"""B scenarios of one fleet shape in one process: :func:`run_batch`, each fleet bit-identical to ``mjquad.run``.

    results = run_batch([sc_a, sc_b, ...])        # one Result per scenario, in order
    for idx in groups(scenarios): ...              # split a list into batches run_batch accepts
    results = run_grouped(scenarios, batch_size=64)  # any list: grouped, chunked, in input order

For the sweep runner: pass resolved :class:`Scenario` objects (overrides applied); a batch that
raises (a scenario's gains cannot be designed, a refusal) raises for all of it, so run its
scenarios one by one with ``mjquad.run`` to attribute the error to its row. Memory: a batch holds
B recordings at once (``B x`` what one run preallocates; 64 thesis-f runs of 120 s at 100 Hz:
about 0.55 GB), so ``batch_size`` bounds it.

What may differ between the scenarios of a batch: ``seed``, ``network.delay`` (any model and its
parameters), ``network.loss`` and ``name``; ``gains`` when they resolve to the same numbers. The
rest (topology, vehicle, fleet options, initial conditions, leader, rates, duration, plant,
controller, network semantics and message rate) must be equal: anything else is refused with
a one-line :class:`ConfigError` naming the first key that differs. Equal durations are required
because the fleets tick in lockstep; :func:`groups` partitions any list into runnable batches
(the sweep runner calls it on its resolved scenarios, then :func:`run_batch` on each group).

Per tick, with a leading fleet axis ``(B, N, 12)``: the state of all fleets from the batch's
state rows, one :class:`~mjquad.network.batch.BatchNetwork` publish and delivery (each fleet its
own delay model, loss model and RNG streams, built from its own seed as ``make_network`` does),
one call of the thesis controller (vectorised over the leading axis), the commands written into
the batch's ctrl rows, and ``mujoco.batch.Batch.step`` on ``nthread`` threads (one MjData state
row per fleet; bit-identical to a loop of ``mj_step``). The reference plant (3.24) is vectorised
over the fleet axis as it is. There is no Python loop over fleets per tick, except at a fleet's
divergence (its exact reason is taken from the solo check) and in the documented fallbacks of
:mod:`mjquad.network.batch`. What the batch reproduces is the loop's tick as it is (plant,
network, controller, recorder); a new per-run element of that tick (sensor noise, wind: each its
own child stream of the seed) needs its batched form here too, and a test in tests/test_batch.py.

A fleet that diverges stops at its tick, as alone: its last row records its state, its channel
counters are taken at that point, and it is no longer stepped; the others go on. Ctrl-C stops
every running fleet with status ``interrupted``. Samples are kept in one ``(B, T, ...)`` block
(in memory: ``B`` times one run's recording, checked against the pre-flight memory limit); each
Result holds views of its fleet's rows.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import platform
import time
import types
from typing import Sequence

import mujoco
import mujoco.batch  # Batch: many MjData state rows of one model, stepped on a thread pool
import numpy as np

import mjquad
from mjquad.control.thesis import ThesisController
from mjquad.core import metrics
from mjquad.core.errors import ConfigError
from mjquad.core.progress import Progress
from mjquad.core.result import Result
from mjquad.core.rotation import W, body_rate_to_euler_rate, euler_to_quat, quat_to_euler
from mjquad.network.batch import BatchNetwork
from mjquad.sim import guard
from mjquad.scenario.config import Scenario, build_topology
from mjquad.sim import loop as solo
from mjquad.sim.recorder import sample_count
from mjquad.vehicles import mjwarnings
from mjquad.vehicles.mujoco_plant import MujocoPlant

# Keys that may differ between the scenarios of one batch (gains: compared once resolved).
FREE_KEYS = ("name", "seed", "network.delay", "network.loss", "gains")
# Beyond this magnitude a state is checked by the solo test: below it no sum of a fleet's values
# overflows, so "every element within it" implies loop._divergence's finite sum (a safe superset).
_BIG = 1e150


# -- which scenarios batch together ---------------------------------------------------------------
def _first_difference(a, b, prefix: str = "") -> str | None:
    """The first key path (outside FREE_KEYS) whose values differ, or None."""
    for f in dataclasses.fields(a):
        path = prefix + f.name
        if path in FREE_KEYS:
            continue
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if dataclasses.is_dataclass(va) and type(va) is type(vb):
            sub = _first_difference(va, vb, path + ".")
            if sub:
                return sub
        elif type(va) is not type(vb) or va != vb:
            return path
    return None


def _gains_key(gains) -> tuple:
    return tuple(tuple(np.asarray(getattr(gains, k), float).ravel()) for k in ("k2", "k4", "l2", "l4", "yaw_pd"))


def _gains_source(sc: Scenario) -> tuple:
    """What a scenario's gains resolve from: the key, and the delay where the gains are designed at
    it (``designed``, or a table with ``designed = true`` and no ``tau`` of its own)."""
    g = sc.gains
    designed = g == "designed" or (getattr(g, "designed", False) and getattr(g, "tau", None) is None)
    return g, sc.network.delay.tau if designed else None


def _lookup(sc, path: str):
    for part in path.split("."):
        sc = getattr(sc, part)
    return sc


def unsupported(sc: Scenario) -> str | None:
    """The key of the first feature a batch does not fly (it has no fleet axis for it), or None:
    rotor actuation, the realism tables, formations, the safety filter, contact monitors, channel
    queues, faults, radio range and switching graphs (the channel gate). Such a
    scenario runs alone (:func:`groups` puts it in a group of its own; :func:`run_batch` refuses it);
    so does one with controller options."""
    checks = (("fleet.actuation", sc.fleet.actuation != "wrench"), ("fleet.vehicle_contacts", sc.fleet.vehicle_contacts),
              *((t, getattr(getattr(sc, t, None), "enabled", False)) for t in ("aero", "wind", "sensing", "mismatch", "observer")),
              ("formation", getattr(sc.formation, "active", False)), ("safety.mode", sc.safety.mode != "off"),
              ("network.capacity", sc.network.capacity is not None), ("flight_stack.kind", sc.flight_stack.enabled),
              ("controller", getattr(sc.controller_settings(), "active", bool(sc.controller_options))))
    # active options' integrals and observers have no fleet axis
    key = next((key for key, on in checks if on), None)
    if key is None and solo.make_gate(sc, build_topology(sc.topology)) is not None:
        key = "faults" if sc.faults else "network.radio or network.switching"
    return key


def check_compatible(scenarios: Sequence[Scenario], setups: Sequence[solo.Setup] | None = None) -> None:
    """Raise a one-line ConfigError naming the first key in which a scenario differs from the first."""
    if not scenarios:
        raise ConfigError("run_batch: scenarios = []: expected at least one scenario")
    a = scenarios[0]
    for i, sc in enumerate(scenarios):
        key = unsupported(sc)
        if key is not None:
            raise ConfigError(f"run_batch: scenario {i} ({sc.name}) sets {key}, which a batch does not fly; "
                              "run it with mjquad.run")
    for i, b in enumerate(scenarios[1:], 1):
        key = _first_difference(a, b)
        if key is None and setups is not None and _gains_key(setups[i].gains) != _gains_key(setups[0].gains):
            key = "gains"
        if key is not None:
            shown = (setups[0].gains.name, setups[i].gains.name) if key == "gains" else (_lookup(a, key), _lookup(b, key))
            raise ConfigError(
                f"run_batch: scenario {i} ({b.name}) has {key} = {shown[1]!r}, scenario 0 {shown[0]!r}: a batch may differ "
                f"only in {', '.join(FREE_KEYS)} (gains resolving equal); split it with mjquad.sim.batch.groups")


def groups(scenarios: Sequence[Scenario]) -> list[list[int]]:
    """Indices of ``scenarios`` split into batches :func:`run_batch` accepts, in first-seen order.

    Compared by key, without resolving gains: scenarios whose gains are given by different names or
    values land in different groups, and so do designed gains at different delays."""
    out: list[list[int]] = []
    heads: list[Scenario] = []
    for i, sc in enumerate(scenarios):
        if unsupported(sc) is not None:  # alone: the batch has no fleet axis for its feature
            heads.append(None)
            out.append([i])
            continue
        for head, members in zip(heads, out):
            if head is None:
                continue
            if _first_difference(head, sc) is None and _gains_source(head) == _gains_source(sc):
                members.append(i)
                break
        else:
            heads.append(sc)
            out.append([i])
    return out


# -- plants with a fleet axis ---------------------------------------------------------------------
class _MujocoFleets:
    """B copies of one compiled fleet on a ``mujoco.batch.Batch``: arrays ``(B, N, ...)``."""

    name = "mujoco"

    def __init__(self, plant, n_fleets: int, nthread: int):
        fleet = plant.fleet
        self.fleet, self.n = fleet, fleet.n_agents
        self.batch = mujoco.batch.Batch(plant.model, n_fleets, nthread)
        b, n = n_fleets, self.n
        self.batch.reset(keyframe=fleet.hover_key)  # as Fleet.make_data: the hover key, then mj_forward
        self._qpos = self.batch.bind("qpos").reshape(b, n, 7)  # views of the state rows
        self._qvel = self.batch.bind("qvel").reshape(b, n, 6)
        self._ctrl = self.batch.bind("ctrl").reshape(b, n, 4) if fleet.actuated else None
        self._xfrc = None if fleet.actuated else self.batch.bind("xfrc_applied")  # (B, nbody, 6) view
        self._wrench = None  # xfrc mode: the last applied (thrust, torques), (B, N) and (B, N, 3)
        self.model = plant.model
        self._nu = np.zeros((b, n, 3))
        self._fatal = mjwarnings.FATAL_INDEX

    def state(self) -> np.ndarray:
        """(B, N, 12) thesis-order states: MujocoPlant.state with a fleet axis."""
        q, v = self._qpos, self._qvel
        eta = quat_to_euler(q[..., 3:7])
        self._nu = v[..., 3:6].copy()
        return np.concatenate([q[..., 0:3], eta, v[..., 0:3], body_rate_to_euler_rate(eta, self._nu)], axis=-1)

    def body_rates(self) -> np.ndarray:
        return self._nu

    def apply(self, thrust: np.ndarray, torques: np.ndarray) -> None:
        if self._ctrl is not None:
            self._ctrl[..., 0] = thrust
            self._ctrl[..., 1:4] = torques
        else:  # xfrc: written by step(n), which knows how long it is held (as MujocoPlant)
            self._wrench = (np.asarray(thrust, dtype=float), np.asarray(torques, dtype=float))

    def _write_xfrc(self, half_hold: float) -> None:
        """MujocoPlant._write_xfrc itself, on the B x N vehicles as one flat fleet: one definition of
        the xfrc wrench (it is elementwise per vehicle, so the flat rows get the solo floats)."""
        b, n = self._qpos.shape[:2]
        thrust, torques = self._wrench
        flat = types.SimpleNamespace(
            _qpos=self._qpos.reshape(b * n, 7), _qvel=self._qvel.reshape(b * n, 6), n_agents=b * n,
            fleet=types.SimpleNamespace(body_rows=slice(None)), data=types.SimpleNamespace(xfrc_applied=np.zeros((b * n, 6))))
        MujocoPlant._write_xfrc(flat, thrust.reshape(b * n), torques.reshape(b * n, 3), half_hold)
        self._xfrc[:, self.fleet.body_rows] = flat.data.xfrc_applied.reshape(b, n, 6)

    def restart(self, fleets: np.ndarray) -> None:
        """``fleets``' state rows back to the hover key (the initial states), as at construction."""
        self.batch.reset(ids=fleets, keyframe=self.fleet.hover_key)

    def step(self, n: int, ids=None) -> dict[int, str]:
        """n physics steps of fleets ``ids`` (None: all); ``{fleet: MuJoCo's error}`` of those whose
        mj_step raised (they keep their state before the call; the others stepped)."""
        if self._ctrl is None and self._wrench is not None:
            self._write_xfrc(0.5 * n * self.model.opt.timestep)
        try:
            self.batch.step(ids, nstep=n)
        except mujoco.batch.SimulationError as e:
            return {int(f): self.batch.error(int(f)) for f in e.ids}
        return {}

    def set_leader(self, s: np.ndarray) -> None:
        """Every fleet's agent 0 prescribed to ``s`` (12,): MujocoPlant.set_agent_state(0, s)."""
        self._qpos[:, 0, 0:3] = s[0:3]
        self._qpos[:, 0, 3:7] = euler_to_quat(s[3:6])
        self._qvel[:, 0, 0:3] = s[6:9]
        self._qvel[:, 0, 3:6] = W(s[3:6]) @ s[9:12]

    def problems(self) -> np.ndarray:
        """(B,) True where a fatal MuJoCo warning rose (mjwarnings.FATAL)."""
        return (self.batch.warning[:, self._fatal, 0] > 0).any(axis=1)

    def problem(self, f: int) -> str:
        """Fleet f's MujocoPlant.problem."""
        return mjwarnings.reason(self.batch.warning[f, :, 0])

    def warnings(self, f: int) -> dict[str, int]:
        """Fleet f's MujocoPlant.warnings."""
        return mjwarnings.counts(self.batch.warning[f, :, 0])


class _ReferenceFleets:
    """The reference plant (3.24), already vectorised over leading axes, on ``(B, N, 12)``."""

    name = "reference"

    def __init__(self, plant, state0: np.ndarray):
        from mjquad.vehicles.reference import ReferencePlant

        self.plant = ReferencePlant(state0, plant.dt, plant.g, plant.mass, plant.inertia)
        self.x0, self.u0 = np.array(state0[0]), self.plant.u[0].copy()  # the initial state and command
        self.state, self.body_rates, self.apply = self.plant.state, self.plant.body_rates, self.plant.apply

    def step(self, n: int, ids=None) -> dict[int, str]:
        if ids is None:
            self.plant.step(n)
            return {}
        sub = copy.copy(self.plant)  # only the running fleets: ReferencePlant.step on their rows
        sub.x, sub.u = self.plant.x[ids], self.plant.u[ids]
        sub.step(n)
        self.plant.x[ids] = sub.x
        return {}

    def set_leader(self, s: np.ndarray) -> None:
        self.plant.x[:, 0] = s

    def restart(self, fleets: np.ndarray) -> None:
        self.plant.x[fleets] = self.x0
        self.plant.u[fleets] = self.u0

    def problems(self) -> np.ndarray:
        return np.zeros(self.plant.x.shape[0], dtype=bool)

    def problem(self, f: int) -> str:
        return ""

    def warnings(self, f: int) -> dict[str, int]:
        return {}


# -- the recording --------------------------------------------------------------------------------
class _Recording:
    """B fleets' samples in one block ``(B, T, ...)``; fleet b has written ``n[b]`` rows."""

    def __init__(self, n_fleets: int, n: int, n_agents: int, n_channels: int, overdue: np.ndarray):
        self.times = np.zeros((n_fleets, n))
        self.states = np.zeros((n_fleets, n, n_agents, 12))
        self.inputs = np.zeros((n_fleets, n, n_agents, 4))
        self.actuators = np.zeros((n_fleets, n, n_agents, 4))
        self.delays = np.zeros((n_fleets, n, n_channels))
        self.lost = np.zeros((n_fleets, n, n_channels), dtype=bool)
        self.overdue = overdue[:, None]  # (B, 1) age beyond which a channel counts as losing packets
        self.n = np.zeros(n_fleets, dtype=np.intp)

    def add(self, idx: np.ndarray, t: float, s: np.ndarray, cmd=None, delivery=None) -> None:
        """Rows for the fleets ``idx``: as Recorder.add (a diverged tick: time and state only)."""
        r = self.n[idx]
        self.times[idx, r], self.states[idx, r] = t, s[idx]
        if cmd is not None:
            self.inputs[idx, r] = np.nan if cmd.u is None else cmd.u[idx]
            self.actuators[idx, r], self.delays[idx, r] = cmd.actuators[idx], delivery.delays[idx]
            self.lost[idx, r] = delivery.delays[idx] > self.overdue[idx]
        self.n[idx] += 1

    def arrays(self, b: int) -> dict:
        k = slice(0, int(self.n[b]))
        return {"times": self.times[b, k], "states": self.states[b, k], "inputs": self.inputs[b, k],
                "actuators": self.actuators[b, k], "extra": {"delays": self.delays[b, k], "lost": self.lost[b, k]}}


# -- the loop -------------------------------------------------------------------------------------
def _network(scenarios: Sequence[Scenario], topo, x0: np.ndarray) -> BatchNetwork:
    """Each fleet's network as ``loop.make_network`` builds it, with a fleet axis."""
    sc, nc = scenarios[0], scenarios[0].network
    return BatchNetwork(
        topo.receivers, topo.senders, topo.n_agents, [s.network.delay.build() for s in scenarios], 1.0 / sc.control_rate,
        x0, nc.initial_history, [np.random.default_rng(s.seed) for s in scenarios],
        [s.network.loss.build() for s in scenarios], semantics=nc.semantics,
        message_period=None if nc.message_rate is None else 1.0 / nc.message_rate, duration=sc.duration)


def _overdue(sc: Scenario, net: BatchNetwork) -> np.ndarray:
    """(B,) loop._overdue_age per fleet: its largest delay plus one message period and a tick's slack."""
    if net.semantics != "packet":
        return np.full(net.n_fleets, np.inf)
    return net.max_delay + net.message_period + 1.5 / sc.control_rate


class _BatchLoop:
    """B fleets' plant, network, controller and recording, stepped tick by tick together."""

    def __init__(self, scenarios: Sequence[Scenario], setups: Sequence[solo.Setup], plant: str | None, nthread: int,
                 record: bool = True):
        sc, setup = scenarios[0], setups[0]
        self.scenarios, self.setups, self.sc, self.setup = list(scenarios), list(setups), sc, setup
        b, topo = len(scenarios), setup.topology
        x0 = solo.initial_state(setup.positions, setup.euler, setup.leader)
        one = solo.make_plant(setup, plant)  # compiled once: every fleet has the same model
        if one.name == "mujoco":
            self.plant = _MujocoFleets(one, b, nthread)
        elif one.name == "reference":
            self.plant = _ReferenceFleets(one, np.repeat(x0[None], b, axis=0))
        else:
            raise ConfigError(f"plant = {one.name!r}: run_batch steps mujoco or reference; run it with mjquad.run")
        if setup.leader is not None:
            self.plant.set_leader(x0[0])
        self.net = _network(scenarios, topo, np.repeat(x0[None], b, axis=0))
        self.ctrl = solo.make_controller(setup, None, float(self.net.own_delay[0]))
        if type(self.ctrl) is not ThesisController:
            raise ConfigError(f"controller = {sc.controller!r}: run_batch flies the thesis controller "
                              "(vectorised over fleets); run this one with mjquad.run")
        self.n_ticks = int(round(sc.duration * sc.control_rate))
        n_rec = sample_count(sc.duration, sc.control_rate, sc.controls_per_record)
        # record=False: nothing kept (a learning environment's fleets tick past the duration, episode after episode)
        self.rec = _Recording(b, n_rec, topo.n_agents, topo.n_channels, _overdue(sc, self.net)) if record else None
        self.alive = np.ones(b, dtype=bool)
        self._none = np.zeros(0, dtype=np.intp)
        self.status = ["completed"] * b
        self.status_time: list[float | None] = [None] * b
        self.reason = [""] * b
        self.channels: list[dict | None] = [None] * b

    def _stop(self, fleets, status: str, t: float, reasons) -> None:
        for f, why in zip(fleets, reasons):
            self.status[f], self.status_time[f], self.reason[f] = status, t, why
            self.channels[f] = self.net.channel_report(f)  # its counters when it stopped, as alone
            self.alive[f] = False

    def _diverging(self, s: np.ndarray) -> tuple[np.ndarray, list[str]]:
        """Running fleets whose state or plant says stop (loop._divergence, plant.problem), with reasons."""
        problems = self.plant.problems()
        a = np.abs(s)
        with np.errstate(invalid="ignore"):
            if a.max() <= _BIG and a[..., 3:5].max() <= solo.MAX_TILT and not problems.any():
                return self._none, []  # the usual tick: every fleet finite and level enough
            flag = ~(a <= _BIG).all(axis=(1, 2)) | (a[..., 3:5].max(axis=(1, 2)) > solo.MAX_TILT)
        idx = np.nonzero((flag | problems) & self.alive)[0]
        reasons = [solo._divergence(s[f]) or self.plant.problem(f) for f in idx]
        keep = [i for i, why in enumerate(reasons) if why]  # the batched test is a superset of the solo one
        return idx[keep], [reasons[i] for i in keep]

    def _too_far(self, s: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """Fleets of ``idx`` whose consensus error exceeds MAX_CONSENSUS_ERROR (the solo test decides)."""
        with np.errstate(invalid="ignore", over="ignore"):
            near = idx[metrics.consensus_error(s[idx]) > 0.999 * solo.MAX_CONSENSUS_ERROR]
        return np.array([f for f in near if metrics.consensus_error(s[f]) > solo.MAX_CONSENSUS_ERROR], dtype=np.intp)

    def sense(self, k: int):
        """Tick k's sensing for every running fleet: the leader's prescribed motion, the states
        ``(B, N, 12)``, the divergence checks (a fleet that diverges is recorded and stopped),
        then each fleet's publish and delivery. Returns ``(t, states, delivery)``; delivery None
        when no fleet runs."""
        t = k / self.sc.control_rate
        if self.setup.leader is not None:
            self.plant.set_leader(self.setup.leader.state(t))
        s = self.plant.state()
        bad, reasons = self._diverging(s)
        if bad.size:
            if self.rec is not None:
                self.rec.add(bad, t, s)
            self._stop(bad, "diverged", t, reasons)
        if not self.alive.any():
            return t, s, None
        with np.errstate(all="ignore"):  # a stopped fleet's rows may hold inf/nan; they are not used
            self.net.publish(t, s)
            d = self.net.deliver(t)
        return t, s, d

    def apply(self, cmd) -> None:
        with np.errstate(all="ignore"):
            self.plant.apply(cmd.thrust, cmd.torques)

    def tick(self, k: int) -> None:
        """Control tick k for every running fleet: sense, publish, deliver, control, record."""
        sc = self.sc
        t, s, d = self.sense(k)
        if d is None:
            return
        with np.errstate(all="ignore"):
            cmd = self.ctrl(t, s, d, self.plant.body_rates())
        self.apply(cmd)
        if k % sc.controls_per_record == 0 or k == self.n_ticks:
            live = np.nonzero(self.alive)[0]
            self.rec.add(live, t, s, cmd, d)
            far = self._too_far(s, live)
            if far.size:
                self._stop(far, "diverged", t, [f"consensus error beyond {solo.MAX_CONSENSUS_ERROR:g} m"] * far.size)

    def restart(self, fleets: np.ndarray, k: int) -> None:
        """``fleets`` start over at tick k: their vehicles back at the initial state, their network
        as fresh from tick k on (:meth:`BatchNetwork.restart`), running again. Their delay and loss
        streams go on (not re-seeded). For learning environments, whose episodes end fleet by fleet."""
        fleets = np.asarray(fleets, dtype=np.intp)
        self.plant.restart(fleets)
        if self.setup.leader is not None:
            self.plant.set_leader(self.setup.leader.state(k / self.sc.control_rate))
        self.net.restart(fleets, k / self.sc.control_rate)
        self.alive[fleets] = True
        for f in fleets:
            self.status[f], self.status_time[f], self.reason[f] = "completed", None, ""

    def run(self, progress: bool) -> None:
        sc, b = self.sc, len(self.alive)
        k = 0
        with Progress(sc.duration, f"{b} x {sc.name} ({self.plant.name})", " s", force=progress) as bar:
            try:
                for k in range(self.n_ticks + 1):
                    self.tick(k)
                    if not self.alive.any():
                        break
                    if k % sc.controls_per_record == 0:
                        bar.update(k / sc.control_rate)
                    if k < self.n_ticks:
                        self.physics(k, self.alive)
                        if not self.alive.any():
                            break
            except KeyboardInterrupt:
                live = np.nonzero(self.alive)[0]
                self._stop(live, "interrupted", k / sc.control_rate, [""] * live.size)
        live = np.nonzero(self.alive)[0]
        for f in live:
            self.channels[f] = self.net.channel_report(f)

    def physics(self, k: int, running: np.ndarray) -> None:
        """The physics steps after tick k of the ``running`` fleets (a mask). A fleet whose mj_step
        raised stops as it would alone: status ``failed`` at tick k, its samples kept."""
        raised = self.plant.step(self.sc.steps_per_control, None if running.all() else np.nonzero(running)[0])
        if raised:
            self._stop(list(raised), "failed", k / self.sc.control_rate, [guard.reason(why) for why in raised.values()])

    def result(self, f: int, wall_time: float) -> Result:
        """Fleet f's Result: what loop._Loop.result gives for it alone (but the wall time: the batch's / B)."""
        sc, setup = self.scenarios[f], self.setups[f]
        topo = setup.topology
        return Result(
            **self.rec.arrays(f), status=self.status[f], status_time=self.status_time[f], reason=self.reason[f],
            plant=self.plant.name, cutoff=sc.cutoff, channels=self.channels[f], storage=None,
            meta={
                "scenario": sc.name, "topology": topo.name, "gains": setup.gains.as_dict(),
                "controller": solo._label(sc.controller), "vehicle": solo.vehicle_spec(sc).name,
                "delay": sc.network.delay.tau, "delay_model": sc.network.delay.model, "semantics": sc.network.semantics,
                "loss_model": sc.network.loss.model, "leader_motion": sc.leader.motion, "seed": sc.seed,
                "wall_time": wall_time, "batch": {"size": len(self.alive), "index": int(f)},
                "mujoco_warnings": self.plant.warnings(f), "mujoco_warning_text": [],
                "versions": {"mjquad": mjquad.__version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
                             "python": platform.python_version()},
            },
        )


def run_grouped(scenarios: Sequence[Scenario], *, batch_size: int = 64, **kw) -> list[Result]:
    """Results of any list of scenarios, in its order: :func:`groups` of compatible ones, each run in
    batches of at most ``batch_size`` by :func:`run_batch` (``kw``: its options)."""
    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
        raise ConfigError(f"batch_size = {batch_size!r}: expected an integer >= 1")
    scenarios = list(scenarios)
    out: list[Result | None] = [None] * len(scenarios)
    for group in groups(scenarios):
        for start in range(0, len(group), batch_size):
            idx = group[start:start + batch_size]
            for i, r in zip(idx, run_batch([scenarios[i] for i in idx], **kw)):
                out[i] = r
    return out


def _check_memory(scenarios: Sequence[Scenario], plant: str | None, max_memory) -> None:
    """The pre-flight check of one run, then the batch's memory against the same limit: one model,
    B recordings and B histories (the pre-flight estimate's figures)."""
    from mjquad.sim import preflight

    est = preflight.check(scenarios[0], plant=plant, max_memory=max_memory)
    limit, source = preflight.memory_limit(max_memory)
    b = len(scenarios)
    need = est.model_bytes + b * (est.record_rows * est.row_bytes + est.history_bytes)
    if need > limit:
        raise ConfigError(f"run_batch: {b} fleets need about {preflight.size_text(need)}, over the "
                          f"{preflight.size_text(limit)} limit ({source}); run fewer scenarios per batch")


def run_batch(scenarios: Sequence[Scenario], *, plant: str | None = None, nthread: int | None = None,
              progress: bool = False, max_memory=None) -> list[Result]:
    """Simulate ``scenarios`` together; fleet b's Result equals ``mjquad.run(scenarios[b])``'s
    (states, inputs, channels, status and metrics bit for bit; ``meta`` adds ``batch`` and its
    ``wall_time`` is the batch's divided by B).

    ``nthread``: physics threads (default: every CPU, at most B). Refuses (one-line ConfigError)
    scenarios that differ outside :data:`FREE_KEYS`, a controller other than the thesis law, a
    plant other than mujoco/reference, and a batch whose recordings exceed ``max_memory``.
    """
    wall0 = time.perf_counter()
    scenarios = list(scenarios)
    if nthread is not None and (isinstance(nthread, bool) or not isinstance(nthread, (int, np.integer)) or nthread < 1):
        raise ConfigError(f"nthread = {nthread!r}: expected an integer >= 1")
    check_compatible(scenarios)
    _check_memory(scenarios, plant, max_memory)
    setups = [solo.resolve(sc) for sc in scenarios]
    check_compatible(scenarios, setups)
    threads = min(len(scenarios), os.cpu_count() or 1) if nthread is None else int(nthread)
    loop = _BatchLoop(scenarios, setups, plant, threads)
    loop.run(progress)
    wall = (time.perf_counter() - wall0) / len(scenarios)
    return [loop.result(f, wall) for f in range(len(scenarios))]
