"""The scenario's frozen config dataclasses: each key described once (:func:`fields.entry`).

A :class:`Scenario` is a tree of these; every value is checked when it is built, and errors name
the key path (``network.delay.tau``), the value and what is accepted. Names chosen from a registry
(delay and loss models, controllers, vehicles, plants) are looked up when checked, so a user's
plug-in registered before the scenario is built is accepted.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjquad.control.flight import STACKS as FLIGHT_STACKS
from mjquad.core.errors import ConfigError
from mjquad.network.delays import DELAY_MODELS, DelayModel
from mjquad.network.faults import FAULT_KINDS, SILENCES
from mjquad.network.loss import LOSS_MODELS, LossModel, NoLoss
from mjquad.scenario import fields
from mjquad.scenario.fields import entry

INITIAL_PRESETS = ("table-5.1", "sphere-5.6")
ACTUATIONS = ("wrench", "rotors")  # fleet.actuation
ALLOCATIONS = ("yaw-first", "clip")  # fleet.allocation: mjquad.control.mixer.ALLOCATIONS (tested equal)
MAX_DURATION = 1e9  # s: the tick times k / control_rate (k up to 1e14) stay exact in float64
MAX_PHYSICS_RATE = 1e5  # Hz: MuJoCo's step finer than 10 us gains nothing for these vehicles
LEADER_MOTIONS = ("physical", "waypoints", "helix")


def _registry_names(module: str, name: str):
    """Accepted names of a registry in a layer below, imported when a value is checked."""
    def names():
        import importlib

        return importlib.import_module(module).__dict__[name].names()

    return names


def _gain_preset_names():
    from mjquad.control.gains import PRESETS as GAIN_PRESETS

    return tuple(GAIN_PRESETS)


# --------------------------------------------------------------------------- plug-in parameters
def _params(registry, cfg, section: str) -> tuple:
    """``cfg.params`` resolved for its model: a sorted tuple of (key, value) with every own
    parameter of the model class (defaults filled); unknown or missing ones raise."""
    cls = registry.get(cfg.model)
    shared = set(fields.specs(cfg)) - {"model"}
    own = fields.param_specs(cls, shared)
    given = dict(cfg.params)
    for key in given:
        if key not in own:
            accepted = ", ".join([*shared, *own]) if own else ", ".join(shared)
            raise ConfigError(f"{section}.{key}: not a parameter of the {cfg.model} model; expected one of {accepted}")
    values = {**{k: v for k, v in fields.defaults(cls).items() if k in own}, **given}
    for key in fields.missing_params(cls, [*values, *shared]):
        raise ConfigError(f"{section}.{key}: missing; the {cfg.model} model needs it")
    for key, v in values.items():
        values[key] = fields.as_tuple(v)
        fields.check_value(f"{section}.{key}", values[key], own[key])
    return tuple(sorted(values.items()))


def controller_options_class(name: str):
    """The options dataclass of the registered controller ``name`` (its factory's ``Options``), or None."""
    from mjquad.control.registry import CONTROLLERS

    cls = getattr(CONTROLLERS.get(name), "Options", None)
    return cls if dataclasses.is_dataclass(cls) else None


def controller_params(name: str, given) -> tuple:
    """The ``[controller]`` table's options for the controller ``name``: checked against its
    ``Options`` dataclass (an unknown key names the known ones) and built once (its own checks),
    as a sorted tuple of (key, value) without the keys left at their defaults."""
    given = dict(given)
    cls = controller_options_class(name)
    own = fields.param_specs(cls) if cls is not None else {}
    for key in given:
        if key not in own:
            accepted = f"it takes {', '.join(own)}" if own else "it takes no options"
            raise ConfigError(f"controller.{key}: not an option of the {name} controller; {accepted}")
    values = {}
    for key, v in given.items():
        values[key] = fields.as_tuple(v)
        fields.check_value(f"controller.{key}", values[key], own[key])
    if cls is not None:
        try:
            cls(**values)
        except ConfigError:
            raise
        except (TypeError, ValueError, ArithmeticError) as exc:
            raise ConfigError(f"controller: the {name} controller refused its options: {exc}") from None
        base = fields.defaults(cls)
        values = {k: v for k, v in values.items() if not (k in base and fields.as_tuple(base[k]) == v)}
    return tuple(sorted(values.items()))


def models_taking(registry, key: str) -> tuple[str, ...]:
    """The registered models whose class takes ``key`` (in ``DELAY_MODELS``, ``bound``: sine, random)."""
    return tuple(n for n in registry.names() if key in {f.name for f in dataclasses.fields(registry.get(n)) if f.init})


def _instance(registry, cfg, base: type, section: str):
    """The runtime model ``cfg`` names: its class built from the shared keys it takes and its own
    parameters; any error becomes one line naming the section and the model."""
    cls = registry.get(cfg.model)
    takes = {f.name for f in dataclasses.fields(cls) if f.init}
    kwargs = {k: getattr(cfg, k) for k in fields.specs(cfg) if k in takes and k != "model"}
    kwargs.update(dict(cfg.params))
    try:
        model = cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError, ArithmeticError) as exc:
        raise ConfigError(f"{section}: the {cfg.model} model refused its parameters: {exc}") from None
    if not isinstance(model, base):
        raise ConfigError(f"{section}.model = {cfg.model!r}: the registered entry is not a {base.__name__}")
    return model


@dataclasses.dataclass(frozen=True)
class DelayConfig:
    """Per-channel delay [s] (``[network.delay]``).

    ``constant``: ``tau`` on every channel. ``sine``: ``tau + bound sin(2 pi f_ij t)``, with
    ``frequencies`` per channel [Hz] or drawn from ``frequency_range``. ``random``: ``tau + delta``,
    ``|delta| <= bound``, redrawn ``rate`` times a second and held. ``trace``: rows of
    ``time, delay`` from the CSV file ``trace``, each channel offset by up to ``spread`` seconds.
    A model registered in :data:`mjquad.network.delays.DELAY_MODELS` takes the keys above that
    match its fields, and its other fields from ``params`` ((key, value) pairs, or a dict).
    """

    model: str = entry("constant", "str", "the per-channel delay model", choices=DELAY_MODELS.names)
    tau: float = entry(0.5, "float", "nominal delay (constant: every channel; own state always)", "s", low=0.0, high=60.0, why='a minute: past any network a fleet is flown over')
    bound: float = entry(0.0, "float", "sine amplitude / random half-width d, <= tau", "s", low=0.0, high=60.0, why='at most tau, itself at most a minute')
    frequencies: tuple | None = entry(None, "floats", "sine: one frequency per channel; unset: drawn from frequency_range",
                                      "Hz", optional=True, example=(0.5,), low=0.0, high=1000.0, why='a delay varying faster than any control rate aliases')
    frequency_range: tuple = entry((0.1, 1.0), "floats", "sine: [low, high] the frequencies are drawn from", "Hz", low=0.0, high=1000.0, why='a delay varying faster than any control rate aliases')
    rate: float = entry(10.0, "float", "random: redraws per second, held in between (at most 100 kHz, the fastest "
                        "control rate: the delay is read once a tick, and every redraw is kept)", "Hz", low=0.0,
                        open_low=True, high=1e5)
    trace: str | None = entry(None, "str", "trace: CSV file of time [s], delay [s] rows", optional=True,
                              example="delays.csv", file=True)
    spread: float = entry(0.0, "float", "trace: each channel starts up to this far into the trace", "s", low=0.0, high=86400.0, why='a day of trace')
    params: tuple = ()

    def __post_init__(self):
        fields.check(self, "network.delay")
        object.__setattr__(self, "params", _params(DELAY_MODELS, self, "network.delay"))
        self.build()  # validates every parameter now, with its key path

    def build(self) -> DelayModel:
        """The :class:`mjquad.network.delays.DelayModel` this describes."""
        return _instance(DELAY_MODELS, self, DelayModel, "network.delay")


@dataclasses.dataclass(frozen=True)
class LossConfig:
    """Message loss (``[network.loss]``): ``none``; ``bernoulli`` with probability ``p``; or
    ``gilbert`` (Gilbert-Elliott bursts: transition probabilities ``p_gb``, ``p_bg`` per message,
    loss ``loss_good``/``loss_bad``); or a model registered in
    :data:`mjquad.network.loss.LOSS_MODELS` (its own parameters in ``params``)."""

    model: str = entry("none", "str", "the message loss model", choices=LOSS_MODELS.names)
    p: float = entry(0.0, "float", "bernoulli: loss probability per message", low=0.0, high=1.0)
    p_gb: float = entry(0.0, "float", "gilbert: good -> bad transition probability per message", low=0.0, high=1.0)
    p_bg: float = entry(1.0, "float", "gilbert: bad -> good transition probability per message", low=0.0, high=1.0)
    loss_good: float = entry(0.0, "float", "gilbert: loss probability in the good state", low=0.0, high=1.0)
    loss_bad: float = entry(1.0, "float", "gilbert: loss probability in the bad state", low=0.0, high=1.0)
    params: tuple = ()

    def __post_init__(self):
        fields.check(self, "network.loss")
        object.__setattr__(self, "params", _params(LOSS_MODELS, self, "network.loss"))
        self.build()

    def build(self) -> LossModel | None:
        """The :class:`mjquad.network.loss.LossModel`, or None for no loss."""
        model = _instance(LOSS_MODELS, self, LossModel, "network.loss")
        return None if isinstance(model, NoLoss) else model

    @classmethod
    def bursty(cls, rate: float, burst: float) -> "LossConfig":
        """Gilbert-Elliott with stationary loss ``rate`` and mean burst length ``burst`` messages."""
        fields.check_value("network.loss.p", rate, fields.Spec("float", ""))
        if not 0 <= rate < 1:
            raise ConfigError(f"network.loss.p = {rate!r}: expected a loss rate in [0, 1) for bursty loss")
        if burst < 1:
            raise ConfigError(f"network.loss.burst = {burst!r}: expected a mean burst length >= 1 message")
        if burst < rate / (1.0 - rate):
            raise ConfigError(
                f"network.loss.burst = {burst:g}: a loss rate of {rate:g} needs a mean burst of at least "
                f"{rate / (1.0 - rate):.3g} messages"
            )
        p_bg = 1.0 / burst
        return cls(model="gilbert", p_gb=rate * p_bg / (1.0 - rate), p_bg=p_bg)


