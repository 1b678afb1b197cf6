"""Typed, validated description of a run, and the built-in presets.

A :class:`Scenario` is a tree of frozen dataclasses; every value is checked when it is built, and
errors name the key path (``network.delay.tau``), the value and what is accepted.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from mjquad.core.errors import ConfigError, require_finite, require_positive

PLANTS = ("mujoco", "reference")
INITIAL_PRESETS = ("table-5.1", "sphere-5.6")


DELAY_MODELS = ("constant", "sine", "random", "trace")
LOSS_MODELS = ("none", "bernoulli", "gilbert")
LEADER_MOTIONS = ("physical", "waypoints", "helix")


@dataclasses.dataclass(frozen=True)
class DelayConfig:
    """Per-channel delay [s].

    ``constant``: ``tau`` on every channel. ``sine``: ``tau + bound sin(2 pi f_ij t)``, with
    ``frequencies`` per channel [Hz] or drawn from ``frequency_range``. ``random``: ``tau + delta``,
    ``|delta| <= bound``, redrawn ``rate`` times a second and held. ``trace``: rows of
    ``time, delay`` from the CSV file ``trace``, each channel offset by up to ``spread`` seconds.
    """

    model: str = "constant"
    tau: float = 0.5
    bound: float = 0.0
    frequencies: tuple | None = None
    frequency_range: tuple = (0.1, 1.0)
    rate: float = 10.0
    trace: str | None = None
    spread: float = 0.0

    def __post_init__(self):
        if self.model not in DELAY_MODELS:
            raise ConfigError(f"network.delay.model = {self.model!r}: expected one of {', '.join(DELAY_MODELS)}")
        if self.model == "trace" and not self.trace:
            raise ConfigError("network.delay.trace: missing; the trace model needs a CSV file of time, delay")
        self.build()  # validates every parameter now, with its key path

    def build(self):
        """The :class:`mjquad.network.DelayModel` this describes."""
        from mjquad.network import delays as nw

        if self.model == "constant":
            return nw.ConstantDelay(self.tau)
        if self.model == "sine":
            return nw.SinusoidalDelay(self.tau, self.bound, self.frequencies, tuple(self.frequency_range))
        if self.model == "random":
            return nw.RandomDelay(self.tau, self.bound, self.rate)
        return nw.TraceDelay.from_csv(self.trace, self.spread, self.tau)


@dataclasses.dataclass(frozen=True)
class LossConfig:
    """Message loss: ``none``; ``bernoulli`` with probability ``p``; or ``gilbert`` (Gilbert-Elliott
    bursts: transition probabilities ``p_gb``, ``p_bg`` per message, loss ``loss_good``/``loss_bad``)."""

    model: str = "none"
    p: float = 0.0
    p_gb: float = 0.0
    p_bg: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0

    def __post_init__(self):
        if self.model not in LOSS_MODELS:
            raise ConfigError(f"network.loss.model = {self.model!r}: expected one of {', '.join(LOSS_MODELS)}")
        self.build()

    def build(self):
        from mjquad.network import loss as nw

        if self.model == "none":
            return None
        if self.model == "bernoulli":
            return nw.BernoulliLoss(self.p)
        return nw.GilbertElliottLoss(self.p_gb, self.p_bg, self.loss_good, self.loss_bad)

    @classmethod
    def bursty(cls, rate: float, burst: float) -> "LossConfig":
        """Gilbert-Elliott with stationary loss ``rate`` and mean burst length ``burst`` messages."""
        require_finite("network.loss.p", rate)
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
class NetworkConfig:
    """The delayed-message layer: delay and loss models, semantics (``signal`` or ``packet``),
    packet rate [Hz] (``None``: the control rate) and the history before t = 0 (``hold``/``zero``)."""

    delay: DelayConfig = dataclasses.field(default_factory=DelayConfig)
    loss: LossConfig = dataclasses.field(default_factory=LossConfig)
    semantics: str = "signal"
    message_rate: float | None = None
    initial_history: str = "hold"

    def __post_init__(self):
        if self.initial_history not in ("hold", "zero"):
            raise ConfigError(f"network.initial_history = {self.initial_history!r}: expected hold or zero")
        if self.semantics not in ("signal", "packet"):
            raise ConfigError(f"network.semantics = {self.semantics!r}: expected signal or packet")
        if self.loss.model != "none" and self.semantics != "packet":
            raise ConfigError("network.loss needs network.semantics = 'packet': a continuous signal has no packets to lose")
        if self.message_rate is not None:
            require_positive("network.message_rate", self.message_rate, "Hz")


@dataclasses.dataclass(frozen=True)
class LeaderConfig:
    """``physical``: agent 0 flies the law with no neighbours. ``waypoints``: a virtual stationary
    leader jumping every ``dwell`` s through ``waypoints`` [m]. ``helix``: (6.1) with ``radius`` [m],
    ``period`` [s], ``climb`` [m/s]."""

    motion: str = "physical"
    waypoints: tuple = ((0.0, 0.0, 20.0), (20.0, 0.0, 20.0), (20.0, 20.0, 20.0), (0.0, 20.0, 20.0))
    dwell: float = 30.0
    radius: float = 10.0
    period: float = 60.0
    climb: float = 0.1

    def __post_init__(self):
        if self.motion not in LEADER_MOTIONS:
            raise ConfigError(f"leader.motion = {self.motion!r}: expected one of {', '.join(LEADER_MOTIONS)}")
        self.build(9.8)

    def build(self, g: float):
        """The :class:`mjquad.trajectory.LeaderMotion`, or None for a physical leader."""
        from mjquad.control import leaders as trajectory

        if self.motion == "waypoints":
            return trajectory.Waypoints(tuple(map(tuple, self.waypoints)), self.dwell)
        if self.motion == "helix":
            return trajectory.Helix(self.radius, self.period, self.climb, g)
        return None


@dataclasses.dataclass(frozen=True)
class FleetConfig:
    """Vehicle options: rotor limits, vehicle-vehicle contacts, torque map, erratum-1 switch."""

    actuator_limits: bool = False
    vehicle_contacts: bool = False
    torque_map: str = "exact"
    derivative_source: str = "delayed"

    def __post_init__(self):
        for key in ("actuator_limits", "vehicle_contacts"):
            if not isinstance(getattr(self, key), bool):
                raise ConfigError(f"fleet.{key} = {getattr(self, key)!r}: expected true or false")
        if self.torque_map not in ("exact", "thesis"):
            raise ConfigError(f"fleet.torque_map = {self.torque_map!r}: expected exact or thesis")
        if self.derivative_source not in ("delayed", "current"):
            raise ConfigError(f"fleet.derivative_source = {self.derivative_source!r}: expected delayed or current")


def _rows(key: str, value) -> np.ndarray:
    """A matrix of numbers from nested rows; ConfigError for ragged rows or non-numbers."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{key}: expected rows of 3 numbers of equal length") from None


