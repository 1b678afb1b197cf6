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


@dataclasses.dataclass(frozen=True)
class DelayConfig:
    """Per-channel delay. ``model="constant"``: every channel delays by ``tau`` [s]."""

    model: str = "constant"
    tau: float = 0.5

    def __post_init__(self):
        if self.model != "constant":
            raise ConfigError(f"network.delay.model = {self.model!r}: expected one of constant")
        require_nonnegative("network.delay.tau", self.tau, "s")


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """The delayed-message layer: delay model and the history before t = 0 (``hold`` or ``zero``)."""

    delay: DelayConfig = dataclasses.field(default_factory=DelayConfig)
    initial_history: str = "hold"

    def __post_init__(self):
        if self.initial_history not in ("hold", "zero"):
            raise ConfigError(f"network.initial_history = {self.initial_history!r}: expected hold or zero")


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