@dataclasses.dataclass(frozen=True)
class RadioConfig:
    """Radio range (``[network.radio]``): a channel exists only while receiver and sender are
    within ``range``; inside it a message is lost with the log-distance path-loss probability
    ``Phi(10 n log10(d / range) / shadowing)`` (``n`` = ``exponent``; shadowing = 0: none). Unset
    range: no radio model (every channel always in range)."""

    range: float | None = entry(None, "float", "links exist only within this distance; unset: unlimited", "m",
                                low=0.0, open_low=True, optional=True, example=15.0, high=1000000.0, why='1000 km: past any radio link (unset: unlimited)')
    exponent: float = entry(2.0, "float", "path-loss exponent n (2 free space, 3-4 cluttered)", low=0.0, open_low=True, high=10.0, why='measured path-loss exponents stay below 6')
    shadowing: float = entry(0.0, "float", "log-normal shadowing sigma; > 0 needs semantics = 'packet'", "dB", low=0.0, high=30.0, why='measured shadowing sigmas are 4-12 dB')

    def __post_init__(self):
        fields.check(self, "network.radio")

    def build(self):
        """The :class:`mjquad.network.faults.Radio`, or None without a range."""
        from mjquad.network.faults import Radio

        return None if self.range is None else Radio(float(self.range), float(self.exponent), float(self.shadowing))


SWITCHING_MODES = ("none", "schedule", "markov")
SWITCH_STREAM = 0x5717C4  # the Markov chain's stream key beside the scenario seed (its own child stream)


@dataclasses.dataclass(frozen=True)
class SwitchingConfig:
    """Switching graphs (``[network.switching]``): each of ``graphs`` (catalog names, ring:N or
    adjacency files) is a sub-graph of the scenario's topology (same channels and weights: the
    topology is their union); ``schedule``: graph k from ``times[k]`` on (times[0] = 0);
    ``markov``: exponential holding times of mean ``dwell``, each jump to another graph chosen
    uniformly, drawn from the run's seed on a stream of its own."""

    mode: str = entry("none", "str", "no switching, a schedule of graphs, or a Markov chain among them",
                      choices=SWITCHING_MODES)
    graphs: tuple = entry((), "strs", "the graphs switched among (sub-graphs of the topology): catalog names, "
                          "ring:N, or adjacency files by absolute path (not copied into a result's inputs/)")
    times: tuple = entry((), "floats", "schedule: when each graph takes over (the first 0)", "s", low=0.0, high=10000000.0, why='the longest run, about 115 days')
    dwell: float = entry(10.0, "float", "markov: mean time in a graph", "s", low=0.0, open_low=True, high=10000000.0, why='the longest run, about 115 days')

    def __post_init__(self):
        fields.check(self, "network.switching")
        if self.mode == "none":
            return
        if len(self.graphs) < 1:
            raise ConfigError(f"network.switching.graphs = {list(self.graphs)!r}: expected at least one graph for mode {self.mode}")
        if self.mode == "schedule":
            t = np.asarray(self.times, dtype=float)
            if t.size != len(self.graphs) or t.size == 0 or t[0] != 0.0 or np.any(np.diff(t) <= 0):
                raise ConfigError(f"network.switching.times = {list(self.times)!r}: expected one ascending time per "
                                  f"graph ({len(self.graphs)}), the first 0")

    def build(self, topo, duration: float, seed: int):
        """The :class:`mjquad.network.faults.Switching` on ``topo``'s channels, or None."""
        if self.mode == "none":
            return None
        from mjquad.network import faults

        masks = np.stack([_sub_graph(topo, g, k) for k, g in enumerate(self.graphs)])
        names = tuple(self.graphs)
        if self.mode == "schedule":
            return faults.Switching(np.asarray(self.times, dtype=float), np.arange(len(names)), masks, names)
        return faults.Switching.markov(masks, names, self.dwell, duration, np.random.default_rng([seed, SWITCH_STREAM]))


def _sub_graph(topo, spec: str, k: int) -> np.ndarray:
    """(E,) the channels of ``topo`` that graph ``spec`` has; refused unless it is a sub-graph."""
    g = build_topology(spec)
    where = f"network.switching.graphs[{k}] = {spec!r}"
    if g.n_agents != topo.n_agents:
        raise ConfigError(f"{where}: {g.n_agents} agents; the topology has {topo.n_agents}")
    key = topo.receivers * topo.n_agents + topo.senders
    gkey = g.receivers * g.n_agents + g.senders
    pos = np.searchsorted(key, gkey)  # channels are sorted by receiver, then sender
    ok = (pos < key.size) & (key[np.minimum(pos, key.size - 1)] == gkey)
    if not ok.all() or not np.array_equal(topo.weights[pos], g.weights):
        bad = int(np.nonzero(~ok)[0][0]) if not ok.all() else 0
        raise ConfigError(f"{where}: channel {int(g.senders[bad])} -> {int(g.receivers[bad])} (or its weight) is not "
                          "the topology's; the topology must be the union of the switched graphs")
    mask = np.zeros(topo.n_channels, dtype=bool)
    mask[pos] = True
    return mask


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """The delayed-message layer (``[network]``)."""

    delay: DelayConfig = entry(kind="table", doc="the delay model", factory=DelayConfig)
    loss: LossConfig = entry(kind="table", doc="the loss model", factory=LossConfig)
    semantics: str = entry("signal", "str", "continuous, interpolated signal, or sampled, lossy packets",
                           choices=("signal", "packet"))
    message_rate: float | None = entry(None, "float", "packet rate, must divide control_rate; unset: the control rate",
                                       "Hz", low=1e-3, optional=True, example=100.0, high=100000.0,
                                       why="a message every 1000 s at least; at most the control rate, itself at most 100 kHz")
    initial_history: str = entry("hold", "str", "the history before t = 0: the initial state held, or zero (Simulink, erratum 4)",
                                 choices=("hold", "zero"))
    capacity: int | None = entry(None, "int", "packet: messages a channel's queue holds (with channel_rate); unset: "
                                 "no queue", optional=True, example=4, low=1, high=1000000, why='a million queued messages a channel: an unbounded queue in practice')
    channel_rate: float | None = entry(None, "float", "packet: messages a channel sends per second, the rest wait "
                                       "(late) or overflow (dropped); unset: no limit", "Hz", low=0.0, open_low=True,
                                       optional=True, example=50.0, high=100000.0, why='at most the control rate, itself at most 100 kHz')
    radio: RadioConfig = entry(kind="table", doc="radio range and path loss", factory=RadioConfig)
    switching: SwitchingConfig = entry(kind="table", doc="switching graphs", factory=SwitchingConfig)

    def __post_init__(self):
        fields.check(self, "network")
        if self.loss.model != "none" and self.semantics != "packet":
            raise ConfigError("network.loss needs network.semantics = 'packet': a continuous signal has no packets to lose")
        if (self.capacity is None) != (self.channel_rate is None) or (self.capacity and self.semantics != "packet"):
            raise ConfigError(f"network.capacity = {self.capacity!r}, network.channel_rate = {self.channel_rate!r}: "
                              "give both or neither, with semantics = 'packet' (queues hold packets)")
        if self.radio.shadowing > 0 and self.semantics != "packet":
            raise ConfigError(f"network.radio.shadowing = {self.radio.shadowing!r}: needs network.semantics = 'packet' "
                              "(a continuous signal has no packets to lose)")