@dataclasses.dataclass(frozen=True)
class InitialConfig:
    """Initial conditions: a named thesis set, or explicit positions [m] and Euler angles [deg].

    ``table-5.1``: 4 agents of Table 5.1. ``sphere-5.6``: the leader at the origin and N - 1
    followers on a circle of radius 10 m at 10 m altitude ((5.6) with rho = 10 sqrt 2, 45 deg).
    """

    preset: str | None = "table-5.1"
    positions: tuple | None = None
    euler_deg: tuple | None = None

    def __post_init__(self):
        if self.preset is None:
            if self.positions is None:
                raise ConfigError("initial.positions: missing; give initial.preset or explicit positions")
            pos = _rows("initial.positions", self.positions)
            if pos.ndim != 2 or pos.shape[1] != 3 or not np.all(np.isfinite(pos)):
                raise ConfigError(f"initial.positions: shape {pos.shape}; expected N rows of 3 finite numbers")
            if self.euler_deg is not None:
                e = _rows("initial.euler_deg", self.euler_deg)
                if e.shape != pos.shape or not np.all(np.isfinite(e)):
                    raise ConfigError(f"initial.euler_deg: shape {e.shape}; expected {pos.shape} finite numbers")
        elif self.preset not in INITIAL_PRESETS:
            raise ConfigError(f"initial.preset = {self.preset!r}: expected one of {', '.join(INITIAL_PRESETS)}")

    def arrays(self, n_agents: int) -> tuple[np.ndarray, np.ndarray]:
        """(positions (N,3) [m], euler (N,3) [rad] roll, pitch, yaw)."""
        if self.preset == "table-5.1":
            if n_agents != 4:
                raise ConfigError(f"initial.preset = 'table-5.1' needs 4 agents; the topology has {n_agents}")
            pos = np.array([[0, 0, 0], [10, 0, 10], [0, 10, 10], [0, -10, 10]], dtype=float)
            eul = np.radians([[0, 0, 0], [0, 0, 60], [0, 0, 90], [0, 0, 120]])
            return pos, eul
        if self.preset == "sphere-5.6":
            rho, polar = 10.0 * math.sqrt(2.0), math.radians(45.0)
            i = np.arange(1, n_agents)
            az = np.radians(360.0 / (n_agents - 1) * i)
            pos = np.zeros((n_agents, 3))
            pos[1:] = np.stack(
                [rho * math.sin(polar) * np.cos(az), rho * math.sin(polar) * np.sin(az), np.full(i.size, rho * math.cos(polar))],
                axis=-1,
            )
            return pos, np.zeros((n_agents, 3))
        pos = np.asarray(self.positions, dtype=float)
        if pos.shape[0] != n_agents:
            raise ConfigError(f"initial.positions: {pos.shape[0]} rows; the topology has {n_agents} agents")
        eul = np.zeros_like(pos) if self.euler_deg is None else np.radians(np.asarray(self.euler_deg, dtype=float))
        return pos, eul


