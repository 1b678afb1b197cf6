"""The built-in scenarios: the thesis's runs, by name (``mjquad scenario list``)."""

from __future__ import annotations

from mjquad.core.errors import ConfigError
from mjquad.scenario.schema import DelayConfig, FleetConfig, FormationConfig, InitialConfig, LeaderConfig, NetworkConfig, Scenario
from mjquad.scenario.schema import AeroConfig, FaultConfig, MismatchConfig, RadioConfig, SafetyConfig, SensingConfig, WindConfig
from mjquad.scenario.schema import FlightStackConfig, LossConfig

# RotorS hummingbird.xacro's motor time constants (up, down) [s]; the asset's rotor actuators and
# its motor_tau_down numeric hold the same values (tests/test_rotors.py checks they agree).
HUMMINGBIRD_MOTOR_TAU = (0.0125, 0.025)
CRAZYFLIE_MOTOR_TAU = 0.05  # s: the lower end of the 0.05-0.14 s measured (assets/crazyflie2/README.md)

# The realistic effects in thesis-f-realistic: the Hummingbird's aerodynamics (asset README), a
# 2 m/s wind with light Dryden turbulence (sigma_w = 0.5 m/s at 10 m), motion-capture / IMU grade
# sensing (5 mm, 0.5 deg, 2 cm/s, 0.01 rad/s at 100 Hz, 10 ms old; scenario/realism.EFFECTS' values)
# and a 5 % inertia mismatch. No mass or centre-of-mass mismatch: the thesis's physical leader has
# no position feedback (local gains l2[0] = l4[0] = 0), so a heavier plant sinks it at a constant
# rate (5 % heavier: 0.05 g = 0.49 m/s, on the floor in 4 s) and a CoM offset drives it sideways (5 mm:
# about 5 m/s); the ladder (mjquad ablate) shows that rung on its own.
REALISTIC_EFFECTS = dict(
    aero=AeroConfig(rotor_drag=True, body_drag=True, ground_effect=True, downwash=True),
    wind=WindConfig(mean=(2.0, 0.0, 0.0), sigma=0.5),
    sensing=SensingConfig(position_noise=0.005, attitude_noise=0.0087, velocity_noise=0.02, rate_noise=0.01,
                          rate=100.0, latency=0.01),
    mismatch=MismatchConfig(inertia=(0.05, 0.05, 0.05)),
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
    # Beyond the thesis: thesis-f on the real Hummingbird: four rotors through the mixer,
    # each limited to [0, f_max] (6.00 N), with RotorS's motor lag. The aerodynamics, wind,
    # sensing and model mismatch join this preset as they are added.
    "thesis-f-realistic": Scenario(
        name="thesis-f-realistic",
        topology="f",
        gains="thesis-f-0.5",
        network=NetworkConfig(DelayConfig(tau=0.5)),
        fleet=FleetConfig(actuation="rotors", actuator_limits=True, motor_tau=HUMMINGBIRD_MOTOR_TAU[0],
                          motor_tau_down=HUMMINGBIRD_MOTOR_TAU[1]),
        initial=InitialConfig(preset="table-5.1"),
        duration=120.0,
        cutoff=0.1,
        **REALISTIC_EFFECTS,
    ),
    # thesis-f at the Crazyflie's scale: Table 5.1's positions and the cutoff divided by 10 (metres,
    # not tens of metres), its rotors limited to 0.149 N each, with a 0.05 s motor lag. The gains
    # are thesis-f's: the law's chains (5.2)-(5.4) are the same for any mass and inertia (the torque
    # map cancels them), so the delay margin is the same, and at a tenth of the distances the
    # linear law asks a tenth of the accelerations and tilts; the lag (0.05 s against a 0.5 s delay
    # and closed-loop poles slower than 3 rad/s) and the thrust margin are checked by the run.
    "crazyflie-f": Scenario(
        name="crazyflie-f",
        topology="f",
        gains="thesis-f-0.5",
        network=NetworkConfig(DelayConfig(tau=0.5)),
        fleet=FleetConfig(vehicle="crazyflie2", actuation="rotors", actuator_limits=True,
                          motor_tau=CRAZYFLIE_MOTOR_TAU),
        initial=InitialConfig(preset=None, positions=((0.0, 0.0, 0.0), (1.0, 0.0, 1.0), (0.0, 1.0, 1.0), (0.0, -1.0, 1.0)),
                              euler_deg=((0.0, 0.0, 0.0), (0.0, 0.0, 60.0), (0.0, 0.0, 90.0), (0.0, 0.0, 120.0))),
        duration=120.0,
        cutoff=0.01,
    ),
    # Network faults (not thesis runs). Agent 3 of topology f hears agents 1 and 2 only.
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
# Formations, physical collisions and delay-aware avoidance (vehicle contacts on).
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
# The law's options for real vehicles (mjquad.control.options), on the torque-level chains: the
# leader holds its station (its zero poles moved to -1.5/s, with integral action), the followers
# add a small consensus integral, and every vehicle cancels its force and torque disturbances with
# extended-state observers (5 and 15 rad/s). In thesis-f-realistic's turbulence they leave the v
# 0.2-0.4 m from its slots (docs/vehicles.md): the delayed consensus is what rejects the gusts.
REALISTIC_PI_OPTIONS = (("disturbance_bandwidth", (5.0, 15.0)), ("integral_gain", (0.05, 0.05)),
                        ("station_integral", (0.3, 2.0)), ("station_pole", 1.5))
# thesis-f-realistic flown as real fleets fly it: each vehicle's law, at 50 Hz on its neighbours'
# delayed states, flies an onboard reference (flight_stack.setpoints = "reference") that Lee's
# SE(3) controller (RotorPy's Hummingbird gains) tracks at 500 Hz on the vehicle's own sensed
# state, through the rotor limits and motor lag. Station-keeping: the leader's stack holds it at
# its station; integral action: the stack's position integral (K_i 2, 2, 4 1/s^3; RotorPy's
# gains have none), which takes out the mean wind, a mass error and a centre-of-mass offset. The
# gusts are rejected by each vehicle's own stack, not by the delayed consensus. The followers keep
# a v 2 m behind the leader instead of meeting it: in consensus on one point each vehicle would
# hover in another's downwash (the rung "aero" of the ladder), which no law flies out of.
PRESETS["thesis-f-realistic-pi"] = Scenario(
    name="thesis-f-realistic-pi", topology="f", gains="thesis-f-0.5", network=NetworkConfig(DelayConfig(tau=0.5)),
    fleet=PRESETS["thesis-f-realistic"].fleet, initial=InitialConfig(preset="table-5.1"),
    formation=FormationConfig(shape="v", spacing=2.0, yaw=180.0), duration=120.0, cutoff=0.1,
    flight_stack=FlightStackConfig(kind="se3", rate=500.0, outer_rate=50.0, setpoints="reference",
                                   integral_gain=(2.0, 2.0, 4.0)),
    **REALISTIC_EFFECTS,
)
# A Crazyflie 2.x fleet as real ones fly: the consensus law as a 50 Hz outer loop on each vehicle,
# on its neighbours' states over a 50 Hz radio (0.5 s delay, 5 % of the packets lost), giving
# position setpoints to the firmware's Lee controller at its 500 Hz attitude rate, which tracks them
# on the vehicle's own sensed state (motion-capture noise), through the rotor limits and motor lag, in a 1.1 m/s wind with turbulence and drag, in a
# v of 0.5 m behind the leader (out of each other's downwash). The cutoff (0.1 m) is above what
# the turbulence and the noise leave (about 3 cm).
PRESETS["crazyflie-swarm"] = Scenario(
    name="crazyflie-swarm", topology="f", gains="thesis-f-0.5",
    network=NetworkConfig(DelayConfig(tau=0.5), semantics="packet", message_rate=50.0,
                          loss=LossConfig(model="bernoulli", p=0.05)),
    fleet=PRESETS["crazyflie-f"].fleet, initial=PRESETS["crazyflie-f"].initial,
    aero=AeroConfig(rotor_drag=True, body_drag=True, downwash=True), wind=WindConfig(mean=(1.0, 0.5, 0.0), sigma=0.2),
    sensing=SensingConfig(position_noise=0.001, attitude_noise=0.002, velocity_noise=0.01, rate_noise=0.01),
    formation=FormationConfig(shape="v", spacing=0.5, yaw=180.0),
    flight_stack=FlightStackConfig(kind="se3", rate=500.0, outer_rate=50.0), duration=120.0, cutoff=0.1,
)
DEFAULT_PRESET = "thesis-f"


def preset(name: str) -> Scenario:
    """A built-in scenario by name."""
    if name not in PRESETS:
        raise ConfigError(f"scenario {name!r}: unknown preset; expected one of {', '.join(PRESETS)}")
    return PRESETS[name]