@dataclasses.dataclass(frozen=True)
class LeaderConfig:
    """``physical``: agent 0 flies the law with no neighbours. ``waypoints``: a virtual stationary
    leader jumping every ``dwell`` s through ``waypoints`` [m]. ``helix``: (6.1) with ``radius`` [m],
    ``period`` [s], ``climb`` [m/s]."""

    motion: str = entry("physical", "str", "agent 0 flies the law, or a virtual leader", choices=LEADER_MOTIONS)
    waypoints: tuple = entry(((0.0, 0.0, 20.0), (20.0, 0.0, 20.0), (20.0, 20.0, 20.0), (0.0, 20.0, 20.0)),
                             "matrix", "waypoints: [x, y, z] rows", "m", low=-1000000.0, high=1000000.0, why='1000 km from the origin: float64 still resolves 0.1 nm there')
    dwell: float = entry(30.0, "float", "waypoints: time at each", "s", low=0.0, open_low=True, high=10000000.0, why='the longest run, about 115 days')
    radius: float = entry(10.0, "float", "helix: radius", "m", low=0.0, open_low=True, high=1000000.0, why='1000 km: float64 still resolves 0.1 nm there')
    period: float = entry(60.0, "float", "helix: period", "s", low=0.0, open_low=True, high=10000000.0, why='the longest run, about 115 days')
    climb: float = entry(0.1, "float", "helix: climb rate", "m/s", low=-100.0, high=100.0, why='no multirotor climbs or sinks faster than 100 m/s')

    def __post_init__(self):
        fields.check(self, "leader")
        self.build(9.8)

    def build(self, g: float):
        """The :class:`mjquad.control.leaders.LeaderMotion`, or None for a physical leader."""
        from mjquad.control import leaders as trajectory

        if self.motion == "waypoints":
            return trajectory.Waypoints(tuple(map(tuple, self.waypoints)), self.dwell)
        if self.motion == "helix":
            return trajectory.Helix(self.radius, self.period, self.climb, g)
        return None


# fleet.transmission = "auto" takes xfrc_applied from this many vehicles. Site motors cost O(N^2)
# a step (a site Jacobian per actuator): at ring:1024 48x ring:4 per vehicle-tick (measured before
# this default), against 0.41x through xfrc (mjquad.bench.scale, the default route at each size). xfrc is cheaper at 4 vehicles
# too (5.6 against 12.3 us a vehicle-step, the same bench's xfrc_4), but below 8 the site motors
# keep every preset (at most 6 vehicles) on the route its golden values were written with.
AUTO_XFRC_AGENTS = 8


@dataclasses.dataclass(frozen=True)
class FleetConfig:
    """Vehicle options (``[fleet]``): the vehicle, rotor limits, contacts, torque map, erratum 1."""

    actuator_limits: bool = entry(False, "bool", "realistic rotor limits (the thesis runs unlimited)")
    vehicle_contacts: bool = entry(False, "bool", "vehicle-vehicle collisions (the thesis ignores them, erratum 5)")
    torque_map: str = entry("exact", "str", "the exact rigid-body map, or (3.13) as printed (erratum 2)",
                            choices=("exact", "thesis"))
    derivative_source: str = entry("delayed", "str", "angles of the delayed derivatives: delayed, or current as Appendix A.3 (erratum 1)",
                                   choices=("delayed", "current"))
    vehicle: str = entry("hummingbird", "str", "the vehicle model of every agent",
                         choices=_registry_names("mjquad.vehicles.registry", "VEHICLES"))
    # Real vehicles. All off by default (the thesis presets command the wrench directly).
    actuation: str = entry("wrench", "str", "thrust and body torques act directly (the thesis), or are mixed "
                           "into four rotor thrusts (rotor limits and motor lag apply to these)", choices=ACTUATIONS)
    motor_tau: float = entry(0.0, "float", "rotors: first-order motor lag time constant (spin-up); 0 = instant",
                             "s", low=0.0, high=10.0, why='motor time constants are tens of milliseconds')
    motor_tau_down: float | None = entry(None, "float", "rotors: spin-down time constant; unset: motor_tau", "s",
                                         low=0.0, optional=True, example=0.025, high=10.0, why='motor time constants are tens of milliseconds')
    allocation: str = entry("yaw-first", "str", "rotors: an infeasible command gives up yaw, then roll/pitch, never "
                            "thrust (yaw-first), or each rotor is clamped alone (clip)", choices=ALLOCATIONS)
    rotor_max_thrust: float | None = entry(None, "float", "rotors: the rotor thrust limit f_max; unset: the "
                                           "vehicle's (its MJCF)", "N", low=0.0, open_low=True, optional=True,
                                           example=6.0, high=10000.0, why='a heavy-lift rotor gives about 1 kN')
    # why a choice: site motors make MuJoCo build a dense site Jacobian per actuator (O(N^2) a step);
    # xfrc writes the same wrench into xfrc_applied (O(N)), held in world axes over a physics step
    transmission: str = entry("auto", "str", "MuJoCo wrench route: site motors, or xfrc_applied (no actuators, "
                              "linear in N; the same accelerations at the step's start); auto: site motors below "
                              f"{AUTO_XFRC_AGENTS} vehicles and for rotors, xfrc_applied from there",
                              choices=("auto", "site", "xfrc"))

    def transmission_for(self, n_agents: int) -> str:
        """The concrete route (``"site"`` or ``"xfrc"``) for a fleet of ``n_agents`` vehicles."""
        if self.transmission != "auto":
            return self.transmission
        return "xfrc" if self.actuation == "wrench" and n_agents >= AUTO_XFRC_AGENTS else "site"

    def __post_init__(self):
        fields.check(self, "fleet")
        rotor_only = {"motor_tau": self.motor_tau > 0, "motor_tau_down": self.motor_tau_down is not None,
                      "rotor_max_thrust": self.rotor_max_thrust is not None}
        for key, used in rotor_only.items():
            if used and self.actuation != "rotors":
                raise ConfigError(f"fleet.{key} = {getattr(self, key)!r}: needs fleet.actuation = 'rotors' "
                                  f"(it is {self.actuation!r})")
        if self.transmission == "xfrc" and self.actuation == "rotors":  # the lag is MuJoCo's actuator state
            raise ConfigError("fleet.transmission = 'xfrc': needs fleet.actuation = 'wrench' (rotor actuators are "
                              "MuJoCo actuators; use transmission = 'site')")
        if self.motor_tau_down is not None and (self.motor_tau_down > 0) != (self.motor_tau > 0):
            raise ConfigError(f"fleet.motor_tau_down = {self.motor_tau_down!r}: expected > 0 exactly when "
                              f"fleet.motor_tau > 0 (it is {self.motor_tau!r})")

    def check_hover(self, gravity: float) -> None:
        """A rotor limit set here must hold the vehicle up: ``n f_max >= m g`` (ConfigError naming
        fleet.rotor_max_thrust). Compiles the vehicle's MJCF, so only when the limit is given."""
        if self.rotor_max_thrust is not None:
            from mjquad.vehicles.registry import VEHICLES
            from mjquad.vehicles.spec import check_hover

            check_hover(VEHICLES.get(self.vehicle), gravity, self.rotor_max_thrust)


FORMATION_SHAPES = ("line", "v", "circle", "grid", "explicit")
SAFETY_MODES = ("off", "delay-unaware", "delay-aware")


@dataclasses.dataclass(frozen=True)
class FormationConfig:
    """Formation offsets from the leader (``[formation]``, :mod:`mjquad.control.formation`):
    unset ``shape`` and ``offsets``: none (the thesis law). ``explicit``: ``offsets``, N rows of
    [x, y, z] [m], leader first (its row zeros); a named shape is laid out ``spacing`` apart
    (``circle``: its radius). ``frame = "leader"`` turns the offsets with the leader's heading
    (a virtual leader's velocity direction)."""

    shape: str | None = entry(None, "str", "line, v, circle, grid, or explicit offsets; unset: no formation",
                              choices=FORMATION_SHAPES, optional=True, example="v")
    spacing: float = entry(2.0, "float", "distance between neighbouring slots (circle: its radius)", "m",
                           low=0.0, open_low=True, high=10000.0, why='10 km: beyond any radio link of a fleet')
    offsets: tuple | None = entry(None, "matrix", "explicit: N rows of [x, y, z], leader first, its row zeros",
                                  "m", optional=True, example=((0.0, 0.0, 0.0), (-2.0, 1.0, 0.5)), low=-10000.0, high=10000.0, why='10 km: beyond any radio link of a fleet')
    frame: str = entry("world", "str", "offsets in world axes, or turning with the leader's heading",
                       choices=("world", "leader"))
    yaw: float = entry(0.0, "float", "a named shape turned by this about z in its frame (0: the shape "
                       "points along +x, the followers behind)", "deg", low=-360.0, high=360.0, why='one turn either way')

    def __post_init__(self):
        fields.check(self, "formation")
        if self.offsets is not None and self.shape not in (None, "explicit"):
            raise ConfigError(f"formation.offsets: given with formation.shape = {self.shape!r}; "
                              "expected shape = 'explicit' (or no offsets)")
        if self.shape == "explicit" and self.offsets is None:
            raise ConfigError("formation.offsets: missing; formation.shape = 'explicit' needs N rows of [x, y, z]")
        if self.offsets is not None:
            from mjquad.control.formation import check_offsets

            check_offsets(_rows("formation.offsets", self.offsets), len(self.offsets))

    @property
    def active(self) -> bool:
        return self.shape is not None or self.offsets is not None

    def build(self, n_agents: int):
        """The :class:`mjquad.control.formation.Formation` for N agents, or None (no formation)."""
        from mjquad.control import formation

        if not self.active:
            return None
        if self.offsets is not None:
            offsets = formation.check_offsets(self.offsets, n_agents)
        else:
            offsets = formation.shape_offsets(self.shape, n_agents, self.spacing)
            offsets = formation.rotate(offsets, np.radians(self.yaw))
        return formation.Formation(offsets, self.frame)