@dataclasses.dataclass(frozen=True)
class GraphConfig:
    """An inline communication graph: ``adjacency[i][j] > 0`` when agent ``i`` receives from
    agent ``j`` (0-based, agent 0 the leader, whose row is all zeros). A TOML ``[topology]`` table
    gives either ``adjacency`` or ``agents`` and ``edges`` (``[receiver, sender]`` or
    ``[receiver, sender, weight]``, 0-based)."""

    name: str = "inline"
    adjacency: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "adjacency", _as_tuple(self.adjacency))
        self.build()  # validates: square, leader row empty, every follower reached

    def build(self):
        """The :class:`mjquad.topology.Topology` this describes."""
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


@dataclasses.dataclass(frozen=True)
class GainsConfig:
    """Gains as a TOML ``[gains]`` table: exactly one of ``preset`` (a name of
    :data:`mjquad.gains.PRESETS`), explicit ``k2``/``k4`` (with optional ``l2``, ``l4``, ``yaw_pd``;
    default the thesis's local gains), or ``designed = true`` (Theorem ``theorem`` at ``tau`` [s],
    default the scenario's nominal delay, with ``theta``, Theorem 2's ``gamma`` and ``s``, and
    ``method`` = auto, decomposed or full)."""

    preset: str | None = None
    k2: tuple | None = None
    k4: tuple | None = None
    l2: tuple | None = None
    l4: tuple | None = None
    yaw_pd: tuple | None = None
    designed: bool = False
    theorem: int = 1
    tau: float | None = None
    theta: tuple | None = None
    gamma: float | None = None
    s: float | None = None
    method: str = "auto"

    def __post_init__(self):
        forms = [self.preset is not None, self.k2 is not None or self.k4 is not None, self.designed]
        if sum(forms) != 1:
            raise ConfigError("gains: give exactly one of preset, k2 and k4, or designed = true")
        if self.designed:
            self._check_design()
        elif self.preset is None:
            self.build(None, 0.0)  # explicit: lengths and finiteness now
        elif self.preset not in _gain_presets():
            raise ConfigError(f"gains.preset = {self.preset!r}: expected one of {', '.join(_gain_presets())}")

    def _check_design(self):
        if self.theorem not in (1, 2) or isinstance(self.theorem, bool):
            raise ConfigError(f"gains.theorem = {self.theorem!r}: expected 1 (constant delay) or 2 (time-varying)")
        if self.tau is not None:
            require_positive("gains.tau", self.tau, "s")
        if self.theorem == 2 and (self.gamma is None or self.s is None):
            raise ConfigError("gains.gamma, gains.s: missing; Theorem 2 needs both (e.g. gamma = 0.01, s = 0.18)")
        if self.method not in ("auto", "decomposed", "full"):
            raise ConfigError(f"gains.method = {self.method!r}: expected auto, decomposed or full")
        if self.theta is not None and (len(self.theta) != 5 or not all(math.isfinite(x) and x > 0 for x in self.theta)):
            raise ConfigError(f"gains.theta = {list(self.theta)!r}: expected 5 numbers > 0")

    def build(self, topo, tau: float):
        """The :class:`mjquad.gains.Gains`; ``tau`` [s] is the scenario's nominal delay."""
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


def _gain_presets():
    from mjquad.control.gains import PRESETS as GAIN_PRESETS

    return GAIN_PRESETS


def _as_tuple(x):
    """Lists (TOML arrays) to tuples, recursively, so that configs compare and hash."""
    if isinstance(x, (list, tuple)):
        return tuple(_as_tuple(v) for v in x)
    return x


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
    """The :class:`mjquad.topology.Topology` of a scenario's ``topology`` (string or table)."""
    if isinstance(spec, GraphConfig):
        return spec.build()
    from mjquad.network import topology

    return topology.resolve(spec)


