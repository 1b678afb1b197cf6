"""The closed loop: physics, the delayed-message layer and the consensus controller.

Every control tick (``t = k / control_rate``): read each vehicle's state, publish it to the
network, let the network deliver the delayed states, ask the controller (a
:class:`~mjquad.control.protocol.Controller`, by name from ``CONTROLLERS``) for each vehicle's
thrust and body torques, hand them to the plant (a :class:`~mjquad.vehicles.plant.Plant`, by name
from ``PLANTS``) and step the physics until the next tick with those commands held. A recorder
samples at ``record_rate``. A run that diverges (non-finite state, roll or pitch beyond 85 deg,
consensus error beyond 1e3 m, or a MuJoCo warning after which the physics is not what was asked
for: :mod:`mjquad.vehicles.mjwarnings`) stops with status ``diverged`` and its time; a stage that
produces a non-finite value (the controller, the sensors, the aerodynamics, the safety filter) or
MuJoCo raising in ``mj_step`` stops it with status ``failed``, the reason naming the stage, the
agent and the time; Ctrl-C stops it with status ``interrupted``. Whatever the end, a valid
:class:`Result` returns, with MuJoCo's warnings counted in its meta (``mujoco_warnings``).
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import os
import platform
import shutil
import sys
import time
import weakref
from pathlib import Path

import mujoco
import numpy as np

import mjquad
from mjquad.control.protocol import Controller, ControllerContext, ControllerFactory
from mjquad.control.registry import CONTROLLERS
from mjquad.core import metrics
from mjquad.core.errors import ConfigError
from mjquad.core.progress import Progress
from mjquad.core.result import PARTIAL, Result
from mjquad.network import faults as faults_mod
from mjquad.network import topology
from mjquad.network.layer import Network
from mjquad.control.gains import Gains
from mjquad.control.thesis import LawArrays
from mjquad.scenario.config import Scenario, build_gains, build_topology, to_toml
from mjquad.sim import guard
from mjquad.sim.recorder import (Recorder, StreamRecorder, observer_extras, rotor_extras, sample_count,
                                 stream_directory, wind_extras)
from mjquad.vehicles import mjwarnings
from mjquad.vehicles.plant import Plant, PlantContext
from mjquad.vehicles.registry import PLANTS, VEHICLES
from mjquad.vehicles.spec import VehicleSpec

MAX_TILT = math.radians(85.0)  # roll or pitch beyond this: the decoupling (5.2)-(5.4) has failed
MAX_CONSENSUS_ERROR = 1e3  # m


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


def vehicle_spec(sc: Scenario) -> VehicleSpec:
    """The scenario's vehicle (``fleet.vehicle``, default the Hummingbird)."""
    return VEHICLES.get(sc.fleet.vehicle)


def plant_context(setup: Setup) -> PlantContext:
    """What a plant factory is built from, resolved from the scenario (the vehicles at their initial poses)."""
    sc = setup.scenario
    fc = sc.fleet
    return PlantContext(
        vehicle=vehicle_spec(sc),
        positions=setup.positions,
        euler=setup.euler,
        state0=initial_state(setup.positions, setup.euler, setup.leader),
        gravity=sc.gravity,
        timestep=sc.physics_dt,
        actuator_limits=fc.actuator_limits,
        vehicle_contacts=fc.vehicle_contacts,
        actuation=fc.actuation, motor_tau=fc.motor_tau, motor_tau_down=fc.motor_tau_down,
        allocation=fc.allocation, rotor_max_thrust=fc.rotor_max_thrust,
        integrator=sc.integrator,
        transmission=fc.transmission_for(len(setup.positions)),
    )


def make_plant(setup: Setup, plant: str | None = None) -> Plant:
    """The plant called ``plant`` (default ``scenario.plant``) from ``PLANTS``, at the initial poses."""
    sc = setup.scenario
    name = plant or sc.plant
    factory = PLANTS.get(name)
    if name == "reference" and sc.fleet.actuation != "wrench":
        raise ConfigError(f"fleet.actuation = {sc.fleet.actuation!r}: the reference plant is the thesis model (3.24), "
                          "driven by the wrench; rotors need plant = 'mujoco'")
    return factory(plant_context(setup))