@dataclasses.dataclass(frozen=True)
class SafetyConfig:
    """Collision avoidance on delayed information (``[safety]``, :mod:`mjquad.control.safety`):
    a pairwise control-barrier-function filter on the double-integrator abstraction of each
    follower's position, keeping every pair ``distance`` apart; ``delay-aware`` inflates it by
    ``v_max age + a_max age^2 / 2`` for a message of that age."""

    mode: str = entry("off", "str", "no filter, the filter on delayed states as if current, or with the delay margin",
                      choices=SAFETY_MODES)
    distance: float | None = entry(None, "float", "safety distance D between centres; unset: twice the vehicle's "
                                   "rotor-tip radius", "m", low=0.0, open_low=True, optional=True, example=0.6, high=100.0, why='100 m between centres: a safety distance, not a formation')
    v_max: float = entry(2.0, "float", "speed bound of a neighbour, for the delay margin", "m/s", low=0.0, high=100.0, why='no multirotor flies at 100 m/s')
    a_max: float = entry(1.5, "float", "acceleration bound of a neighbour, for the delay margin", "m/s^2", low=0.0, high=1000.0, why='100 g')
    rate: float = entry(1.0, "float", "barrier rate lambda: h'' + 2 lambda h' + lambda^2 h >= 0", "1/s",
                        low=0.0, open_low=True, high=10000.0, why='a barrier faster than the fastest control rate is not sampled')
    accel_limit: float = entry(4.0, "float", "largest correction of a follower's acceleration", "m/s^2",
                               low=0.0, open_low=True, high=1000.0, why='100 g')
    damping: float = entry(0.0, "float", "on an active pair, damping of the relative velocity across the pair's line",
                           "1/s", low=0.0, high=10000.0, why='a damping faster than the fastest control rate is not sampled')
    update_rate: float = entry(100.0, "float", "how often the filter recomputes its correction (held in between); "
                               "divides control_rate", "Hz", low=1e-3, high=100000.0,
                               why="a sample every 1000 s at least; at most the control rate, itself at most 100 kHz")
    graph: str = entry("all", "str", "whose states the filter hears: every agent (beacons over the scenario's "
                       "delay model) or the consensus graph's channels", choices=("all", "consensus"))

    def __post_init__(self):
        fields.check(self, "safety")


def _rows(key: str, value) -> np.ndarray:
    """A matrix of numbers from nested rows; ConfigError for ragged rows or non-numbers."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{key}: expected rows of 3 numbers of equal length") from None


@dataclasses.dataclass(frozen=True)
class InitialConfig:
    """Initial conditions (``[initial]``): a named thesis set, or explicit positions [m] and Euler
    angles [deg].

    ``table-5.1``: 4 agents of Table 5.1. ``sphere-5.6``: the leader at the origin and N - 1
    followers on a circle of radius 10 m at 10 m altitude ((5.6) with rho = 10 sqrt 2, 45 deg).
    """

    preset: str | None = entry("table-5.1", "str", "a thesis set of initial conditions", choices=INITIAL_PRESETS,
                               optional=True)
    positions: tuple | None = entry(None, "matrix", "N rows of [x, y, z], leader first", "m", optional=True,
                                    example=((0.0, 0.0, 0.0), (10.0, 0.0, 10.0)), low=-1000000.0, high=1000000.0, why='1000 km from the origin: float64 still resolves 0.1 nm there')
    euler_deg: tuple | None = entry(None, "matrix", "N rows of [roll, pitch, yaw]; unset: level", "deg", optional=True,
                                    example=((0.0, 0.0, 0.0), (0.0, 0.0, 60.0)), low=-360.0, high=360.0, why='one turn either way')

    def __post_init__(self):
        fields.check(self, "initial")
        if self.preset is not None:
            if self.euler_deg is not None:  # the preset's own attitudes would win: refused, never dropped
                raise ConfigError(f"initial.euler_deg: given with initial.preset = {self.preset!r}, which sets the "
                                  "attitudes itself; give initial.positions with it (explicit poses, no preset)")
            return
        if self.positions is None:
            raise ConfigError("initial.positions: missing; give initial.preset or explicit positions")
        pos = _rows("initial.positions", self.positions)
        if pos.ndim != 2 or pos.shape[1] != 3 or not np.all(np.isfinite(pos)):
            raise ConfigError(f"initial.positions: shape {pos.shape}; expected N rows of 3 finite numbers")
        if self.euler_deg is not None:
            e = _rows("initial.euler_deg", self.euler_deg)
            if e.shape != pos.shape or not np.all(np.isfinite(e)):
                raise ConfigError(f"initial.euler_deg: shape {e.shape}; expected {pos.shape} finite numbers")

    def arrays(self, n_agents: int) -> tuple[np.ndarray, np.ndarray]:
        """(positions (N,3) [m], euler (N,3) [rad] roll, pitch, yaw)."""
        if self.preset == "table-5.1":
            if n_agents != 4:
                raise ConfigError(f"initial.preset = 'table-5.1' needs 4 agents; the topology has {n_agents}")
            pos = np.array([[0, 0, 0], [10, 0, 10], [0, 10, 10], [0, -10, 10]], dtype=float)
            eul = np.radians([[0, 0, 0], [0, 0, 60], [0, 0, 90], [0, 0, 120]])
            return pos, eul
        if self.preset == "sphere-5.6":
            return _sphere(n_agents), np.zeros((n_agents, 3))
        pos = np.asarray(self.positions, dtype=float)
        if pos.shape[0] != n_agents:
            raise ConfigError(f"initial.positions: {pos.shape[0]} rows; the topology has {n_agents} agents")
        eul = np.zeros_like(pos) if self.euler_deg is None else np.radians(np.asarray(self.euler_deg, dtype=float))
        return pos, eul


def _sphere(n_agents: int) -> np.ndarray:
    """(5.6): the leader at the origin, followers on a circle, rho = 10 sqrt 2 at 45 deg [m]."""
    rho, polar = 10.0 * math.sqrt(2.0), math.radians(45.0)
    i = np.arange(1, n_agents)
    az = np.radians(360.0 / (n_agents - 1) * i)
    pos = np.zeros((n_agents, 3))
    pos[1:] = np.stack(
        [rho * math.sin(polar) * np.cos(az), rho * math.sin(polar) * np.sin(az), np.full(i.size, rho * math.cos(polar))],
        axis=-1,
    )
    return pos


@dataclasses.dataclass(frozen=True)
class GraphConfig:
    """An inline communication graph (``[topology]``): ``adjacency[i][j] > 0`` when agent ``i``
    receives from agent ``j`` (0-based, agent 0 the leader, whose row is all zeros). A TOML table
    gives either ``adjacency`` or ``agents`` and ``edges`` (``[receiver, sender]`` or
    ``[receiver, sender, weight]``, 0-based)."""

    name: str = entry("inline", "str", "the graph's name in summaries")
    adjacency: tuple = entry((), "matrix", "adjacency[i][j] > 0 when agent i receives from agent j (0 = leader)")

    def __post_init__(self):
        object.__setattr__(self, "adjacency", fields.as_tuple(self.adjacency))
        self.build()  # validates: square, leader row empty, every follower reached

    def build(self):
        """The :class:`mjquad.network.topology.Topology` this describes."""
        from mjquad.network import topology

        try:
            a = np.asarray(self.adjacency, dtype=float)
        except ValueError:
            raise ConfigError("topology.adjacency: rows of different lengths; expected a square N x N matrix") from None
        return topology.from_adjacency(a, self.name)

    @classmethod
    def from_edges(cls, agents: int, edges, name: str = "inline") -> "GraphConfig":
        """From ``[receiver, sender(, weight)]`` rows, 0-based."""
        if isinstance(agents, bool) or not isinstance(agents, int) or agents < 2:
            raise ConfigError(f"topology.agents = {agents!r}: expected an integer >= 2")
        a = [[0.0] * agents for _ in range(agents)]
        for k, e in enumerate(edges):
            if len(e) not in (2, 3) or any(not float(x).is_integer() for x in e[:2]):
                raise ConfigError(f"topology.edges[{k}] = {list(e)!r}: expected [receiver, sender] or [receiver, sender, weight]")
            i, j = int(e[0]), int(e[1])
            if not (0 <= i < agents and 0 <= j < agents):
                raise ConfigError(f"topology.edges[{k}] = {list(e)!r}: agents are numbered 0..{agents - 1} (0 = leader)")
            a[i][j] = float(e[2]) if len(e) == 3 else 1.0
        return cls(name, a)


# Keys of a [topology] table that are not GraphConfig fields (from_edges' arguments).
GRAPH_TABLE_KEYS = {
    "agents": fields.Spec("int", "number of agents, leader included", low=2),
    "edges": fields.Spec("matrix", "[receiver, sender] or [receiver, sender, weight] rows, 0-based"),
}


@dataclasses.dataclass(frozen=True)
class GainsConfig:
    """Gains as a TOML ``[gains]`` table: exactly one of ``preset`` (a name of
    :data:`mjquad.control.gains.PRESETS`), explicit ``k2``/``k4`` (with optional ``l2``, ``l4``,
    ``yaw_pd``; default the thesis's local gains), or ``designed = true`` (Theorem ``theorem`` at
    ``tau`` [s], default the scenario's nominal delay, with ``theta``, Theorem 2's ``gamma`` and
    ``s``, and ``method`` = auto, decomposed or full)."""

    preset: str | None = entry(None, "str", "a gain preset", choices=_gain_preset_names, optional=True)
    k2: tuple | None = entry(None, "floats", "network gain, z chain", optional=True)
    k4: tuple | None = entry(None, "floats", "network gain, x and y chains", optional=True)
    l2: tuple | None = entry(None, "floats", "local gain, z chain; unset: the thesis's [0, -1]", optional=True,
                             example=(0.0, -1.0))
    l4: tuple | None = entry(None, "floats", "local gain, x and y; unset: [0, -6, -11, -6]", optional=True,
                             example=(0.0, -6.0, -11.0, -6.0))
    yaw_pd: tuple | None = entry(None, "floats", "yaw PD (kp, kd); unset: [4, 4]", optional=True, example=(4.0, 4.0))
    designed: bool = entry(False, "bool", "LMI design when the run starts (cvxpy + Clarabel)")
    theorem: int = entry(1, "int", "1: constant delay (4.11); 2: time-varying (4.19)")
    tau: float | None = entry(None, "float", "design delay; unset: network.delay.tau", "s", optional=True, example=0.5)
    theta: tuple | None = entry(None, "floats", "theta_1..theta_5 of the LMI; unset: all 1", optional=True,
                                example=(1.0, 1.0, 1.0, 1.0, 1.0))
    gamma: float | None = entry(None, "float", "Theorem 2 only", optional=True, example=0.01)
    s: float | None = entry(None, "float", "Theorem 2 only", optional=True, example=0.18)
    method: str = entry("auto", "str", "decomposed (extreme eigenvalues of L) or full (4.18)",
                        choices=("auto", "decomposed", "full"))

    def __post_init__(self):
        forms = [self.preset is not None, self.k2 is not None or self.k4 is not None, self.designed]
        if sum(forms) != 1:
            raise ConfigError("gains: give exactly one of preset, k2 and k4, or designed = true")
        if self.designed:
            self._check_design()
        fields.check(self, "gains")
        if not self.designed and self.preset is None:
            self.build(None, 0.0)  # explicit: lengths and finiteness now

    def _check_design(self):
        if self.theorem not in (1, 2) or isinstance(self.theorem, bool):
            raise ConfigError(f"gains.theorem = {self.theorem!r}: expected 1 (constant delay) or 2 (time-varying)")
        if self.tau is not None:
            fields.check_value("gains.tau", self.tau, fields.Spec("float", "", "s", low=0.0, open_low=True))
        if self.theorem == 2 and (self.gamma is None or self.s is None):
            raise ConfigError("gains.gamma, gains.s: missing; Theorem 2 needs both (e.g. gamma = 0.01, s = 0.18)")
        if self.theta is not None and (len(self.theta) != 5 or not all(math.isfinite(x) and x > 0 for x in self.theta)):
            raise ConfigError(f"gains.theta = {list(self.theta)!r}: expected 5 numbers > 0")

    def build(self, topo, tau: float):
        """The :class:`mjquad.control.gains.Gains`; ``tau`` [s] is the scenario's nominal delay."""
        from mjquad.control import gains as gains_mod

        if self.preset is not None:
            return gains_mod.PRESETS[self.preset]
        if not self.designed:
            d = gains_mod.Gains(self.k2 or (), self.k4 or ())
            return gains_mod.Gains(self.k2, self.k4, self.l2 or d.l2, self.l4 or d.l4, self.yaw_pd or d.yaw_pd,
                                   name="explicit", provenance={"source": "scenario gains table"})
        from mjquad.design import lmi as design

        kw = {} if self.theta is None else {"theta": self.theta}
        return design.design_gains(topo, self.tau or tau, theorem=self.theorem, gamma=self.gamma, s=self.s,
                                   method=self.method, **kw)


