"""Typed, validated description of a run, and the built-in presets.

A :class:`Scenario` is a tree of frozen dataclasses; every value is checked when it is built, and
errors name the key path (``network.delay.tau``), the value and what is accepted.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjquad.errors import ConfigError, require_finite, require_nonnegative, require_positive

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
        from mjquad import network as nw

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
        from mjquad import network as nw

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
        from mjquad import trajectory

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
            pos = np.asarray(self.positions, dtype=float)
            if pos.ndim != 2 or pos.shape[1] != 3 or not np.all(np.isfinite(pos)):
                raise ConfigError(f"initial.positions: shape {pos.shape}; expected N rows of 3 finite numbers")
            if self.euler_deg is not None:
                e = np.asarray(self.euler_deg, dtype=float)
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
class Scenario:
    """Everything a run needs.

    Attributes:
        name: preset or file name.
        topology: a catalog name (``a``-``k``, ``ring:N``) or an adjacency file path.
        gains: a gain preset (``thesis-f-0.5``), ``designed`` (Theorem 1 at the delay), or explicit.
        duration: simulated time [s].
        physics_rate, control_rate, record_rate: [Hz]; control must divide physics, record control.
        cutoff: consensus cutoff for t_c [m].
        gravity: [m/s^2] (the thesis uses 9.8).
        plant: ``mujoco`` (rigid bodies) or ``reference`` (the thesis model (3.24)).
        seed: the run's one RNG seed.
    """

    name: str = "custom"
    topology: str = "f"
    gains: str = "thesis-f-0.5"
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