def controller_context(setup: Setup, own_delay: float | None = None, options=None) -> ControllerContext:
    """What a controller factory is built from, resolved from the scenario; ``options``: the
    controller's (the scenario's ``[controller]`` keys, for the scenario's own controller)."""
    sc = setup.scenario
    vehicle = vehicle_spec(sc)
    return ControllerContext(
        topology=setup.topology, gains=setup.gains, gravity=sc.gravity, mass=vehicle.mass, inertia=vehicle.inertia,
        control_rate=sc.control_rate,
        own_delay=float(sc.network.delay.build().nominal) if own_delay is None else own_delay,
        torque_map=sc.fleet.torque_map, derivative_source=sc.fleet.derivative_source, leader=setup.leader,
        formation=sc.formation.build(setup.topology.n_agents), options=options, station=setup.positions[0].copy(),
    )


def make_controller(setup: Setup, controller=None, own_delay: float | None = None, safety=None) -> Controller:
    """The run's controller: ``controller`` if it is one, built by it if it is a factory (or the
    name of one in ``CONTROLLERS``), else the scenario's ``controller`` (default ``"thesis"``).

    A factory is a class or a callable of one argument (the context); anything else is taken as a
    ready :class:`Controller`. ``safety`` (a :class:`mjquad.control.safety.SafetySettings`, see
    :func:`safety_settings`) wraps it in the collision-avoidance filter.
    """
    sc = setup.scenario
    given = sc.controller if controller is None else controller
    if controller is None:
        controller = sc.controller
    if isinstance(controller, str):
        controller = CONTROLLERS.get(controller)
    if not callable(controller):
        raise ConfigError(f"controller = {controller!r}: expected a registered name ({', '.join(CONTROLLERS)}), "
                          "a factory (context) -> controller, or a controller")
    options = _options_for(sc, given, controller)
    if _is_factory(controller):
        controller = controller(controller_context(setup, own_delay, options))
    if safety is not None:  # the CBF filter between the law and the vehicles (control/safety.py)
        from mjquad.control.safety import SafetyFilter

        controller = SafetyFilter(controller, dataclasses.replace(controller_context(setup, own_delay, options),
                                                                  safety=safety))
    if sc.flight_stack.enabled:  # the law as an outer loop over each vehicle's onboard stack
        controller = _stacked(sc, controller, setup.topology.n_agents)
    return controller


def _stacked(sc: Scenario, outer, n: int):
    """``outer`` sending setpoints to the scenario's flight stack (:mod:`mjquad.control.flight`),
    its gains the vehicle's published ones with the scenario's overrides."""
    from mjquad.control import flight

    fs = sc.flight_stack
    given = {k: tuple(v) for k, v in (("position", fs.position_gain), ("velocity", fs.velocity_gain),
                                      ("integral", fs.integral_gain)) if v is not None}
    stack = flight.make_stack(fs.kind, vehicle_spec(sc), sc.gravity, 1.0 / fs.rate, (n,), fs.velocity_feedforward,
                              **given)
    return flight.StackController(outer, stack, sc.control_rate, fs.rate, fs.outer_rate, fs.setpoints == "reference")


def _options_for(sc: Scenario, given, factory):
    """The scenario's controller options for ``factory`` (the scenario's own controller, or another
    that takes the same options class), else None; options it cannot take are refused, never dropped."""
    from mjquad.scenario.schema import controller_options_class

    cls = controller_options_class(sc.controller)
    takes = cls is not None and _is_factory(factory) and getattr(factory, "Options", None) is cls
    if sc.controller_options and not takes:
        keys = ", ".join(k for k, _ in sc.controller_options)
        raise ConfigError(f"controller = {_label(given)!r}: the scenario's [controller] options ({keys}) are the "
                          f"{sc.controller} controller's, which this controller does not take")
    return sc.controller_settings() if takes else None


def _label(controller) -> str:
    """A controller's name for the result: its registry name, else its (class's) qualified name."""
    if isinstance(controller, str):
        return controller
    return getattr(controller, "__qualname__", type(controller).__qualname__)