def _check_topology_spec(spec):
    if isinstance(spec, GraphConfig):
        return spec.build()
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f"topology = {spec!r}: expected a catalog name (a-k, ring:N), an adjacency file or a [topology] table")
    return build_topology(spec)


def _check_gains_spec(spec) -> None:
    if isinstance(spec, GainsConfig) or spec == "designed":
        return
    if not isinstance(spec, str):
        raise ConfigError(f"gains = {spec!r}: expected a preset name, 'designed', 'k2=a,b;k4=a,b,c,d' or a [gains] table")
    from mjquad.control.gains import parse_gains

    parse_gains(spec)


def build_topology(spec):
    """The :class:`mjquad.network.topology.Topology` of a scenario's ``topology`` (string or table)."""
    if isinstance(spec, GraphConfig):
        return spec.build()
    from mjquad.network import topology

    return topology.resolve(spec)


def build_gains(sc: "Scenario", topo=None):
    """The :class:`mjquad.control.gains.Gains` of a scenario (``designed`` solves the LMI: cvxpy)."""
    topo = topo if topo is not None else build_topology(sc.topology)
    if isinstance(sc.gains, GainsConfig):
        return sc.gains.build(topo, sc.network.delay.tau)
    if sc.gains == "designed":
        from mjquad.design import lmi as design

        return design.design_gains(topo, sc.network.delay.tau)
    from mjquad.control.gains import parse_gains

    return parse_gains(sc.gains)


@dataclasses.dataclass(frozen=True)
class FaultConfig:
    """One scheduled fault (a ``[[faults]]`` table; see :mod:`mjquad.network.faults`): from
    ``time`` until ``until`` (unset: to the end of the run), on ``links`` (link-down) or ``agent``
    (motor-failure, sensor-freeze); outage and leader-loss take neither. Checked against the
    topology and the duration by the :class:`Scenario`."""

    time: float = entry(0.0, "float", "when the fault begins", "s", low=0.0, high=10000000.0, why='the longest run, about 115 days')
    kind: str = entry("link-down", "str", "what fails", choices=FAULT_KINDS)
    until: float | None = entry(None, "float", "when it ends; unset: it lasts to the end of the run", "s",
                                optional=True, example=40.0, low=0.0, high=10000000.0, why='the longest run, about 115 days')
    links: tuple | None = entry(None, "matrix", "link-down: the channels [receiver, sender] (0 = leader)",
                                optional=True, example=((3.0, 1.0),), low=0.0, high=1000000.0, why='agent indices; the largest fleet is far below a million')
    agent: int | None = entry(None, "int", "motor-failure, sensor-freeze: the agent (0 = leader)", optional=True,
                              example=2, low=0, high=1000000, why='agent indices; the largest fleet is far below a million')
    silence: str = entry("drop", "str", "a silent channel's receiver drops the term (the edge leaves the graph) or "
                         "holds the last message (stale data)", choices=SILENCES)
    rotor: int | None = entry(None, "int", "motor-failure: the one rotor that stops (needs fleet.actuation = 'rotors'); "
                              "unset: every rotor", optional=True, example=0, low=0, high=3, why="a quadrotor's rotors 0-3")

    def __post_init__(self):
        for key in ("time", "until"):  # 10 and 10.0 are one time (and one TOML literal)
            v = getattr(self, key)
            if isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)):
                object.__setattr__(self, key, float(v))
        if self.links is not None:  # [[3, 1]] as read from TOML, or as given in Python
            object.__setattr__(self, "links", tuple(tuple(float(x) for x in row) for row in fields.as_tuple(self.links)))
        fields.check(self, "faults[]")
        for k, row in enumerate(self.links or ()):
            if len(row) != 2 or not all(float(x).is_integer() for x in row):
                raise ConfigError(f"faults[].links[{k}] = {list(row)!r}: expected [receiver, sender] agent indices")

    @classmethod
    def parse(cls, text: str, index: int = 0) -> "FaultConfig":
        """``KIND@TIME[:UNTIL[:TARGETS[:SILENCE]]]`` (``mjquad run --fault``): TARGETS are links
        ``r,s`` joined by ``/`` for link-down, or an agent index; UNTIL may be empty. E.g.
        ``link-down@10:40:3,1/3,2``, ``motor-failure@30::2``, ``motor-failure@30::2/0`` (rotor 0 of
        agent 2 only), ``outage@5:6``, ``leader-loss@20``.
        ``index``: its place in the scenario's ``faults``, named by errors."""
        form = "expected KIND@TIME[:UNTIL[:TARGETS[:SILENCE]]], e.g. link-down@10:40:3,1 or motor-failure@30::2"
        kind, at, rest = str(text).partition("@")
        parts = rest.split(":")
        if not at or not kind or len(parts) > 4:
            raise ConfigError(f"--fault {text!r}: {form}")
        parts += [""] * (4 - len(parts))
        try:
            time, until = float(parts[0]), float(parts[1]) if parts[1] else None
            targets = parts[2].strip()
            links = agent = rotor = None
            if targets and kind == "link-down":
                links = tuple(tuple(float(int(x)) for x in pair.split(",")) for pair in targets.split("/"))
            elif targets:  # an agent, or agent/rotor (one rotor's failure)
                agent, _, r = targets.partition("/")
                agent, rotor = int(agent), int(r) if r else None
        except ValueError:
            raise ConfigError(f"--fault {text!r}: {form}") from None
        try:
            return cls(time=time, kind=kind, until=until, links=links, agent=agent, silence=parts[3] or "drop",
                       rotor=rotor)
        except ConfigError as exc:
            raise ConfigError(str(exc).replace("faults[]", f"faults[{index}]")) from None

    def fault(self):
        """The :class:`mjquad.network.faults.Fault` this describes."""
        from mjquad.network.faults import Fault

        links = tuple((int(a), int(b)) for a, b in (self.links or ()))
        return Fault(float(self.time), self.kind, None if self.until is None else float(self.until), links,
                     self.agent, self.silence, self.rotor)


