"""The built-in scenarios: the thesis's runs, by name (``mjquad scenario list``)."""

from __future__ import annotations

from mjquad.core.errors import ConfigError
from mjquad.scenario.schema import DelayConfig, InitialConfig, LeaderConfig, NetworkConfig, Scenario
from mjquad.scenario.schema import FleetConfig, FormationConfig, SafetyConfig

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
# Issue 11: formations, physical collisions and delay-aware avoidance (vehicle contacts on).
PRESETS.update({
    # thesis-f in a V of 2 m spacing, opening towards +x (yaw 180 deg), so that each follower's slot
    # lies on its own side of the leader: no two paths cross (closest approach 2.0 m).
    "formation-v": Scenario(
        name="formation-v", topology="f", gains="thesis-f-0.5", network=NetworkConfig(DelayConfig(tau=0.5)),
        initial=InitialConfig(preset="table-5.1"), fleet=FleetConfig(vehicle_contacts=True),
        formation=FormationConfig(shape="v", spacing=2.0, yaw=180.0), duration=120.0, cutoff=0.1,
    ),
    # 6.4's helix flown in a circle of 3 m radius turning with the leader's velocity. Table 5.5's
    # tau = 0.1 s gains need minutes (thesis-helix runs 600 s); Table 6.1's gains, designed at
    # tau = 0.1 s, settle in about 23 s.
    "formation-helix": Scenario(
        name="formation-helix", topology="e", gains="thesis-tv-e", network=NetworkConfig(DelayConfig(tau=0.1)),
        initial=InitialConfig(preset="sphere-5.6"), leader=LeaderConfig(motion="helix"),
        fleet=FleetConfig(vehicle_contacts=True), formation=FormationConfig(shape="circle", spacing=3.0, frame="leader"),
        duration=120.0, cutoff=0.1,
    ),
    # thesis-f without offsets, contacts on, the delay-aware filter keeping D = twice the rotor-tip
    # radius (0.54 m for the Hummingbird) between centres.
    "rendezvous-avoid": Scenario(
        name="rendezvous-avoid", topology="f", gains="thesis-f-0.5", network=NetworkConfig(DelayConfig(tau=0.5)),
        initial=InitialConfig(preset="table-5.1"), fleet=FleetConfig(vehicle_contacts=True),
        safety=SafetyConfig(mode="delay-aware"), duration=120.0, cutoff=0.1,
    ),
})
DEFAULT_PRESET = "thesis-f"


def preset(name: str) -> Scenario:
    """A built-in scenario by name."""
    if name not in PRESETS:
        raise ConfigError(f"scenario {name!r}: unknown preset; expected one of {', '.join(PRESETS)}")
    return PRESETS[name]