def _is_factory(obj) -> bool:
    if isinstance(obj, type):
        return True
    try:
        params = inspect.signature(obj).parameters.values()
    except (TypeError, ValueError):
        return False
    required = [p for p in params if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return len(required) == 1


def make_network(sc: Scenario, topo: topology.Topology, x0: np.ndarray) -> Network:
    """The scenario's delayed-message layer, seeded from the scenario's one RNG."""
    nc = sc.network
    return Network(
        topo.receivers, topo.senders, topo.n_agents, nc.delay.build(), 1.0 / sc.control_rate, x0,
        nc.initial_history, np.random.default_rng(sc.seed), loss=nc.loss.build(), semantics=nc.semantics,
        message_period=None if nc.message_rate is None else 1.0 / nc.message_rate, duration=sc.duration,
        **({"capacity": nc.capacity, "channel_rate": nc.channel_rate} if getattr(nc, "capacity", None) else {}),
    )


def make_gate(sc: Scenario, topo: topology.Topology) -> faults_mod.Gate | None:
    """The run's channel gate (faults, radio range, switching graphs), or None when it has none:
    then nothing is masked and a run is bit for bit what it was without this layer."""
    schedule = sc.fault_schedule(topo) if sc.faults else None
    radio = getattr(sc.network, "radio", None)
    radio = radio.build() if radio is not None else None
    switching = getattr(sc.network, "switching", None)
    switching = switching.build(topo, sc.duration, sc.seed) if switching is not None else None
    if schedule is None and radio is None and switching is None:
        return None
    # Own streams, keyed by purpose: the existing streams (delays, losses) keep their bits.
    rng = np.random.default_rng([sc.seed, faults_mod.RADIO_STREAM])
    return faults_mod.Gate(topo.receivers, topo.senders, topo.n_agents, schedule, radio, switching, rng)


def _overdue_age(sc: Scenario, net: Network) -> float:
    """Age [s] beyond which a channel's newest message is overdue, i.e. packets are being lost:
    the largest delay plus one message period (and a tick of slack)."""
    if net.semantics != "packet":
        return np.inf
    return net.delay.max_delay + net.message_period + 1.5 / sc.control_rate


def safety_distance(sc: Scenario) -> float:
    """The safety distance D [m]: ``safety.distance``, else twice the vehicle's rotor-tip radius."""
    return float(sc.safety.distance) if sc.safety.distance is not None else 2.0 * vehicle_spec(sc).radius


def safety_settings(sc: Scenario, topo: topology.Topology, x0: np.ndarray):
    """The filter's settings for ``sc.safety`` (None when ``mode = "off"``). ``graph = "all"``: a
    beacon network of its own (a message every 1 / ``update_rate`` s), every follower hearing every
    agent through the scenario's delay model, seeded from its own child stream of the scenario
    seed (the consensus network's draws are untouched)."""
    cfg = sc.safety
    if cfg.mode == "off":
        return None
    from mjquad.control.safety import SafetySettings, all_pairs

    rec = snd = beacons = None
    if cfg.graph == "all":
        rec, snd = all_pairs(topo.n_agents)
        nc = sc.network
        rng = np.random.default_rng(np.random.SeedSequence(sc.seed, spawn_key=(0x5AFE,)))
        beacons = Network(rec, snd, topo.n_agents, nc.delay.build(), 1.0 / cfg.update_rate, x0, nc.initial_history,
                          rng, loss=nc.loss.build(), semantics=nc.semantics,
                          message_period=None if nc.message_rate is None else 1.0 / nc.message_rate,
                          duration=sc.duration)
    return SafetySettings(cfg.mode, safety_distance(sc), cfg.v_max, cfg.a_max, cfg.rate, cfg.accel_limit,
                          cfg.damping, cfg.update_rate, rec, snd, beacons)


def _monitored(sc: Scenario) -> bool:
    """Contacts and separation are watched at the control rate when the scenario asks about them."""
    return sc.fleet.vehicle_contacts or sc.safety.mode != "off" or sc.formation.active


class _Realism:
    """The realistic effects of one run (each None when its table is off): mismatch edits the
    compiled plant once; per tick the sensors turn the true state into the measured one, and the
    wind and aerodynamics give an external wrench held over the tick's physics steps."""

    def __init__(self, sc: Scenario, plant, n: int):
        from mjquad.vehicles import aero, mismatch, sensors, wind

        self.sensors = self.wind = self.aero = self.mismatch = None  # mismatch: what was compiled
        needs_model = sc.mismatch.enabled or sc.aero.enabled
        if needs_model and not hasattr(plant, "apply_external"):
            raise ConfigError(f"plant = {plant.name!r}: [aero] and [mismatch] need the MuJoCo plant (plant = 'mujoco')")
        if sc.mismatch.enabled:
            model, data, what = plant.model, plant.data, mujoco.mjtState.mjSTATE_INTEGRATION
            state = np.empty(mujoco.mj_stateSize(model, what))
            mujoco.mj_getState(model, data, state, what)
            self.mismatch = mismatch.apply(model, plant.fleet.body_id, sc.mismatch, sc.seed, data)  # data: scratch
            mujoco.mj_setState(model, data, state, what)
            mujoco.mj_forward(model, data)
        if sc.sensing.enabled:
            self.sensors = sensors.Sensors(sc.sensing, n, sc.control_rate, sc.seed)
        self.observer = None
        if sc.observer.enabled:  # position only: the law and the network get the observer's estimates
            from mjquad.control.observer import PositionObserver
            from mjquad.design.observer import design_observer

            gain = design_observer(sc.observer.decay, sc.observer.bandwidth)
            start = plant.state()[:, 0:3] + np.asarray(sc.observer.initial_error, dtype=float)
            self.observer = PositionObserver(gain.l1, gain.l2, 1.0 / sc.control_rate, vehicle_spec(sc).mass,
                                             sc.gravity, start)
        if sc.wind.enabled:  # gusts drawn at wind.UPDATE_RATE (or each tick, if slower) and held
            self._wind_hold = max(1, int(round(sc.control_rate / wind.UPDATE_RATE)))
            self.wind = wind.Wind(sc.wind, n, self._wind_hold / sc.control_rate, sc.seed)
        if sc.aero.enabled:
            spec = vehicle_spec(sc)
            params = aero.params_for(spec.name, sc.aero, spec.rotors.positions)
            self.aero = aero.Aerodynamics(sc.aero, params, n, spec.mass, sc.gravity)
            self._hold = max(1, int(round(aero.HOLD * sc.control_rate)))  # ticks between position factors

    def wind_rows(self, ka: int, kb: int, out: np.ndarray) -> None:
        """The wind at ticks ka..kb into ``out[:kb - ka + 1]`` (called for ticks in order): the
        gusts stepped at each tick > 0 that is a multiple of the hold, held in between."""
        hold, w = self._wind_hold, self.wind
        first = max(hold, -(-ka // hold) * hold)  # the first tick from ka at which the gusts step
        held = np.empty((len(range(first, kb + 1, hold)) + 1,) + w.current().shape)
        held[0] = w.current()
        w.advance(held[1:])
        out[:kb - ka + 1] = held[np.maximum((np.arange(ka, kb + 1) - first) // hold + 1, 0)]

    def aero_stage(self):
        """``(Aerodynamics, ticks between its position factors)`` for a compiled tick, or None."""
        return None if self.aero is None else (self.aero, self._hold)

_said: set[str] = set()  # what the compiled tick's absence was already reported for


def _unavailable(what: str, exc: BaseException, instead: str) -> None:
    """One line on stderr, once a process: the compiled tick (or part of it) cannot be used."""
    line = f"mjquad: {what} ({type(exc).__name__}: {' '.join(str(exc).split())[:200]}); {instead}"
    if line not in _said:
        _said.add(line)
        print(line, file=sys.stderr)


def _kernel():
    """mjquad.sim.kernel; without numba its code runs as plain Python (said once on stderr)."""
    from mjquad.sim import kernel

    if kernel.NUMBA_MISSING is not None:
        _unavailable("numba cannot be imported, so the tick is not compiled", kernel.NUMBA_MISSING,
                     "it runs as plain Python (tens of times slower)")
    return kernel


def _compiled(kernel, loop):
    """The run's tick (:class:`mjquad.sim.kernel.FusedTick`); numba's failure to compile it is a
    one-line ConfigError."""
    try:
        sc = loop.sc
        timing = kernel.Timing(sc.control_rate, sc.steps_per_control, sc.physics_dt, sc.controls_per_record,
                               loop.n_ticks, MAX_TILT, MAX_CONSENSUS_ERROR)
        monitors = None if loop.separation is None else (loop.separation, loop.contacts)
        real = (loop.gate, loop.real.sensors, loop.real.wind_rows if loop.real.wind is not None else None,
                loop.real.aero_stage(), loop.real.observer)
        python = kernel.python_stage(loop.ctrl, loop.net, loop.gate)
        if python is None:  # the kernel's own law
            law, safety, stack = kernel.law_of(loop.ctrl)
            fused = kernel.FusedTick(loop.plant, loop.net, law.arrays(), timing, loop.record, loop.setup.leader,
                                     law.feedforward, monitors, *real, law.formation, safety, stack, law.terms)
        else:  # called from Python between the compiled halves of each tick
            v = vehicle_spec(sc)
            fused = kernel.FusedTick(loop.plant, loop.net, LawArrays.inert(loop.setup.topology, sc.gravity, v.mass, v.inertia),
                                     timing, loop.record, loop.setup.leader, None, monitors, *real, python=python,
                                     label=loop.controller_name)
        if kernel.COMPILED and not fused.chunks and python is None and not fused.stepped:
            _unavailable("MuJoCo's errors cannot be caught in compiled code here", RuntimeError(guard.unavailable()),
                         "the compiled tick steps through the bindings instead")
        return fused
    except kernel.COMPILE_ERRORS as exc:  # a numba typing or lowering error: one line, never a crash
        raise ConfigError(f"numba could not compile the tick ({type(exc).__name__}: {' '.join(str(exc).split())[:200]}); "
                          f"--no-compile (MJQUAD_NO_COMPILE=1) runs it as plain Python") from None


class _Loop:
    """One run's plant, network, controller and recorder, stepped tick by tick."""

    def __init__(self, setup: Setup, plant: str | None, controller=None, stream=False, keep: int | None = None,
                 stage=None):
        """``keep``: ``stream`` is a killed run's folder, resumed from its checkpoint's ``keep`` rows;
        ``stage(controller)``: the controller stage flown, made from the one built (a learning
        environment's agents' actions over it)."""
        sc, topo = setup.scenario, setup.topology
        self.setup, self.sc = setup, sc
        self.plant = make_plant(setup, plant)
        x0 = initial_state(setup.positions, setup.euler, setup.leader)
        if setup.leader is not None:
            self.plant.set_agent_state(0, x0[0])
        self.net = make_network(sc, topo, x0)
        self.ctrl = make_controller(setup, controller, self.net.own_delay, safety_settings(sc, topo, x0))
        if stage is not None:
            self.ctrl = stage(self.ctrl)
        self.contacts = self.separation = None
        if _monitored(sc):
            self._monitors()
        self.gate = make_gate(sc, topo)
        if any(f.rotor is not None for f in sc.faults) and not getattr(self.plant, "rotors", False):
            raise ConfigError(f"faults: one rotor's failure needs rotors (fleet.actuation = 'rotors' on plant 'mujoco'); "
                              f"plant {self.plant.name!r} with actuation {sc.fleet.actuation!r} has none")
        self.controller_name = _label(sc.controller if controller is None else controller)
        self.warning_text: list[str] = []  # MuJoCo's warning messages (mjwarnings.captured)
        self.n_ticks = int(round(sc.duration * sc.control_rate))
        self.real = _Realism(sc, self.plant, topo.n_agents)  # sensing, wind, aero, mismatch
        # the tick (mjquad.sim.kernel), built before the recorder, so a streamed run's files appear
        # once the ticks are about to start
        self.fused = _compiled(_kernel(), self)
        self.per_tick = False  # True: ticked from Python, never in chunks (a watched run)
        overdue = _overdue_age(sc, self.net)
        self.rotors = bool(getattr(self.plant, "rotors", False))  # rotor mode: rotor thrusts are recorded
        extras = rotor_extras(topo.n_agents) if self.rotors else None
        if self.real.wind is not None:  # the wind at each vehicle is recorded
            extras = {**(extras or {}), **wind_extras(topo.n_agents)}
        if self.real.observer is not None:  # estimate minus truth is recorded
            extras = {**(extras or {}), **observer_extras(topo.n_agents)}
        if stream is False or stream is None:
            n_rec = sample_count(sc.duration, sc.control_rate, sc.controls_per_record)  # record ticks and the final one
            self.rec = Recorder(n_rec, topo.n_agents, topo.n_channels, overdue, extras)
        elif keep is not None:
            self.rec = StreamRecorder(topo.n_agents, topo.n_channels, overdue, Path(stream), extras=extras, keep=keep)
        else:
            self.rec = StreamRecorder(topo.n_agents, topo.n_channels, overdue, stream_directory(stream), extras=extras)

    def _monitors(self) -> None:
        """Collision events from MuJoCo's contacts and the separation at the control rate."""
        from mjquad.vehicles import contacts

        period = 1.0 / self.sc.control_rate
        self.separation = contacts.SeparationMonitor(self.setup.topology.n_agents, safety_distance(self.sc), period)
        fleet = getattr(self.plant, "fleet", None)
        if fleet is not None and hasattr(self.plant, "data"):
            self.contacts = contacts.ContactMonitor(fleet.model, self.plant.data,
                                                    contacts.agent_of_body(fleet.model, fleet.body_id),
                                                    self.plant.data.qvel.reshape(-1, 6), period)

    def tick(self, k: int):
        """Control tick k from Python (sense, publish, deliver, control, record), its physics not
        stepped: None, or the run's (status, status time [s], reason) where it stops there."""
        return self.fused.tick(k)

    def record(self, k: int, t: float, s: np.ndarray, cmd, d, reason: str) -> str:
        """Record tick k when it is due (and a divergence); a consensus-error reason or ``reason``."""
        if k % self.sc.controls_per_record == 0 or reason or k == self.n_ticks:
            extra = self._rotor_record() if self.rotors and cmd is not None else None
            if self.real.wind is not None:
                extra = {**(extra or {}), "wind": self.real.wind.current()}
            if self.real.observer is not None:
                truth = np.concatenate([s[:, 0:3], s[:, 6:9]], axis=1)
                extra = {**(extra or {}), "observer_error": self.real.observer.shown - truth}
            self.rec.add(t, s, cmd, d, extra)
            if not reason and metrics.consensus_error(s) > MAX_CONSENSUS_ERROR:
                reason = f"consensus error beyond {MAX_CONSENSUS_ERROR:g} m"
        return reason

    def _rotor_record(self) -> dict:
        pl = self.plant
        return {"rotor_commands": pl.rotor_commands(), "rotor_thrusts": pl.rotor_thrusts(), "saturated": pl.saturated()}

    def run(self, progress: bool, start: int = 0, after=None) -> tuple[str, float | None, str]:
        """(status, status time [s], reason). ``start``: the first tick (a resumed run: tick
        ``start - 1`` was recorded, its physics not yet stepped). ``after(k)``: called once tick k
        is recorded and before its physics steps (checkpoints)."""
        sc = self.sc
        with Progress(sc.duration, f"{sc.name} ({self.plant.name})", " s", force=progress) as bar:
            return self.fused.run_chunks(bar, self.rec, start, after, self.per_tick)

    def _warnings_meta(self) -> dict:
        """MuJoCo's warnings of the run: ``{name: count}`` and the text of the first of each kind."""
        counts = self.plant.warnings() if hasattr(self.plant, "warnings") else {}
        return {"mujoco_warnings": counts, "mujoco_warning_text": list(self.warning_text)}

    def _safety_meta(self) -> dict:
        """Formation, contacts, separation and filter figures for the result's meta (empty when unused)."""
        sc, out = self.sc, {}
        formation = sc.formation.build(self.setup.topology.n_agents)
        if formation is not None:
            out["formation"] = formation.meta()
        if self.separation is not None:
            out.update(self.separation.summary())
        if self.contacts is not None:
            out.update(self.contacts.summary())
        if self.real.observer is not None:
            from mjquad.design.observer import design_observer

            out["observer"] = design_observer(sc.observer.decay, sc.observer.bandwidth).as_dict()
        if sc.safety.mode != "off":
            f = self.ctrl
            out["safety"] = {"mode": sc.safety.mode, "distance": safety_distance(sc), "v_max": sc.safety.v_max,
                             "a_max": sc.safety.a_max, "rate": sc.safety.rate, "graph": sc.safety.graph,
                             "filtered_ticks": getattr(f, "ticks", None), "corrected_ticks": getattr(f, "active", None),
                             "speed_bound_exceeded_updates": getattr(f, "violations", None),
                             "update_rate": sc.safety.update_rate}
        return out

    def result(self, status: str, status_time, reason: str, wall_time: float) -> Result:
        result = self._result(status, status_time, reason, wall_time)
        if getattr(self.rec, "temporary", False):  # stream=True: the temporary folder goes with the Result
            weakref.finalize(result, shutil.rmtree, self.rec.dir, ignore_errors=True)
        return result

    def _result(self, status: str, status_time, reason: str, wall_time: float) -> Result:
        result = self._plain_result(status, status_time, reason, wall_time)
        if self.gate is not None:
            result.meta.update(faults_mod.summary(self.gate, result.times, result.states, self.sc.cutoff))
        return result

    def _plain_result(self, status: str, status_time, reason: str, wall_time: float) -> Result:
        sc, topo = self.sc, self.setup.topology
        meta = self._safety_meta()
        first = meta.get("first_collision_time")
        if status == "completed" and first is not None:  # a collision fails the run (contacts.py)
            ev = self.contacts.first_collision
            a, b = ev["bodies"]
            status, status_time = "collided", first
            reason = f"agent {a} hit {'the floor' if b == 'floor' else f'agent {b}'} at {ev['relative_speed']:.3g} m/s"
        return Result(
            **self.rec.arrays(), status=status, status_time=status_time, reason=reason, plant=self.plant.name,
            cutoff=sc.cutoff, channels=self.net.channel_report(), storage=self.rec.storage,
            meta={
                "scenario": sc.name, "topology": topo.name, "gains": self.setup.gains.as_dict(),
                "controller": self.controller_name, "vehicle": vehicle_spec(sc).name,
                **({"actuation": sc.fleet.actuation, "motor_tau": sc.fleet.motor_tau} if self.rotors else {}),
                "delay": sc.network.delay.tau, "delay_model": sc.network.delay.model, "semantics": sc.network.semantics,
                "loss_model": sc.network.loss.model, "leader_motion": sc.leader.motion, "seed": sc.seed,
                "wall_time": wall_time, **meta, **self._warnings_meta(),
                "versions": {"mjquad": mjquad.__version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
                             "python": platform.python_version()},
            },
        )


def run(scenario: Scenario, *, plant: str | None = None, gains: Gains | None = None,
        controller: str | Controller | ControllerFactory | None = None, progress: bool = False,
        stream=False, max_memory=None, checkpoint: float | None = None,
        resume=None, info: dict | None = None, watch=None) -> Result:
    """Simulate ``scenario`` and return its :class:`Result` (never raises for a divergent run).

    ``plant`` and ``controller`` override the scenario's: a registered name, or for ``controller``
    a factory ``(ControllerContext) -> Controller`` or a ready controller (see :func:`make_controller`).

    ``stream`` writes the samples to disk chunk by chunk as the run goes (memory stays flat for
    any duration; see :mod:`mjquad.sim.recorder`) and returns a Result whose arrays are
    memory-mapped: ``True`` streams into a fresh temporary directory (removed with the Result;
    ``result.save(dir)`` keeps a copy), an output directory streams
    into a hidden temporary sibling of it, which ``result.save(that directory)`` renames into place.
    A run that raises removes what it streamed.

    Before anything is built, :func:`mjquad.sim.preflight.check` refuses (one-line ConfigError) a
    run that needs more memory than ``max_memory`` (a size such as ``"8G"``, or bytes; default
    ``$MJQUAD_MAX_MEMORY``, else half the available memory), more disk than is free for what it
    streams, or a MuJoCo fleet too large to compose.

    ``checkpoint``: with ``stream`` an output directory, the loop's whole state is written into
    the streaming folder every ``checkpoint`` seconds of wall time (:mod:`mjquad.sim.checkpoint`).
    ``resume``: a killed run's streaming folder (``stream`` then ignored): the run is built again,
    its state read back from the folder's checkpoint (none: it starts over there) and stepped on,
    so that its result equals the uninterrupted run's, bit for bit on the same machine.
    ``info``: more keys for the streaming folder's ``partial.json``.

    ``watch(view)``: called at each record tick once it is recorded, before its physics steps,
    with a :class:`Watched` view (a live viewer: ``mjquad view``); the run then ticks from Python
    (never in chunks: a call per record tick) in memory. A KeyboardInterrupt from it stops the run
    (status ``interrupted``, the samples so far kept).
    """
    wall0 = time.perf_counter()
    if watch is not None:
        if stream is not False or checkpoint or resume is not None:
            raise ConfigError("watch: a watched run is kept in memory (no stream, checkpoint or resume)")
    if stream is not False and stream is not None and stream is not True and not isinstance(stream, (str, os.PathLike)):
        stream_directory(stream)  # the one-line ConfigError, before anything is built
    from mjquad.sim import preflight

    from mjquad.sim import checkpoint as ckpt

    if checkpoint is not None and not (isinstance(checkpoint, (int, float)) and 0.0 <= checkpoint < math.inf):
        raise ConfigError(f"checkpoint = {checkpoint!r}: expected seconds of wall time >= 0 (0 or None: none)")
    if checkpoint and resume is None and not isinstance(stream, (str, os.PathLike)):
        raise ConfigError(f"checkpoint = {checkpoint!r}: needs stream = the output directory (the checkpoint "
                          "lives in the folder the run streams into)")
    ck, out = None, stream
    if resume is not None:
        ck = ckpt.read(resume)  # None: killed before its first checkpoint, so it starts over there
        out = json.loads((Path(resume) / PARTIAL).read_text()).get("out", resume)
    preflight.check(scenario, plant=plant, stream=stream if resume is None else resume, max_memory=max_memory)
    loop = _Loop(resolve(scenario, gains), plant, controller, stream if resume is None else resume,
                 keep=None if resume is None else (ck["rows"] if ck else 0))
    try:
        if isinstance(out, (str, os.PathLike)):  # a kill leaves a folder that says what it holds
            loop.rec.write_partial({**_partial_info(loop, out), **(info or {})},
                                   {"scenario.toml": to_toml(scenario, loop.setup.gains)})
        # numpy's floating-point warnings are not printed: a non-finite value they would announce
        # stops the run with the stage that made it (StageFailure)
        with mjwarnings.captured() as loop.warning_text, np.errstate(all="ignore"):
            if ck is not None:
                ckpt.restore(loop, ck["state"])  # MuJoCo's warning text too, into the list just bound
            after = None
            if checkpoint and isinstance(out, (str, os.PathLike)):
                after = ckpt.Checkpointer(loop, loop.rec.dir, checkpoint)
            if watch is not None:
                after, loop.per_tick = _watcher(loop, watch), True
            status, status_time, reason = loop.run(progress, 0 if ck is None else ck["tick"] + 1, after)
        return loop.result(status, status_time, reason, time.perf_counter() - wall0)
    except BaseException:
        if resume is None:
            loop.rec.discard()
        else:  # a killed run's folder is the user's: kept as it was at its checkpoint
            loop.rec.close()
        raise


@dataclasses.dataclass(frozen=True)
class Watched:
    """A running loop as a watcher sees it at a record tick: the MuJoCo ``model`` and ``data``
    being stepped, the samples so far (``times[:n]`` [s], ``states[:n]``, thesis order), the
    channels' ``receivers`` and ``senders``, the vehicle's rotor-tip ``radius`` [m], ``t`` [s] and
    the contact ``events`` so far (the contact monitor's, each with its ``time`` and ``position``)."""

    model: object
    data: object
    times: np.ndarray
    states: np.ndarray
    n: int
    receivers: np.ndarray
    senders: np.ndarray
    radius: float
    t: float
    events: list


def _watcher(loop: _Loop, watch):
    plant = loop.plant
    if getattr(plant, "data", None) is None:
        raise ConfigError(f"plant = {plant.name!r}: has no MuJoCo model to watch; expected plant = 'mujoco'")
    topo, rate = loop.setup.topology, loop.sc.control_rate
    radius = float(plant.fleet.spec.vehicle.radius)

    def after(k: int) -> None:
        rec = loop.rec
        events = loop.contacts.events if loop.contacts is not None else []
        watch(Watched(plant.model, plant.data, rec.times, rec.states, rec.n, topo.receivers, topo.senders, radius, k / rate,
                      events))
    return after


def _partial_info(loop: _Loop, out) -> dict:
    """A streaming run's record of itself (``partial.json``): which run, whose process, where to."""
    import datetime
    import socket

    sc = loop.sc
    return {"schema": "mjquad.partial/1", "scenario": sc.name, "out": str(Path(out).resolve()), "pid": os.getpid(),
            "host": socket.gethostname(), "duration": sc.duration, "record_rate": sc.record_rate, "cutoff": sc.cutoff,
            "plant": loop.plant.name, "n_agents": loop.setup.topology.n_agents,
            "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}


def run_many(scenarios, *, threads: int | None = None, **kw) -> list[Result]:
    """:func:`run` of each scenario, in order, on ``threads`` threads (default: the CPUs). Runs in
    compiled chunks release the GIL while they step (each its own MjData), so they run side by
    side; the results are those of the runs one after another, bit for bit. ``kw``: run's options."""
    from concurrent.futures import ThreadPoolExecutor

    scenarios = list(scenarios)
    if threads is None:
        threads = os.cpu_count() or 1
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ConfigError(f"threads = {threads!r}: expected an integer >= 1")
    if threads == 1 or len(scenarios) < 2:
        return [run(sc, **kw) for sc in scenarios]
    with ThreadPoolExecutor(min(threads, len(scenarios))) as pool:
        return list(pool.map(lambda sc: run(sc, **kw), scenarios))