# --------------------------------------------------------------------------- realism
# Aerodynamics, wind, sensing and model mismatch: every key off (or zero) by default, so a scenario
# that does not name them runs bit for bit as before. The models are mjquad.vehicles.{aero, wind,
# sensors, mismatch}; the vehicle constants they use are in each asset's README.
def _check_vector(path: str, v, n: int = 3) -> None:
    if v is not None and len(v) != n:
        raise ConfigError(f"{path} = {list(v)!r}: expected {n} numbers")


@dataclasses.dataclass(frozen=True)
class AeroConfig:
    """Aerodynamic forces on each vehicle (``[aero]``), computed from the airspeed
    ``v_air = v - wind``; all off by default (the thesis's vehicles fly in vacuum)."""

    rotor_drag: bool = entry(False, "bool", "rotor H-force -c_rd w_i v_perp per rotor (RotorS), w_i from the rotor thrust")
    body_drag: bool = entry(False, "bool", "quadratic body drag -|v_b| diag(c_D) v_b in body axes (RotorPy)")
    ground_effect: bool = entry(False, "bool", "Cheeseman-Bennett thrust gain 1/(1 - (R/4h)^2) per rotor above the floor (z = -2 m)")
    downwash: bool = entry(False, "bool", "downward force on a vehicle below another (gym-pybullet-drones' fit)")
    rotor_drag_coefficient: float | None = entry(None, "float", "c_rd; unset: the vehicle's", "kg/rad", low=0.0,
                                                 optional=True, example=8.06e-5, high=1.0, why="10^4 times the Hummingbird's 8.06e-5 kg/rad")
    body_drag_coefficients: tuple | None = entry(None, "floats", "c_D per body axis x, y, z; unset: the vehicle's",
                                                 "N/(m/s)^2", optional=True, example=(0.005, 0.005, 0.01), low=0.0, high=10.0, why="10^3 times the Hummingbird's 1e-2 N/(m/s)^2")
    downwash_coefficients: tuple | None = entry(None, "floats", "c1 [N], c2 [-], c3 [m] of the downwash fit; unset: the "
                                                "vehicle's", optional=True, example=(2267.18, 0.16, -0.11), low=-1e7, high=1e7, why="10^3 times the Crazyflie fit's c1 = 2267 N")

    def __post_init__(self):
        fields.check(self, "aero")
        _check_vector("aero.body_drag_coefficients", self.body_drag_coefficients)
        if self.body_drag_coefficients is not None and min(self.body_drag_coefficients) < 0:
            raise ConfigError(f"aero.body_drag_coefficients = {list(self.body_drag_coefficients)!r}: expected 3 numbers >= 0")
        _check_vector("aero.downwash_coefficients", self.downwash_coefficients)
        if self.downwash_coefficients is not None and (self.downwash_coefficients[0] < 0 or self.downwash_coefficients[1] <= 0):
            raise ConfigError(f"aero.downwash_coefficients = {list(self.downwash_coefficients)!r}: expected c1 >= 0, c2 > 0, c3")

    @property
    def enabled(self) -> bool:
        return self.rotor_drag or self.body_drag or self.ground_effect or self.downwash


@dataclasses.dataclass(frozen=True)
class WindConfig:
    """Wind (``[wind]``): a constant ``mean`` plus Dryden turbulence (MIL-F-8785C, low altitude) of
    vertical intensity ``sigma``, one independent gust per vehicle, seeded from the scenario's seed
    (its own child stream). It acts through the ``[aero]`` terms only."""

    mean: tuple = entry((0.0, 0.0, 0.0), "floats", "constant wind velocity, world frame", "m/s", low=-100.0, high=100.0, why='hurricane force is 33 m/s; no multirotor flies in 100 m/s')
    sigma: float = entry(0.0, "float", "turbulence intensity sigma_w (vertical; horizontal sigma_u = sigma_v from "
                         "MIL-F-8785C's low-altitude ratio); 0: no turbulence", "m/s", low=0.0, high=30.0, why="MIL-F-8785C's severe low-altitude turbulence is sigma_w = 7 m/s")
    altitude: float = entry(10.0, "float", "height above ground of the MIL-F-8785C length scales (at least 10 ft)", "m",
                            low=3.048, high=304.8, why="MIL-F-8785C's low-altitude model holds below 1000 ft")
    length_scale: tuple | None = entry(None, "floats", "L_u, L_v, L_w; unset: MIL-F-8785C at altitude", "m",
                                       optional=True, example=(67.0, 67.0, 10.0), low=0.0, high=100000.0, why="100 km: MIL-F-8785C's largest scale is 533 m")
    airspeed: float | None = entry(None, "float", "speed the frozen turbulence passes a vehicle at; unset: "
                                   "max(|mean|, 1 m/s)", "m/s", low=0.0, open_low=True, optional=True, example=5.0, high=100.0, why='no multirotor flies at 100 m/s')

    def __post_init__(self):
        fields.check(self, "wind")
        _check_vector("wind.mean", self.mean)
        _check_vector("wind.length_scale", self.length_scale)
        if self.length_scale is not None and min(self.length_scale) <= 0:
            raise ConfigError(f"wind.length_scale = {list(self.length_scale)!r}: expected 3 numbers > 0 [m]")

    @property
    def enabled(self) -> bool:
        return self.sigma > 0 or any(x != 0 for x in self.mean)


_ZERO3 = (0.0, 0.0, 0.0)
REALISM_TABLES = ("aero", "wind", "sensing", "mismatch")  # Scenario fields; TOML tables of these names


@dataclasses.dataclass(frozen=True)
class SensingConfig:
    """What the controller and the network see (``[sensing]``): the true state plus a constant bias
    and white Gaussian noise per state group, sampled at ``rate`` and held, delivered ``latency``
    later. Divergence checks, metrics and the recording use the true state. Off by default."""

    position_noise: float = entry(0.0, "float", "noise standard deviation of x, y, z", "m", low=0.0, high=100.0, why='GNSS alone gives metres; 100 m is no measurement')
    attitude_noise: float = entry(0.0, "float", "noise standard deviation of roll, pitch, yaw", "rad", low=0.0, high=3.14159, why='half a turn is no measurement')
    velocity_noise: float = entry(0.0, "float", "noise standard deviation of the world velocity", "m/s", low=0.0, high=100.0, why='no multirotor flies at 100 m/s')
    rate_noise: float = entry(0.0, "float", "noise standard deviation of the body rates (gyro)", "rad/s", low=0.0, high=100.0, why='gyros saturate near 35 rad/s (2000 deg/s)')
    position_bias: tuple = entry(_ZERO3, "floats", "constant bias of x, y, z", "m", low=-1000.0, high=1000.0, why='a kilometre is no measurement')
    attitude_bias: tuple = entry(_ZERO3, "floats", "constant bias of roll, pitch, yaw", "rad", low=-3.14159, high=3.14159, why='half a turn either way')
    velocity_bias: tuple = entry(_ZERO3, "floats", "constant bias of the world velocity", "m/s", low=-100.0, high=100.0, why='no multirotor flies at 100 m/s')
    rate_bias: tuple = entry(_ZERO3, "floats", "constant bias of the body rates", "rad/s", low=-100.0, high=100.0, why='gyros saturate near 35 rad/s (2000 deg/s)')
    rate: float | None = entry(None, "float", "sample rate, held between samples; divides control_rate; unset: every "
                               "control tick", "Hz", low=1e-3, optional=True, example=100.0, high=100000.0,
                               why="a sample every 1000 s at least; at most the control rate, itself at most 100 kHz")
    latency: float = entry(0.0, "float", "age of a measurement when the controller gets it (whole control ticks)", "s",
                           low=0.0, high=10.0)

    def __post_init__(self):
        fields.check(self, "sensing")
        for group in ("position", "attitude", "velocity", "rate"):
            _check_vector(f"sensing.{group}_bias", getattr(self, f"{group}_bias"))

    @property
    def enabled(self) -> bool:
        noisy = any(getattr(self, f"{g}_noise") > 0 or any(getattr(self, f"{g}_bias"))
                    for g in ("position", "attitude", "velocity", "rate"))
        return noisy or self.rate is not None or self.latency > 0


OBSERVER_SOURCES = ("full", "observer")