def build_gains(sc: "Scenario", topo=None):
    """The :class:`mjquad.gains.Gains` of a scenario (``designed`` solves the LMI: cvxpy)."""
    topo = topo if topo is not None else build_topology(sc.topology)
    if isinstance(sc.gains, GainsConfig):
        return sc.gains.build(topo, sc.network.delay.tau)
    if sc.gains == "designed":
        from mjquad.design import lmi as design

        return design.design_gains(topo, sc.network.delay.tau)
    from mjquad.control.gains import parse_gains

    return parse_gains(sc.gains)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """Everything a run needs.

    Attributes:
        name: preset or file name.
        topology: a catalog name (``a``-``k``, ``ring:N``), an adjacency file path, or an inline
            :class:`GraphConfig` (a TOML ``[topology]`` table).
        gains: a gain preset (``thesis-f-0.5``), ``designed`` (Theorem 1 at the delay), explicit
            ``k2=a,b;k4=a,b,c,d``, or a :class:`GainsConfig` (a TOML ``[gains]`` table).
        duration: simulated time [s].
        physics_rate, control_rate, record_rate: [Hz]; control must divide physics, record control.
        cutoff: consensus cutoff for t_c [m].
        gravity: [m/s^2] (the thesis uses 9.8).
        plant: ``mujoco`` (rigid bodies) or ``reference`` (the thesis model (3.24)).
        seed: the run's one RNG seed.
    """

    name: str = "custom"
    topology: "str | GraphConfig" = "f"
    gains: "str | GainsConfig" = "thesis-f-0.5"
    network: NetworkConfig = dataclasses.field(default_factory=NetworkConfig)
    fleet: FleetConfig = dataclasses.field(default_factory=FleetConfig)
    initial: InitialConfig = dataclasses.field(default_factory=InitialConfig)
    leader: LeaderConfig = dataclasses.field(default_factory=LeaderConfig)
    duration: float = 120.0
    physics_rate: float = 1000.0
    control_rate: float = 1000.0
    record_rate: float = 100.0
    cutoff: float = 0.1
    gravity: float = 9.8
    plant: str = "mujoco"
    seed: int = 0

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"name = {self.name!r}: expected a non-empty string")
        topo = _check_topology_spec(self.topology)
        _check_gains_spec(self.gains)
        self._check_sizes(topo)
        require_positive("duration", self.duration, "s")
        for key in ("physics_rate", "control_rate", "record_rate"):
            require_positive(key, getattr(self, key), "Hz")
        _require_divides("control_rate", self.control_rate, "physics_rate", self.physics_rate)
        _require_divides("record_rate", self.record_rate, "control_rate", self.control_rate)
        require_positive("cutoff", self.cutoff, "m")
        require_positive("gravity", self.gravity, "m/s^2")
        if self.plant not in PLANTS:
            raise ConfigError(f"plant = {self.plant!r}: expected one of {', '.join(PLANTS)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ConfigError(f"seed = {self.seed!r}: expected an integer >= 0")
        if self.network.message_rate is not None:
            _require_divides("network.message_rate", self.network.message_rate, "control_rate", self.control_rate)
        if self.network.delay.model == "trace":
            self.network.delay.build().check_covers(self.duration)

    def _check_sizes(self, topo) -> None:
        """Per-agent and per-channel arrays against the topology's N agents and E channels."""
        self.initial.arrays(topo.n_agents)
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


PRESETS: dict[str, Scenario] = {
    "thesis-f": Scenario(
        name="thesis-f",
        topology="f",
        gains="thesis-f-0.5",
        network=NetworkConfig(DelayConfig(tau=0.5)),
        initial=InitialConfig(preset="table-5.1"),
        duration=120.0,
        cutoff=0.1,
    ),
    "thesis-tv-sine": Scenario(
        name="thesis-tv-sine",
        topology="e",
        gains="thesis-tv-e",
        network=NetworkConfig(DelayConfig(model="sine", tau=0.1, bound=0.01)),
        initial=InitialConfig(preset="sphere-5.6"),
        duration=100.0,
        cutoff=0.1,
    ),
    "thesis-tv-random": Scenario(
        name="thesis-tv-random",
        topology="e",
        gains="thesis-tv-e",
        network=NetworkConfig(DelayConfig(model="random", tau=0.1, bound=0.05, rate=10.0)),
        initial=InitialConfig(preset="sphere-5.6"),
        duration=100.0,
        cutoff=0.1,
    ),
    "thesis-waypoints": Scenario(
        name="thesis-waypoints",
        topology="e",
        gains="thesis-tv-e",
        network=NetworkConfig(DelayConfig(model="sine", tau=0.1, bound=0.01)),
        initial=InitialConfig(preset="sphere-5.6"),
        leader=LeaderConfig(motion="waypoints"),
        duration=120.0,
        cutoff=0.1,
    ),
    "thesis-helix": Scenario(
        name="thesis-helix",
        topology="e",
        gains="thesis-e-0.1",
        network=NetworkConfig(DelayConfig(model="constant", tau=0.1)),
        initial=InitialConfig(preset="sphere-5.6"),
        leader=LeaderConfig(motion="helix"),
        # Table 5.5's tau = 0.1 s gains are slow in x and y: the closed loop's slowest root is
        # -0.0058 1/s (a 174 s time constant), so the followers need minutes to join the helix.
        duration=600.0,
        cutoff=0.1,
    ),
    "thesis-ring6": Scenario(
        name="thesis-ring6",
        topology="ring:6",
        gains="thesis-ring6-0.3",
        network=NetworkConfig(DelayConfig(tau=0.3)),
        initial=InitialConfig(preset="sphere-5.6"),
        duration=200.0,
        cutoff=0.5,
    ),
}
DEFAULT_PRESET = "thesis-f"


def preset(name: str) -> Scenario:
    """A built-in scenario by name."""
    if name not in PRESETS:
        raise ConfigError(f"scenario {name!r}: unknown preset; expected one of {', '.join(PRESETS)}")
    return PRESETS[name]


# --------------------------------------------------------------------------- TOML files
SCENARIO_SCHEMA = "mjquad.scenario/1"

# Schema of a scenario file: section path -> {key: (kind, unit or accepted values)}. Kinds:
# str, float, int, bool, floats (a list of numbers), matrix (a list of rows of numbers), table.
_NUM = ("float", "")
_SCHEMA: dict[str, dict[str, tuple[str, str]]] = {
    "": {
        "schema": ("str", SCENARIO_SCHEMA), "base": ("str", "a preset name"), "name": ("str", ""),
        "topology": ("topology", ""), "gains": ("gains", ""), "duration": ("float", "s"),
        "physics_rate": ("float", "Hz"), "control_rate": ("float", "Hz"), "record_rate": ("float", "Hz"),
        "cutoff": ("float", "m"), "gravity": ("float", "m/s^2"), "plant": ("str", ", ".join(PLANTS)),
        "seed": ("int", ">= 0"), "network": ("table", ""), "fleet": ("table", ""), "initial": ("table", ""),
        "leader": ("table", ""),
    },
    "network": {"delay": ("table", ""), "loss": ("table", ""), "semantics": ("str", "signal or packet"),
                "message_rate": ("float", "Hz"), "initial_history": ("str", "hold or zero")},
    "network.delay": {"model": ("str", ", ".join(DELAY_MODELS)), "tau": ("float", "s"), "bound": ("float", "s"),
                      "frequencies": ("floats", "Hz"), "frequency_range": ("floats", "Hz"), "rate": ("float", "Hz"),
                      "trace": ("str", "a CSV file"), "spread": ("float", "s")},
    "network.loss": {"model": ("str", ", ".join(LOSS_MODELS)), "p": _NUM, "p_gb": _NUM, "p_bg": _NUM,
                     "loss_good": _NUM, "loss_bad": _NUM},
    "fleet": {"actuator_limits": ("bool", ""), "vehicle_contacts": ("bool", ""),
              "torque_map": ("str", "exact or thesis"), "derivative_source": ("str", "delayed or current")},
    "initial": {"preset": ("str", ", ".join(INITIAL_PRESETS)), "positions": ("matrix", "m"),
                "euler_deg": ("matrix", "deg")},
    "leader": {"motion": ("str", ", ".join(LEADER_MOTIONS)), "waypoints": ("matrix", "m"), "dwell": ("float", "s"),
               "radius": ("float", "m"), "period": ("float", "s"), "climb": ("float", "m/s")},
    "topology": {"name": ("str", ""), "adjacency": ("matrix", ""), "agents": ("int", ">= 2"), "edges": ("matrix", "")},
    "gains": {"preset": ("str", "a gain preset"), "k2": ("floats", ""), "k4": ("floats", ""), "l2": ("floats", ""),
              "l4": ("floats", ""), "yaw_pd": ("floats", ""), "designed": ("bool", ""), "theorem": ("int", "1 or 2"),
              "tau": ("float", "s"), "theta": ("floats", ""), "gamma": _NUM, "s": _NUM, "method": ("str", "")},
}
_REQUIRED = ("topology", "gains", "duration", "network.delay.model", "network.delay.tau", "initial")


def _key(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(path: str, v, unit: str) -> float:
    if not _is_number(v):
        raise ConfigError(f"{path} = {v!r}: expected a number{(' [' + unit + ']') if unit else ''}")
    return require_finite(path, v)


def _numbers(path: str, v, unit: str) -> tuple:
    if not isinstance(v, list):
        raise ConfigError(f"{path} = {v!r}: expected a list of numbers{(' [' + unit + ']') if unit else ''}")
    return tuple(_number(f"{path}[{k}]", x, unit) for k, x in enumerate(v))


def _value(path: str, v, kind: str, unit: str):
    """A TOML value checked against its kind; returns the Python value configs hold."""
    if kind == "str":
        if not isinstance(v, str):
            raise ConfigError(f"{path} = {v!r}: expected a string{(' (' + unit + ')') if unit else ''}")
        return v
    if kind == "bool":
        if not isinstance(v, bool):
            raise ConfigError(f"{path} = {v!r}: expected true or false")
        return v
    if kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{path} = {v!r}: expected an integer{(' ' + unit) if unit else ''}")
        return v
    if kind == "float":
        return _number(path, v, unit)
    if kind == "floats":
        return _numbers(path, v, unit)
    if kind == "matrix":
        if not isinstance(v, list) or not all(isinstance(r, list) for r in v):
            raise ConfigError(f"{path} = {v!r}: expected a list of rows of numbers, e.g. [[0, 0, 0], [10, 0, 10]]")
        return tuple(_numbers(f"{path}[{k}]", r, unit) for k, r in enumerate(v))
    if kind == "table":
        if not isinstance(v, dict):
            raise ConfigError(f"{path} = {v!r}: expected a table [{path}]")
        return v
    raise AssertionError(kind)


def _section(data: dict, section: str) -> dict:
    """The checked values of one table (unknown keys and wrong types raise)."""
    schema = _SCHEMA[section]
    out = {}
    for key, v in data.items():
        path = _key(section, key)
        if key not in schema:
            raise ConfigError(f"{path}: unknown key; expected one of {', '.join(schema)}")
        kind, unit = schema[key]
        out[key] = v if kind in ("topology", "gains") else _value(path, v, kind, unit)
    return out


def _has(data: dict, path: str) -> bool:
    node = data
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _check_required(data: dict) -> None:
    for path in _REQUIRED:
        if not _has(data, path):
            raise ConfigError(f"{path}: missing; a scenario file without 'base' needs {', '.join(_REQUIRED)} "
                              "(start from 'mjquad scenario show thesis-f')")
    delay = data["network"]["delay"]
    model = delay["model"]
    need = {"sine": "bound", "random": "bound", "trace": "trace"}.get(model)
    if need and need not in delay:
        raise ConfigError(f"network.delay.{need}: missing; the {model} delay model needs it")


def _topology_of(v, base_dir: Path | None):
    if isinstance(v, str):
        return _relative(v, base_dir) if v not in _catalog() and not v.startswith("ring:") else v
    t = _section(_value("topology", v, "table", ""), "topology")
    name = t.get("name", "inline")
    if "adjacency" in t:
        if "edges" in t or "agents" in t:
            raise ConfigError("topology: give either adjacency or agents and edges, not both")
        return GraphConfig(name, t["adjacency"])
    if "edges" not in t or "agents" not in t:
        raise ConfigError("topology.edges: missing; a [topology] table needs adjacency, or agents and edges")
    return GraphConfig.from_edges(t["agents"], t["edges"], name)


def _catalog() -> tuple:
    from mjquad.network.topology import CATALOG_CASES

    return CATALOG_CASES


def _gains_of(v):
    if isinstance(v, str):
        return v
    g = _section(_value("gains", v, "table", ""), "gains")
    cfg = GainsConfig(**g)
    if cfg.preset is not None:
        return cfg.preset  # the same object a preset scenario holds
    if cfg == GainsConfig(designed=True):
        return "designed"
    return cfg


def _relative(path: str, base_dir: Path | None) -> str:
    p = Path(path)
    return str(base_dir / p) if base_dir is not None and not p.is_absolute() else path


def _table(v, section: str) -> dict:
    return _section(_value(section, v, "table", ""), section)


def from_dict(data: dict, base_dir: Path | None = None) -> Scenario:
    """A :class:`Scenario` from parsed TOML (relative file paths are taken from ``base_dir``)."""
    top = _section(data, "")
    if "schema" in top and top["schema"] != SCENARIO_SCHEMA:
        raise ConfigError(f"schema = {top['schema']!r}: expected {SCENARIO_SCHEMA!r}")
    if "base" in top:
        if top["base"] not in PRESETS:
            raise ConfigError(f"base = {top['base']!r}: expected a preset: {', '.join(PRESETS)}")
        base = PRESETS[top["base"]]
    else:
        _check_required(data)
        base = Scenario(name="custom")
    net = _table(top.get("network", {}), "network")
    delay = dataclasses.replace(base.network.delay, **_delay_values(net.pop("delay", {}), base_dir))
    loss = dataclasses.replace(base.network.loss, **_table(net.pop("loss", {}), "network.loss"))
    changes = {k: v for k, v in top.items() if k not in ("schema", "base", "network", "fleet", "initial", "leader")}
    if "topology" in changes:
        changes["topology"] = _topology_of(changes["topology"], base_dir)
    if "gains" in changes:
        changes["gains"] = _gains_of(changes["gains"])
    changes["network"] = NetworkConfig(delay, loss, **{**_network_defaults(base.network), **net})
    for name, cls in (("fleet", FleetConfig), ("initial", InitialConfig), ("leader", LeaderConfig)):
        vals = _table(top.get(name, {}), name)
        if name == "initial" and "positions" in vals and "preset" not in vals:
            vals["preset"] = None
        changes[name] = dataclasses.replace(getattr(base, name), **vals)
    return dataclasses.replace(base, **changes)


def _delay_values(d, base_dir: Path | None) -> dict:
    vals = _table(d, "network.delay")
    if "trace" in vals:
        vals["trace"] = _relative(vals["trace"], base_dir)
    return vals


def _network_defaults(nc: NetworkConfig) -> dict:
    return {"semantics": nc.semantics, "message_rate": nc.message_rate, "initial_history": nc.initial_history}


def read_text(path: str | Path, what: str = "scenario file") -> str:
    """A file's UTF-8 text, or a one-line ConfigError (missing, unreadable, not UTF-8, empty)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{what} {str(p)!r}: not found") from None
    except OSError as exc:
        raise ConfigError(f"{what} {str(p)!r}: cannot be read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {str(p)!r}: not UTF-8 text (byte {raw[exc.start]:#04x} at offset {exc.start})") from None
    if not text.strip():
        raise ConfigError(f"{what} {str(p)!r}: empty; expected a TOML scenario (start from 'mjquad scenario show thesis-f')")
    return text


def load_toml(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file (see ``mjquad scenario show``)."""
    import tomllib

    text = read_text(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"scenario file {str(path)!r}: invalid TOML: {exc}") from None
    return from_dict(data, Path(path).resolve().parent)


def _lit(v) -> str:
    """A TOML literal: floats by repr (exact round trip), strings JSON-escaped, lists inline."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        x = float(v)
        if not math.isfinite(x):
            raise ConfigError(f"value {x!r}: TOML scenario files hold finite numbers only")
        return repr(x)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_lit(x) for x in v) + "]"
    raise ConfigError(f"value {v!r}: cannot be written to a scenario file")


def _line(key: str, value, comment: str, example=None) -> str:
    """``key = value  # comment``; a None value is written commented out (with ``example``)."""
    if value is None:
        shown = "" if example is None else f" = {_lit(example)}"
        return f"# {key}{shown}  # {comment}" if shown else f"# {key}: {comment}"
    return f"{key} = {_lit(value)}  # {comment}" if comment else f"{key} = {_lit(value)}"


def _toml_topology(spec) -> list[str]:
    if isinstance(spec, GraphConfig):
        return ["", "[topology]  # inline graph: adjacency[i][j] > 0 when agent i receives from agent j (0 = leader)",
                _line("name", spec.name, ""), "adjacency = [",
                *[f"  {_lit(row)}," for row in spec.adjacency], "]"]
    return [_line("topology", spec, "catalog a-k (Figs 5.1-5.3), ring:N (Fig 5.10), an adjacency file, or a [topology] table")]


def _toml_gains(spec, resolved=None) -> list[str]:
    out = ["", "[gains]  # exactly one of: preset; k2 and k4 (+ l2, l4, yaw_pd); designed = true"]
    if isinstance(spec, str) and spec in _gain_presets():
        out.append(_line("preset", spec, ", ".join(_gain_presets())))
    elif isinstance(spec, str) and spec != "designed":
        from mjquad.control.gains import parse_gains

        g = parse_gains(spec)
        out += [_line("k2", g.k2, "network gain, z chain"), _line("k4", g.k4, "network gain, x and y chains")]
    else:
        cfg = GainsConfig(designed=True) if spec == "designed" else spec
        out += _toml_gains_table(cfg)
    if resolved is not None and not (isinstance(spec, str) and spec in _gain_presets()):
        out += [f"# resolved: k2 = {_lit(resolved.k2)}, k4 = {_lit(resolved.k4)}"]
    return out


def _toml_gains_table(cfg: GainsConfig) -> list[str]:
    if cfg.preset is not None:
        return [_line("preset", cfg.preset, "")]
    if not cfg.designed:
        return [_line("k2", cfg.k2, "network gain, z chain"), _line("k4", cfg.k4, "network gain, x and y chains"),
                _line("l2", cfg.l2, "local gain, z chain; unset: the thesis's [0, -1]", (0.0, -1.0)),
                _line("l4", cfg.l4, "local gain, x and y; unset: [0, -6, -11, -6]", (0.0, -6.0, -11.0, -6.0)),
                _line("yaw_pd", cfg.yaw_pd, "yaw PD (kp, kd); unset: [4, 4]", (4.0, 4.0))]
    return [_line("designed", True, "LMI design when the run starts (cvxpy + Clarabel)"),
            _line("theorem", cfg.theorem, "1: constant delay (4.11); 2: time-varying (4.19)"),
            _line("tau", cfg.tau, "design delay [s]; unset: network.delay.tau", 0.5),
            _line("theta", cfg.theta, "theta_1..theta_5 of the LMI; unset: all 1", (1.0, 1.0, 1.0, 1.0, 1.0)),
            _line("gamma", cfg.gamma, "Theorem 2 only", 0.01), _line("s", cfg.s, "Theorem 2 only", 0.18),
            _line("method", cfg.method, "auto, decomposed (extreme eigenvalues of L) or full (4.18)")]


def _toml_network(nc: NetworkConfig) -> list[str]:
    d, ls = nc.delay, nc.loss
    return [
        "", "[network]  # the delayed-message layer",
        _line("semantics", nc.semantics, "signal (continuous, interpolated) or packet (sampled, lossy)"),
        _line("message_rate", nc.message_rate, "packet rate [Hz], must divide control_rate; unset: the control rate", 100.0),
        _line("initial_history", nc.initial_history, "before t = 0: hold the initial state, or zero (Simulink, erratum 4)"),
        "", "[network.delay]",
        _line("model", d.model, ", ".join(DELAY_MODELS)),
        _line("tau", d.tau, "nominal delay [s] (constant: every channel; own state always)"),
        _line("bound", d.bound, "sine amplitude / random half-width d [s], <= tau"),
        _line("frequencies", d.frequencies, "sine: one frequency per channel [Hz]; unset: drawn from frequency_range", (0.5,)),
        _line("frequency_range", d.frequency_range, "sine: [low, high] [Hz] the frequencies are drawn from"),
        _line("rate", d.rate, "random: redraws per second [Hz], held in between"),
        _line("trace", d.trace, "trace: CSV file of time [s], delay [s] rows", "delays.csv"),
        _line("spread", d.spread, "trace: each channel starts up to this far into the trace [s]"),
        "", "[network.loss]  # needs semantics = \"packet\"",
        _line("model", ls.model, ", ".join(LOSS_MODELS)),
        _line("p", ls.p, "bernoulli: loss probability per message"),
        _line("p_gb", ls.p_gb, "gilbert: good -> bad transition probability per message"),
        _line("p_bg", ls.p_bg, "gilbert: bad -> good transition probability per message"),
        _line("loss_good", ls.loss_good, "gilbert: loss probability in the good state"),
        _line("loss_bad", ls.loss_bad, "gilbert: loss probability in the bad state"),
    ]


def _toml_vehicles(sc: Scenario) -> list[str]:
    f, ini, ld = sc.fleet, sc.initial, sc.leader
    return [
        "", "[fleet]",
        _line("actuator_limits", f.actuator_limits, "realistic rotor limits (the thesis runs unlimited)"),
        _line("vehicle_contacts", f.vehicle_contacts, "vehicle-vehicle collisions (the thesis ignores them, erratum 5)"),
        _line("torque_map", f.torque_map, "exact rigid-body map, or thesis (3.13) as printed (erratum 2)"),
        _line("derivative_source", f.derivative_source, "delayed, or current angles as Appendix A.3 (erratum 1)"),
        "", "[initial]  # a preset, or explicit positions [m] (and euler_deg [deg]) per agent, leader first",
        _line("preset", ini.preset, ", ".join(INITIAL_PRESETS)),
        _line("positions", ini.positions, "N rows of [x, y, z] [m]", ((0.0, 0.0, 0.0), (10.0, 0.0, 10.0))),
        _line("euler_deg", ini.euler_deg, "N rows of [roll, pitch, yaw] [deg]; unset: level", ((0.0, 0.0, 0.0), (0.0, 0.0, 60.0))),
        "", "[leader]",
        _line("motion", ld.motion, "physical (agent 0 flies the law), waypoints or helix (6.1): virtual"),
        _line("waypoints", ld.waypoints, "waypoints: [x, y, z] [m]"),
        _line("dwell", ld.dwell, "waypoints: time at each [s]"),
        _line("radius", ld.radius, "helix: radius [m]"),
        _line("period", ld.period, "helix: period [s]"),
        _line("climb", ld.climb, "helix: climb rate [m/s]"),
    ]


def to_toml(sc: Scenario, gains=None) -> str:
    """A complete, commented TOML file that :func:`load_toml` reads back into ``sc`` exactly.

    ``gains``: the resolved :class:`mjquad.gains.Gains`, recorded as a comment for designed or
    explicit gains (the file stays the source of truth).
    """
    lines = [
        f"# mjquad scenario: {sc.name}. Every key is written; units in the comments.",
        "# Run it with 'mjquad run FILE.toml'; check it with 'mjquad scenario check FILE.toml'.",
        _line("schema", SCENARIO_SCHEMA, ""),
        _line("name", sc.name, "names the default result directory mjquad-out/<name>"),
        *([] if isinstance(sc.topology, GraphConfig) else _toml_topology(sc.topology)),
        _line("duration", sc.duration, "simulated time [s]"),
        _line("physics_rate", sc.physics_rate, "physics steps per second [Hz]"),
        _line("control_rate", sc.control_rate, "control ticks per second [Hz]; divides physics_rate"),
        _line("record_rate", sc.record_rate, "recorded samples per second [Hz]; divides control_rate"),
        _line("cutoff", sc.cutoff, "consensus cutoff for t_c [m]"),
        _line("gravity", sc.gravity, "[m/s^2]; the thesis uses 9.8 (erratum 6)"),
        _line("plant", sc.plant, "mujoco (rigid bodies) or reference (the thesis model (3.24))"),
        _line("seed", sc.seed, "the run's one RNG seed (delay frequencies, random delays, losses)"),
        *(_toml_topology(sc.topology) if isinstance(sc.topology, GraphConfig) else []),
        *_toml_gains(sc.gains, gains),
        *_toml_network(sc.network),
        *_toml_vehicles(sc),
    ]
    return "\n".join(lines) + "\n"
