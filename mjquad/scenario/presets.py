"""The built-in scenarios: the thesis's runs, by name (``mjquad scenario list``)."""

from __future__ import annotations

from mjquad.core.errors import ConfigError
from mjquad.scenario.schema import (
    DelayConfig, FaultConfig, InitialConfig, LeaderConfig, NetworkConfig, RadioConfig, Scenario,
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
    # Issue 13's network faults (not thesis runs). Agent 3 of topology f hears agents 1 and 2 only.
    "faults-f": Scenario(
        name="faults-f",
        topology="f",
        gains="thesis-f-0.5",
        network=NetworkConfig(DelayConfig(tau=0.5)),
        initial=InitialConfig(preset="table-5.1"),
        duration=120.0,
        cutoff=0.1,
        faults=(FaultConfig(time=5.0, kind="link-down", until=20.0, links=((3.0, 1.0), (3.0, 2.0))),  # 3 cut off
                FaultConfig(time=70.0, kind="motor-failure", agent=2)),  # 2 falls; 1 still relays to 3
    ),
    "radio-f": Scenario(  # agent 3 starts out of range of its senders 1 and 2; joins when 1 closes in
        name="radio-f",
        topology="f",
        gains="thesis-f-0.5",
        network=NetworkConfig(DelayConfig(tau=0.5), radio=RadioConfig(range=12.0)),
        initial=InitialConfig(preset=None, positions=((0.0, 0.0, 0.0), (8.0, 0.0, 4.0), (0.0, 8.0, 4.0),
                                                      (0.0, -11.0, 0.0))),
        duration=90.0,
        cutoff=0.1,
    ),
}
DEFAULT_PRESET = "thesis-f"


def preset(name: str) -> Scenario:
    """A built-in scenario by name."""
    if name not in PRESETS:
        raise ConfigError(f"scenario {name!r}: unknown preset; expected one of {', '.join(PRESETS)}")
    return PRESETS[name]