@dataclasses.dataclass(frozen=True)
class ObserverConfig:
    """What the law acts on (``[observer]``, :mod:`mjquad.control.observer`): every state as sensed
    (``full``, the thesis), or the position only, with position and velocity estimated onboard from
    the sensed position, the sensed attitude and the vehicle's own thrust (``observer``; gains from
    the LMI of :mod:`mjquad.design.observer`). Off by default."""

    state_source: str = entry("full", "str", "the law's state: every state as sensed, or position only with an "
                              "observer's estimates", choices=OBSERVER_SOURCES)
    decay: float = entry(2.0, "float", "the observer error's guaranteed decay rate (every pole Re s < -decay)", "1/s",
                         low=0.0, open_low=True, high=1000.0)
    bandwidth: float = entry(10.0, "float", "the fastest observer pole (Re s > -bandwidth): bounds the gain and the "
                             "noise it passes; above decay, at most a tenth of control_rate", "1/s",
                             low=0.0, open_low=True, high=10000.0)
    initial_error: tuple = entry(_ZERO3, "floats", "the position estimate's error at t = 0, every vehicle (the "
                                 "velocity estimate starts at rest)", "m", low=-1000.0, high=1000.0, why='a kilometre off is no estimate')

    def __post_init__(self):
        fields.check(self, "observer")
        _check_vector("observer.initial_error", self.initial_error)
        if not self.bandwidth > self.decay:
            raise ConfigError(f"observer.bandwidth = {self.bandwidth!r}: expected a rate above observer.decay = "
                              f"{self.decay!r} 1/s")

    @property
    def enabled(self) -> bool:
        return self.state_source == "observer"


@dataclasses.dataclass(frozen=True)
class FlightStackConfig:
    """An onboard flight stack between the law and the vehicle (``[flight_stack]``,
    :mod:`mjquad.control.flight`): each vehicle's law, on its neighbours' delayed states, then
    gives its own stack setpoints at ``outer_rate``, and the stack tracks them at ``rate`` on the
    vehicle's own sensed state, through the allocation (the wrench, or the mixer and the rotor
    limits). ``none`` (default): the law's wrench goes to the vehicle, as in the thesis."""

    kind: str = entry("none", "str", "no stack (the law's wrench); Lee's geometric SE(3) controller with the "
                      "vehicle's published gains (the Crazyflie firmware's controller_lee.c, RotorPy's for the "
                      "Hummingbird); the firmware's Mellinger controller (controller_mellinger.c, Crazyflie only); or the "
                      "firmware's PID cascade (position_controller_pid.c and attitude_pid_controller.c, its position "
                      "and velocity loops at 100 Hz, Crazyflie only)",
                      choices=FLIGHT_STACKS)
    rate: float = entry(500.0, "float", "the stack's update rate (the Crazyflie firmware's attitude rate); divides "
                        "control_rate", "Hz", low=1.0, high=MAX_PHYSICS_RATE,
                        why="an attitude loop slower than a hertz cannot hold a multirotor level")
    outer_rate: float = entry(50.0, "float", "how often the law sends new setpoints; divides control_rate, at most "
                              "rate", "Hz", low=0.01, high=MAX_PHYSICS_RATE,
                              why="a setpoint a hundred seconds old steers nothing")
    position_gain: tuple | None = entry(None, "floats", "K_p per axis (x, y, z); unset: the vehicle's published "
                                        "gains", "1/s^2", optional=True, example=(9.0, 9.0, 9.0), low=0.0, open_low=True, high=1e4,
                                        why="a position loop above 100 rad/s outruns any attitude loop")
    velocity_gain: tuple | None = entry(None, "floats", "K_v per axis; unset: the vehicle's published gains", "1/s",
                                        optional=True, example=(7.0, 7.0, 7.0), low=0.0, high=1e3,
                                        why="as position_gain")
    velocity_feedforward: bool = entry(True, "bool", "the pid stack adds its velocity setpoint (the vehicle's own "
                                       "velocity, sent with the law's position offset) to its position loop's velocity "
                                       "command, so that the law's acceleration demand is realised; false: the "
                                       "firmware's position mode, which drops it (its velocity loop then damps the "
                                       "demand)")
    setpoints: str = entry("demand", "str", "what the stack tracks: the law's acceleration demand on the vehicle's "
                           "sensed state, sent as the position offset the stack's position loop turns into that "
                           "demand (demand); or an onboard reference, a double integrator that the law flies on its "
                           "own rows instead of the sensed ones and the stack tracks with its own stiffness, so that "
                           "gusts are rejected by the stack, not by the delayed consensus (reference)",
                           choices=("demand", "reference"))
    integral_gain: tuple | None = entry(None, "floats", "K_i per axis (the position integral); unset: the vehicle's "
                                        "published gains", "1/s^3", optional=True, example=(5.0, 5.0, 5.0), low=0.0,
                                        high=1e5, why="as position_gain")

    def __post_init__(self):
        fields.check(self, "flight_stack")
        for key in ("position_gain", "velocity_gain", "integral_gain"):
            if getattr(self, key) is not None:
                _check_vector(f"flight_stack.{key}", getattr(self, key))

    @property
    def enabled(self) -> bool:
        return self.kind != "none"


@dataclasses.dataclass(frozen=True)
class MismatchConfig:
    """The plant differs from the controller's nominal vehicle (``[mismatch]``): relative mass and
    inertia errors and a centre-of-mass offset, the same for every vehicle plus a per-vehicle spread
    drawn from the scenario's seed (its own child stream), and a payload at the centre of mass. The
    controller keeps the nominal mass and inertia. Off by default."""

    mass: float = entry(0.0, "float", "relative mass error (0.05: 5 % heavier)", "", low=-0.9, high=10.0)
    inertia: tuple = entry(_ZERO3, "floats", "relative errors of Ixx, Iyy, Izz", low=-0.9, high=10.0, why="from a tenth to eleven times the model's, as mismatch.mass")
    com_offset: tuple = entry(_ZERO3, "floats", "centre-of-mass offset from the thrust axis, body frame", "m", low=-1.0, high=1.0, why="a metre is outside any multirotor's airframe")
    spread: float = entry(0.0, "float", "per-vehicle relative standard deviation of mass and inertia", "", low=0.0,
                          high=0.3)
    com_spread: float = entry(0.0, "float", "per-vehicle standard deviation of the centre-of-mass offset", "m", low=0.0,
                              high=0.1)
    payload: float = entry(0.0, "float", "extra point mass at the centre of mass", "kg", low=0.0, high=100.0, why="200 times the Hummingbird's mass")

    def __post_init__(self):
        fields.check(self, "mismatch")
        _check_vector("mismatch.inertia", self.inertia)
        _check_vector("mismatch.com_offset", self.com_offset)
        if min(self.inertia) <= -0.9 or max(self.inertia) > 10.0:
            raise ConfigError(f"mismatch.inertia = {list(self.inertia)!r}: expected 3 relative errors in (-0.9, 10]")
        if max(abs(x) for x in self.com_offset) > 0.1:
            raise ConfigError(f"mismatch.com_offset = {list(self.com_offset)!r}: expected 3 numbers in [-0.1, 0.1] m")

    @property
    def enabled(self) -> bool:
        return bool(self.mass or any(self.inertia) or any(self.com_offset) or self.spread or self.com_spread
                    or self.payload)


_TOPOLOGY_DOC = ("catalog a-k (Figs 5.1-5.3), ring:N (Fig 5.10), rgg:N:R (links within R m on the sphere-5.6 "
                 "layout), an adjacency file, or a [topology] table")
_GAINS_DOC = "a gain preset, 'designed', 'k2=a,b;k4=a,b,c,d', or a [gains] table"


@dataclasses.dataclass(frozen=True)
class Scenario:
    """Everything a run needs; each key's description is its :func:`fields.entry`.

    ``topology``: a catalog name (``a``-``k``, ``ring:N``), an adjacency file path, or an inline
    :class:`GraphConfig`. ``gains``: a gain preset (``thesis-f-0.5``), ``designed`` (Theorem 1 at
    the delay), explicit ``k2=a,b;k4=a,b,c,d``, or a :class:`GainsConfig`.
    """

    name: str = entry("custom", "str", "names the default result directory mjquad-out/<name>")
    topology: "str | GraphConfig" = entry("f", "any", _TOPOLOGY_DOC)
    gains: "str | GainsConfig" = entry("thesis-f-0.5", "any", _GAINS_DOC)
    network: NetworkConfig = entry(kind="table", doc="the delayed-message layer", factory=NetworkConfig)
    fleet: FleetConfig = entry(kind="table", doc="the vehicles", factory=FleetConfig)
    initial: InitialConfig = entry(kind="table", doc="initial conditions", factory=InitialConfig)
    leader: LeaderConfig = entry(kind="table", doc="the leader's motion", factory=LeaderConfig)
    aero: AeroConfig = entry(kind="table", doc="aerodynamics (off: the thesis)", factory=AeroConfig)
    wind: WindConfig = entry(kind="table", doc="wind and turbulence (off: the thesis)", factory=WindConfig)
    sensing: SensingConfig = entry(kind="table", doc="measurement noise, rate, latency (off: the thesis)",
                                   factory=SensingConfig)
    mismatch: MismatchConfig = entry(kind="table", doc="plant vs nominal vehicle (off: the thesis)",
                                     factory=MismatchConfig)
    observer: ObserverConfig = entry(kind="table", doc="position-only measurement and an onboard observer "
                                     "(off: every state sensed, the thesis)", factory=ObserverConfig)
    flight_stack: FlightStackConfig = entry(kind="table", doc="an onboard flight stack tracking the law's setpoints "
                                            "(none: the law's wrench, the thesis)", factory=FlightStackConfig)
    duration: float = entry(120.0, "float", "simulated time (at most 1e9 s, about 32 years: beyond it the tick "
                            "times k / control_rate lose their exactness; the pre-flight check refuses what memory "
                            "cannot hold and shows the wall time of a long run)", "s", low=0.0, open_low=True, high=MAX_DURATION)
    physics_rate: float = entry(1000.0, "float", "physics steps per second (at most 100 kHz: a finer MuJoCo step gains "
                                "nothing for these vehicles, whose fastest motion takes milliseconds, and costs a step "
                                "per 10 us simulated)", "Hz", low=1.0, high=MAX_PHYSICS_RATE,
                                why="at least a step a second: a multirotor's attitude moves in milliseconds")
    control_rate: float = entry(1000.0, "float", "control ticks per second; divides physics_rate (at most 100 kHz, "
                                "the physics bound: a tick runs at least one physics step)", "Hz",
                                low=1.0, high=MAX_PHYSICS_RATE,
                                why="at least a tick a second: a multirotor's attitude moves in milliseconds")
    record_rate: float = entry(100.0, "float", "recorded samples per second; divides control_rate", "Hz",
                               low=1e-3, high=100000.0,
                               why="a sample every 1000 s at least; at most the control rate, itself at most 100 kHz")
    # why a key: RK4 (the presets, golden numbers) costs four model evaluations a step; Euler one
    integrator: str = entry("RK4", "str", "MuJoCo's integrator (the thesis presets: RK4)",
                            choices=("RK4", "Euler", "implicit", "implicitfast"))
    cutoff: float = entry(0.1, "float", "consensus cutoff for t_c", "m", low=0.0, open_low=True, high=1000.0, why='a run stops when the consensus error passes 1000 m')
    gravity: float = entry(9.8, "float", "gravity; the thesis uses 9.8 (erratum 6)", "m/s^2", low=0.1, high=100.0,
                           why="from a small moon's (the Moon's is 1.62 m/s^2) to ten Earth gravities")
    plant: str = entry("mujoco", "str", "the plant: rigid bodies (mujoco) or the thesis model (3.24) (reference)",
                       choices=_registry_names("mjquad.vehicles.registry", "PLANTS"))
    seed: int = entry(0, "int", "the run's one RNG seed (delay frequencies, random delays, losses)", low=0, high=2**63 - 1, why="TOML's integers are 64-bit")
    # its options: a [controller] table of name and the law's own keys (controller_options)
    controller: str = entry("thesis", "str", "the control law every follower flies",
                            choices=_registry_names("mjquad.control.registry", "CONTROLLERS"))
    formation: FormationConfig = entry(kind="table", doc="formation offsets from the leader", factory=FormationConfig)
    safety: SafetyConfig = entry(kind="table", doc="collision avoidance on delayed information", factory=SafetyConfig)
    faults: tuple = entry((), "tables", "the fault schedule: [[faults]] tables of time, kind, until, links or agent, "
                          "silence (mjquad run --fault KIND@TIME[:UNTIL[:TARGETS[:SILENCE]]])", item=FaultConfig)
    # the controller's options, (key, value) pairs of a [controller] table (keys at their defaults dropped)
    controller_options: tuple = ()

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"name = {self.name!r}: expected a non-empty string")
        topo = _check_topology_spec(self.topology)
        _check_gains_spec(self.gains)
        self._check_sizes(topo)
        fields.check(self, "")
        self.fleet.check_hover(self.gravity)
        _require_divides("control_rate", self.control_rate, "physics_rate", self.physics_rate)
        _require_divides("record_rate", self.record_rate, "control_rate", self.control_rate)
        if self.network.message_rate is not None:
            _require_divides("network.message_rate", self.network.message_rate, "control_rate", self.control_rate)
        if self.sensing.rate is not None:
            _require_divides("sensing.rate", self.sensing.rate, "control_rate", self.control_rate)
        if self.observer.enabled and self.observer.bandwidth > 0.1 * self.control_rate:
            raise ConfigError(f"observer.bandwidth = {self.observer.bandwidth!r}: expected at most a tenth of "
                              f"control_rate ({0.1 * self.control_rate:g} 1/s): the observer is stepped once a tick")
        if self.safety.mode != "off":
            _require_divides("safety.update_rate", self.safety.update_rate, "control_rate", self.control_rate)
        delay = self.network.delay.build()
        if hasattr(delay, "check_covers"):  # a trace (or a user's model) too short for the run
            delay.check_covers(self.duration)
        if self.faults:
            self.fault_schedule(topo)
        self.network.switching.build(topo, self.duration, self.seed)  # sub-graphs of the topology
        object.__setattr__(self, "controller_options", controller_params(self.controller, self.controller_options))
        opts = self.controller_settings()
        if hasattr(opts, "check_rate"):  # options stepped once a control tick
            opts.check_rate(self.control_rate)
        if getattr(opts, "station_pole", 0.0) and self.leader.motion != "physical":
            raise ConfigError(f"controller.station_pole = {opts.station_pole:g}: station-keeping needs a physical "
                              f"leader; leader.motion = {self.leader.motion!r} prescribes its motion")
        if self.flight_stack.enabled:
            self._check_stack(opts)

    def _check_stack(self, opts) -> None:
        """What a flight stack flies with: its rates against the tick, and none of the law's terms
        written for the torque-level chains (they would be dropped in the setpoint form)."""
        from mjquad.control.flight import check_rates, check_vehicle

        fs = self.flight_stack
        check_rates(fs.rate, fs.outer_rate, self.control_rate, fs.kind)
        check_vehicle(fs.kind, self.fleet.vehicle)
        if fs.kind != "pid" and not fs.velocity_feedforward:
            raise ConfigError(f"flight_stack.velocity_feedforward = false with kind = {fs.kind!r}: a geometric stack "
                              "always tracks its velocity setpoint; only kind = 'pid' can drop it")
        for key in ("position_gain", "velocity_gain", "integral_gain"):
            if fs.kind == "pid" and getattr(fs, key) is not None:
                raise ConfigError(f"flight_stack.{key} with kind = 'pid': the pid stack flies the firmware's own PIDs "
                                  "(not a geometric stack's K_p, K_v, K_i); unset it or use kind = 'se3'")
        refused = (("leader.motion", self.leader.motion != "physical", "a virtual leader's feedforward is a chain "
                    "input, not a setpoint"),
                   ("safety.mode", self.safety.mode != "off", "the safety filter corrects the torque-level law"),
                   ("controller", bool(getattr(opts, "active", False)), "the options act on the torque-level chains"),
                   ("formation.frame", self.formation.active and self.formation.frame == "leader",
                    "a turning formation's feedforward is a chain input"))
        for key, on, why in refused:
            if on:
                raise ConfigError(f"flight_stack.kind = {fs.kind!r} with {key} set: not flown together yet ({why}); "
                                  f"set flight_stack.kind = 'none' or unset {key}")

    def controller_settings(self):
        """The controller's options (its ``Options`` dataclass built from ``controller_options``), or
        None for a controller without options."""
        cls = controller_options_class(self.controller)
        return None if cls is None else cls(**dict(self.controller_options))

    def fault_schedule(self, topo=None):
        """The :class:`mjquad.network.faults.Schedule` of ``faults`` on the topology's channels."""
        from mjquad.network import faults

        topo = topo if topo is not None else build_topology(self.topology)
        return faults.resolve([f.fault() for f in self.faults], topo.receivers, topo.senders, topo.n_agents,
                              self.duration, n_rotors=4 if self.fleet.actuation == "rotors" else 0)

    def _check_sizes(self, topo) -> None:
        """Per-agent and per-channel arrays against the topology's N agents and E channels."""
        self.initial.arrays(topo.n_agents)
        if self.formation.offsets is not None:
            from mjquad.control.formation import check_offsets

            check_offsets(self.formation.offsets, topo.n_agents)
        f = self.network.delay.frequencies
        if self.network.delay.model == "sine" and f is not None and len(f) != topo.n_channels:
            raise ConfigError(
                f"network.delay.frequencies: {len(f)} values; the topology has {topo.n_channels} channels"
            )

    @property
    def physics_dt(self) -> float:
        return 1.0 / self.physics_rate

    @property
    def steps_per_control(self) -> int:
        return int(round(self.physics_rate / self.control_rate))

    @property
    def controls_per_record(self) -> int:
        return int(round(self.control_rate / self.record_rate))

    def with_delay(self, tau: float) -> "Scenario":
        """The same scenario with a different actual delay (the gains are unchanged)."""
        delay = dataclasses.replace(self.network.delay, tau=tau)
        return dataclasses.replace(self, network=dataclasses.replace(self.network, delay=delay))


def _require_divides(name: str, rate: float, of_name: str, of_rate: float) -> None:
    ratio = of_rate / rate
    if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-9:
        raise ConfigError(
            f"{name} = {rate:g} Hz: must divide {of_name} = {of_rate:g} Hz by a whole number"
        )
