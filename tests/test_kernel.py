"""The tick (mjquad.sim.kernel) compiled against the same code uncompiled (MJQUAD_NO_COMPILE=1), and
the xfrc transmission against the site motors: the same run to rounding (numba's code against
Python's, within a stated tolerance), the same bits run after run (one implementation, one
machine), the same accelerations to 1e-9."""

import dataclasses
import json

import mujoco
import numpy as np
import pytest

from mjquad.core.errors import ConfigError
from mjquad.core.rotation import quat_to_matrix
from mjquad.scenario import config as scenario
from mjquad.scenario.schema import FaultConfig, GraphConfig, InitialConfig
from mjquad.sim import kernel
from mjquad.sim import loop as sim
from mjquad.vehicles import fleet as fleet_mod

from conftest import uncompiled


def _short(name: str, duration: float = 2.0, **changes) -> scenario.Scenario:
    return dataclasses.replace(scenario.preset(name), duration=duration, **changes)


def _fleet(sc, **changes):
    return dataclasses.replace(sc, fleet=dataclasses.replace(sc.fleet, **changes))


YAWED = InitialConfig(preset=None, positions=((0.0, 0.0, 1.0), (-3.0, 2.0, 1.0), (-3.0, -2.0, 1.5), (-6.0, 0.0, 1.0)),
                      euler_deg=((0.0, 0.0, 40.0), (0.0, 0.0, 0.0), (0.0, 0.0, 10.0), (0.0, 0.0, -20.0)))
CASES = {
    "thesis-f (whole-period constant delay)": _short("thesis-f"),
    "thesis-tv-sine (interpolated reads)": _short("thesis-tv-sine"),
    "thesis-tv-random (held random delays)": _short("thesis-tv-random"),
    "thesis-ring6": _short("thesis-ring6"),
    "torque_map thesis": _fleet(_short("thesis-f"), torque_map="thesis"),
    "derivative_source current (erratum 1), packets": scenario.override(_fleet(_short("thesis-tv-random"),
                                                                               derivative_source="current"),
                                                                        {"network.semantics": "packet"}),
    "ring:3": dataclasses.replace(_short("thesis-ring6"), topology="ring:3"),
    "rgg:40:6 (14 links each: numpy's pairwise sums)": dataclasses.replace(_short("thesis-ring6", 1.0), topology="rgg:40:6"),
    "physics at 2 kHz, records at 50 Hz": _short("thesis-f", 1.0, physics_rate=2000.0, record_rate=50.0),
    "two agents": dataclasses.replace(_short("thesis-ring6"), topology=GraphConfig(adjacency=((0, 0), (1, 0)))),
    "thesis-helix (virtual leader, feedforward)": _short("thesis-helix"),
    "thesis-waypoints (virtual leader jumping)": dataclasses.replace(
        _short("thesis-waypoints"), leader=dataclasses.replace(scenario.preset("thesis-waypoints").leader, dwell=1.0)),
    "crazyflie-f (rotors, limits, motor lag)": _short("crazyflie-f"),
    "the reference plant (3.24), driven through the Plant protocol": _short("thesis-f", plant="reference"),
    "the reference plant on packets with a virtual leader": scenario.override(_short("thesis-helix", plant="reference"),
                                                                             {"network.semantics": "packet"}),
    # f_max 2.2 N a rotor (hover 1.76 N): about 9 % of the records at a limit, the policy mixing
    "rotors at their limits, yaw-first, spin-up and spin-down lag": _fleet(
        _short("thesis-f"), actuation="rotors", actuator_limits=True, motor_tau=0.02, motor_tau_down=0.04,
        rotor_max_thrust=2.2),
    "rotors at their limits, clipped, instant": _fleet(
        _short("thesis-f"), actuation="rotors", actuator_limits=True, rotor_max_thrust=2.2, allocation="clip"),
    # packets: sent every message period, the newest arrived kept, reordered and lost ones counted
    "packets, held random delays (reordered)": scenario.override(_short("thesis-tv-random"), {"network.semantics": "packet"}),
    "packets at 50 Hz, Bernoulli loss": scenario.override(_short("thesis-tv-random"), {
        "network.semantics": "packet", "network.message_rate": 50.0, "network.loss.model": "bernoulli",
        "network.loss.p": 0.2}),
    "packets, Gilbert-Elliott loss, constant delay": scenario.override(_short("thesis-f"), {
        "network.semantics": "packet", "network.message_rate": 100.0, "network.loss.model": "gilbert",
        "network.loss.p_gb": 0.05, "network.loss.p_bg": 0.3}),
    "packets through queues that overflow": scenario.override(_short("thesis-tv-random"), {
        "network.semantics": "packet", "network.capacity": 2, "network.channel_rate": 600.0}),
    # formations in the world frame: constant offsets; the separation and contact monitors
    "formation-v (offsets, separation and contact monitors)": _short("formation-v"),
    # the safety filter: chunks end at its update ticks, Python computes the correction there
    "rendezvous-avoid (the safety filter on its beacons)": scenario.override(_short("rendezvous-avoid"), {
        "safety.distance": 6.0, "safety.damping": 0.5}),
    "the safety filter on the consensus graph, a virtual leader": scenario.override(_short("thesis-helix"), {
        "safety.mode": "delay-aware", "safety.graph": "consensus", "safety.distance": 30.0}),
    # offsets that turn with a virtual leader: their rows and feedforward a chunk ahead
    "formation-helix (offsets turning with a virtual leader)": _short("formation-helix"),
    "offsets turning with a virtual leader, random delays": scenario.override(_short("formation-helix"), {
        "network.delay.model": "random", "network.delay.tau": 0.1, "network.delay.bound": 0.05}),
    # agents 2 and 1 collide at 7.323 s: the contact monitor's ticks from Python between chunks
    "vehicle contacts, a collision": _fleet(_short("thesis-f", 8.0), vehicle_contacts=True),
    "mismatch (the plant's inertia, mass and centre of mass off the law's)": scenario.override(_short("thesis-f"), {
        "mismatch.inertia": [0.05, 0.05, 0.05], "mismatch.mass": 0.05, "mismatch.com_offset": [0.005, 0.005, 0.0], "mismatch.spread": 0.02}),
    # the channel gate: updated from Python at its instants, its masks on the delivered rows
    "faults: links down (dropped, held), an outage, a motor failure": dataclasses.replace(_short("thesis-f", 3.0), faults=(
        FaultConfig(time=0.5, kind="link-down", until=1.2, links=((3.0, 1.0), (3.0, 2.0))),
        FaultConfig(time=0.8, kind="link-down", until=1.25, links=((2.0, 0.0),), silence="hold"),
        FaultConfig(time=1.3, kind="outage", until=1.6), FaultConfig(time=1.7, kind="leader-loss", until=2.2),
        FaultConfig(time=2.1, kind="motor-failure", agent=2))),
    "faults with interpolated delays": dataclasses.replace(_short("thesis-tv-sine"), faults=(
        FaultConfig(time=0.4, kind="link-down", until=1.1, links=((3.0, 1.0),), silence="hold"),
        FaultConfig(time=1.0, kind="motor-failure", agent=3))),
    "a single rotor's failure": dataclasses.replace(_fleet(_short("crazyflie-f"), motor_tau_down=0.08), faults=(
        FaultConfig(time=1.0, kind="motor-failure", agent=1, rotor=2),)),
    # a gated packet network: a silent channel sends nothing (blocked, not dropped), its messages in
    # flight are lost with it, its row is the receiver's own or the last one it carried
    "faults on packets: links down (dropped, held), an outage": scenario.override(dataclasses.replace(
        _short("thesis-tv-random", 3.0), faults=(
            FaultConfig(time=0.5, kind="link-down", until=1.2, links=((2.0, 1.0), (3.0, 2.0))),
            FaultConfig(time=0.8, kind="link-down", until=1.25, links=((1.0, 0.0),), silence="hold"),
            FaultConfig(time=1.3, kind="outage", until=1.6), FaultConfig(time=2.1, kind="motor-failure", agent=2))), {
        "network.semantics": "packet", "network.message_rate": 100.0, "network.loss.model": "bernoulli",
        "network.loss.p": 0.1}),
    "radio range on packets through queues": scenario.override(dataclasses.replace(scenario.preset("radio-f"), duration=6.0), {
        "network.radio.range": 11.3, "network.semantics": "packet", "network.capacity": 2, "network.channel_rate": 600.0}),
    # agents 1 and 3 start 11.2 m apart against a 12 m range: the channel goes out and in
    "radio range": scenario.override(dataclasses.replace(scenario.preset("radio-f"), duration=6.0), {
        "network.radio.range": 11.3}),
    # sensing: the law and the network fly the sensors' samples, the record keeps the truth
    "sensing: noise, 100 Hz samples, 10 ms latency": scenario.override(_short("thesis-f"), {
        "sensing.position_noise": 0.005, "sensing.attitude_noise": 0.0087, "sensing.velocity_noise": 0.02,
        "sensing.rate_noise": 0.01, "sensing.rate": 100.0, "sensing.latency": 0.01}),
    "sensing: biases, every tick, interpolated delays, rotors": scenario.override(_short("crazyflie-f"), {
        "sensing.position_bias": [0.01, 0.0, -0.02], "sensing.attitude_bias": [0.01, -0.02, 0.05],
        "sensing.rate_bias": [0.0, 0.01, 0.0], "sensing.latency": 0.005, "network.delay.model": "sine"}),
    "sensing with faults and packets off": dataclasses.replace(scenario.override(_short("thesis-tv-random"), {
        "sensing.position_noise": 0.01, "sensing.rate": 250.0}), faults=(
        FaultConfig(time=0.5, kind="link-down", until=1.5, links=((3.0, 1.0),), silence="hold"),)),
    # aerodynamics and wind: the wrench on the free joints from each source of rotor thrusts
    "thesis-f-realistic (rotors, lag, sensing, wind, aerodynamics, mismatch)": _short("thesis-f-realistic"),
    "aerodynamics of site motors at their limits, wind": scenario.override(_short("thesis-f"), {
        "aero.rotor_drag": True, "aero.ground_effect": True, "aero.downwash": True, "aero.body_drag": True,
        "wind.mean": [1.0, 0.5, 0.0], "wind.sigma": 0.3, "fleet.actuator_limits": True}),
    "aerodynamics through xfrc, instant rotors": scenario.override(_short("crazyflie-f"), {
        "aero.rotor_drag": True, "aero.ground_effect": True, "fleet.motor_tau": 0.0}),
    "aerodynamics through xfrc_applied": scenario.override(_short("thesis-f"), {
        "aero.rotor_drag": True, "aero.ground_effect": True, "fleet.transmission": "xfrc"}),
    # stacked 0.5 m apart just above the floor: ground effect and downwash matter
    "ground effect and downwash, stacked near the floor": dataclasses.replace(scenario.override(
        _short("thesis-ring6", 1.0), {"aero.ground_effect": True, "aero.downwash": True}),
        initial=scenario.InitialConfig(preset=None, positions=((0, 0, -1.7), (0.1, 0, -1.2), (0, 0.1, -0.7),
                                                               (-0.1, 0, -0.2), (0, -0.1, 0.3), (0.05, 0.05, 0.8)))),
    "wind alone (recorded, no aerodynamics)": scenario.override(_short("thesis-f"), {
        "wind.mean": [1.0, 0.5, 0.0], "wind.sigma": 0.3}),
    "faults: a sensor freezes, then another with sensing on": dataclasses.replace(scenario.override(
        _short("thesis-tv-sine"), {"sensing.position_noise": 0.01, "sensing.rate": 250.0}), faults=(
        FaultConfig(time=0.3, kind="sensor-freeze", agent=2, until=1.2), FaultConfig(time=0.9, kind="sensor-freeze", agent=1))),
    "faults: a sensor freezes (no sensing)": dataclasses.replace(_short("thesis-f"), faults=(
        FaultConfig(time=0.4, kind="sensor-freeze", agent=3),)),
    # the law flies a position observer's estimates from the sensed positions
    "observer on thesis-f-realistic, the estimate starting off": scenario.override(_short("thesis-f-realistic"), {
        "observer.state_source": "observer", "observer.initial_error": [0.5, -0.3, 0.2]}),
    # the law as an outer loop over each vehicle's flight stack: its setpoints at 50 Hz, the stack at
    # 500 Hz on the sensed state (the thesis inputs are not flown: NaN in the record on both ticks)
    "thesis-f-realistic-pi (se3 stacks flying an onboard reference, integrals)": _short("thesis-f-realistic-pi"),
    "crazyflie-swarm (se3 stacks on packets with loss, wind, drag, downwash)": _short("crazyflie-swarm"),
    "mellinger stacks (torque limits, rate derivative) with a formation": scenario.override(_short("crazyflie-f"), {
        "flight_stack.kind": "mellinger", "formation.shape": "line", "formation.spacing": 0.5}),
    # log-normal shadowing: a uniform draw a channel a tick (the gate's stream, drawn a chunk ahead),
    # a loss where it falls below the probability at the true distance
    "radio shadowing on packets at 100 Hz": scenario.override(_short("radio-f", 3.0), {
        "network.semantics": "packet", "network.message_rate": 100.0, "network.radio.shadowing": 6.0}),
    # offsets turned with a physical leader's heading as its own delayed row delivers it, each tick
    # (the leader starts yawed 40 deg and turns back to 0)
    "formation-v turning with its physical leader, interpolated delays": dataclasses.replace(scenario.override(
        _short("formation-v"), {"formation.frame": "leader", "network.delay.model": "sine", "network.delay.bound": 0.2}),
        initial=YAWED),
    "a turning formation on packets with loss, the safety filter, faults": dataclasses.replace(scenario.override(
        _short("formation-v", 3.0), {"formation.frame": "leader", "network.semantics": "packet", "network.message_rate": 100.0,
                                     "network.loss.model": "bernoulli", "network.loss.p": 0.1, "safety.mode": "delay-aware",
                                     "safety.distance": 1.5}), initial=YAWED,
        faults=(FaultConfig(time=0.5, kind="link-down", until=1.5, links=((3.0, 1.0),), silence="hold"),)),
    "pid stacks (the firmware's cascade, its position loop at 100 Hz) on crazyflie-f": scenario.override(
        _short("crazyflie-f"), {"flight_stack.kind": "pid"}),
    "pid stacks in the firmware's position mode flying an onboard reference, on packets": scenario.override(
        _short("crazyflie-f"), {"flight_stack.kind": "pid", "flight_stack.setpoints": "reference",
                                "flight_stack.velocity_feedforward": False, "network.semantics": "packet"}),
    "se3 stacks at 250 Hz, setpoints at 25 Hz, interpolated delays, site motors": scenario.override(_short("thesis-f"), {
        "flight_stack.kind": "se3", "flight_stack.rate": 250.0, "flight_stack.outer_rate": 25.0,
        "network.delay.model": "sine", "network.delay.bound": 0.2}),
    "se3 stacks with faults: a link down, a motor failure": dataclasses.replace(scenario.override(_short("thesis-f", 3.0), {
        "flight_stack.kind": "se3", "flight_stack.setpoints": "reference"}), faults=(
        FaultConfig(time=0.5, kind="link-down", until=1.2, links=((3.0, 1.0),), silence="hold"),
        FaultConfig(time=2.1, kind="motor-failure", agent=2))),
    # the law's options (control/options.py): their arithmetic one function, compiled here
    "options: station-keeping with its integral, PI consensus, observers, on thesis-f-realistic": scenario.override(
        _short("thesis-f-realistic", 3.0), {"controller.station_pole": 0.5, "controller.station_integral": [0.05, 0.05],
                                           "controller.integral_gain": [0.5, 0.5], "controller.integral_band": 0.05,
                                           "controller.disturbance_bandwidth": [2.0, 5.0]}),
    "options with a formation and the safety filter on packets": scenario.override(_short("formation-v", 3.0), {
        "controller.integral_gain": [0.3, 0.3], "controller.station_pole": 0.3, "safety.mode": "delay-aware",
        "safety.distance": 1.5, "network.semantics": "packet", "network.message_rate": 100.0}),
    "switching graphs": scenario.override(_short("thesis-f", 2.0), {
        "network.switching.mode": "schedule", "network.switching.graphs": ["f", "a", "f"],
        "network.switching.times": [0.0, 0.6, 1.4]}),
}
GATED = [name for name in CASES if name.startswith(("faults", "radio", "switching", "a single rotor", "sensing with faults",
                                                   "se3 stacks with faults")) and "freezes" not in name]
STACKED = [name for name in CASES if "stacks" in name]
SATURATING = ("rotors at their limits, yaw-first, spin-up and spin-down lag", "rotors at their limits, clipped, instant")


# The same code compiled and as Python (numba's LLVM may contract a multiply and an add, or reorder
# nothing else): over these seconds of flight the largest difference measured is below 1e-13
# relative to each array's scale. Stated: 1e-9 of the scale.
REL = 1e-9


def _close(got, want, key):
    """Within REL of ``want``'s scale, NaN where ``want`` is NaN (a stack's record has no thesis inputs)."""
    got, want = np.asarray(got), np.asarray(want)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want), err_msg=key)
    if np.isnan(want).all():
        return
    scale = max(float(np.nanmax(np.abs(want))), 1e-300)
    assert np.nanmax(np.abs(got - want)) <= REL * scale, key


# a case of each kind in the quick suite; every case under -m slow
QUICK_CASES = ("thesis-tv-sine (interpolated reads)", "derivative_source current (erratum 1), packets",
               "crazyflie-f (rotors, limits, motor lag)", "the reference plant (3.24), driven through the Plant protocol",
               "packets through queues that overflow", "rendezvous-avoid (the safety filter on its beacons)",
               "faults: links down (dropped, held), an outage, a motor failure", "radio shadowing on packets at 100 Hz",
               "thesis-f-realistic (rotors, lag, sensing, wind, aerodynamics, mismatch)",
               "observer on thesis-f-realistic, the estimate starting off",
               "crazyflie-swarm (se3 stacks on packets with loss, wind, drag, downwash)",
               "pid stacks (the firmware's cascade, its position loop at 100 Hz) on crazyflie-f",
               "formation-v turning with its physical leader, interpolated delays",
               "options: station-keeping with its integral, PI consensus, observers, on thesis-f-realistic")


@pytest.mark.parametrize("name", [name if name in QUICK_CASES else pytest.param(name, marks=pytest.mark.slow)
                                  for name in CASES])
def test_the_compiled_tick_agrees_with_the_same_code_uncompiled(name, tmp_path):
    sc = CASES[name]
    (a,), b = uncompiled([sc], tmp_path), sim.run(sc)
    assert (a.status, a.status_time, a.reason) == (b.status, b.status_time, b.reason)
    np.testing.assert_array_equal(b.times, a.times)
    for key in ("states", "inputs", "actuators"):
        _close(getattr(b, key), getattr(a, key), key)
    assert set(b.extra) == set(a.extra)
    for key in ("delays", "lost", "saturated"):
        if key in a.extra:
            np.testing.assert_array_equal(b.extra[key], a.extra[key], err_msg=key)
    for key in ("rotor_commands", "rotor_thrusts", "wind", "observer_error"):
        if key in a.extra:
            _close(b.extra[key], a.extra[key], key)
    assert a.meta.get("safety") == b.meta.get("safety")  # the filter's counters
    if "safety filter" in name:  # what is compared happened: corrections on many ticks
        assert a.meta["safety"]["corrected_ticks"] > 500
    if name in SATURATING:  # the mixer's policy is what is compared
        assert a.extra["saturated"].mean() > 0.05
    if name.startswith("radio shadowing"):  # what is compared happened: messages lost to shadowing
        plain = sim.run(scenario.override(sc, {"network.radio.shadowing": 0.0}))
        assert a.channels["dropped"].sum() > plain.channels["dropped"].sum() + 100
    if name.startswith("packets"):  # what is compared happened: messages reordered, lost, queued
        assert a.channels["reordered"].sum() > 0 or a.channels["dropped"].sum() > 0
        assert a.channels["delivered"].sum() > 0
    if name == "packets through queues that overflow":
        assert a.channels["queued"].sum() > 0 and a.channels["overflow"].sum() > 0
    for key, value in a.channels.items():
        np.testing.assert_array_equal(b.channels[key], value, err_msg=key)
    sa, sb = a.summary(), b.summary()
    for key in ("wall_time", "versions"):
        sa.pop(key, None), sb.pop(key, None)
    assert set(sa) == set(sb)
    for key, value in sa.items():
        _same_figures(sb[key], value, key)
    if name in GATED:  # what is compared happened: masks changed, channels blocked
        assert len(sa["events"]) >= 2 and a.channels["blocked"].sum() > 0
    if "freezes" in name:  # a frozen agent flies on stale values; the record keeps its true motion
        assert any(ev["kind"] == "sensor-freeze" for ev in sa["events"])
        after = a.states[np.searchsorted(a.times, 0.5):, 2 if "then another" in name else 3]
        assert np.ptp(after[:, 0:3], axis=0).max() > 1e-3
    if name == "a single rotor's failure":
        after = a.extra["rotor_commands"][np.searchsorted(a.times, 1.01), 1]  # rotor 2 stopped, the others on
        assert after[2] == 0.0 and after.min(initial=1.0, where=np.arange(4) != 2) > 0.05
    if "turning" in name:  # what is compared happened: the turned offsets changed the flight
        world = sim.run(scenario.override(sc, {"formation.frame": "world"}))
        assert np.abs(world.states[-1, :, 0:3] - a.states[-1, :, 0:3]).max() > 1e-2
    if name.startswith("options"):  # what is compared happened: the options changed the flight
        thesis = sim.run(dataclasses.replace(sc, controller_options=()))
        assert np.abs(thesis.states[-1, :, 0:3] - a.states[-1, :, 0:3]).max() > 1e-3
    if name in STACKED:  # what is compared happened: the stacks flew (no thesis inputs), and moved the fleet
        assert np.isnan(a.inputs).all() and np.ptp(a.states[:, 1:, 0:3], axis=0).max() > 0.05
    if name == "vehicle contacts, a collision":  # what is compared happened
        assert sa["status"] == "collided" and sa["contact_events"] >= 1 and sa["collision_events"][0]["impulse"] > 0


def _same_figures(got, want, key):
    """Equal, floats (also inside lists and dicts: contact events) to the stated tolerance."""
    if isinstance(want, float):
        np.testing.assert_allclose(got, want, rtol=REL, atol=1e-12, err_msg=key)
    elif isinstance(want, dict):
        assert set(got) == set(want), key
        for k in want:
            _same_figures(got[k], want[k], f"{key}.{k}")
    elif isinstance(want, list):
        assert len(got) == len(want), key
        for j, (x, y) in enumerate(zip(got, want)):
            _same_figures(x, y, f"{key}[{j}]")
    else:
        assert got == want, key


@pytest.mark.parametrize("name", ["thesis-tv-random (held random delays)", "rgg:40:6 (14 links each: numpy's pairwise sums)"])
def test_the_fused_tick_gives_the_same_bits_run_after_run(name):
    a, b = sim.run(CASES[name]), sim.run(CASES[name])
    for key in ("times", "states", "inputs", "actuators"):
        np.testing.assert_array_equal(getattr(b, key), getattr(a, key), err_msg=key)


def test_the_tick_through_strided_xfrc_rows_agrees_uncompiled(tmp_path):
    """xfrc_applied's vehicle rows are a strided view at six agents (the compiled signature of such a
    view must be found, not only compiled)."""
    sc = _fleet(_short("thesis-ring6"), transmission="xfrc")
    (a,), b = uncompiled([sc], tmp_path), sim.run(sc)
    assert a.status == b.status == "completed"
    for key in ("states", "inputs", "actuators"):
        np.testing.assert_allclose(getattr(b, key), getattr(a, key), rtol=1e-9, atol=1e-12, err_msg=key)


def test_every_run_takes_the_compiled_tick():
    sc = _short("thesis-f", duration=0.1)
    assert sim._Loop(sim.resolve(sc), None).fused is not None
    assert sim._Loop(sim.resolve(sc), "reference").fused.stepped  # any other plant: through the Plant protocol
    packet = dataclasses.replace(sc, network=dataclasses.replace(sc.network, semantics="packet"))
    assert sim._Loop(sim.resolve(packet), None).fused is not None  # packets: compiled
    current = _fleet(sc, derivative_source="current")  # erratum 1's current rates: compiled
    assert sim._Loop(sim.resolve(current), None).fused is not None
    leader = dataclasses.replace(_short("thesis-waypoints", duration=0.1))
    assert sim._Loop(sim.resolve(leader), None).fused is not None  # a virtual leader: compiled
    assert sim._Loop(sim.resolve(_short("crazyflie-f", 0.1)), None).fused is not None  # rotors: compiled
    faults = dataclasses.replace(sc, faults=(FaultConfig(time=0.05, kind="link-down", links=((3.0, 1.0),)),))
    assert sim._Loop(sim.resolve(faults), None).fused is not None  # a gate: compiled
    frozen = dataclasses.replace(sc, faults=(FaultConfig(time=0.05, kind="sensor-freeze", agent=2),))
    assert sim._Loop(sim.resolve(frozen), None).fused is not None  # a frozen sensor: compiled
    gated_packets = dataclasses.replace(faults, network=dataclasses.replace(sc.network, semantics="packet"))
    assert sim._Loop(sim.resolve(gated_packets), None).fused is not None  # a gated packet network: compiled
    shadowed = scenario.override(_short("radio-f", 0.1), {"network.semantics": "packet", "network.radio.shadowing": 2.0})
    assert sim._Loop(sim.resolve(shadowed), None).fused is not None  # radio shadowing: its draws a chunk ahead
    helix = _short("formation-helix", 0.1)  # offsets turning with a virtual leader: compiled
    assert sim._Loop(sim.resolve(helix), None).fused is not None
    turning = scenario.override(_short("formation-v", 0.1), {"formation.frame": "leader"})  # with a physical
    assert sim._Loop(sim.resolve(turning), None).fused is not None  # leader's delivered yaw, each tick: compiled
    assert sim._Loop(sim.resolve(_short("formation-v", 0.1)), None).fused is not None
    sensed = scenario.override(sc, {"sensing.position_noise": 0.01})
    assert sim._Loop(sim.resolve(sensed), None).fused is not None  # sensing: compiled
    assert sim._Loop(sim.resolve(_short("thesis-f-realistic", 0.1)), None).fused is not None  # realism: compiled
    observed = scenario.override(_short("thesis-f-realistic", 0.1), {"observer.state_source": "observer"})
    assert sim._Loop(sim.resolve(observed), None).fused is not None  # the observer: compiled
    for name in ("thesis-f-realistic-pi", "crazyflie-swarm"):  # geometric flight stacks: compiled
        assert sim._Loop(sim.resolve(_short(name, 0.1)), None).fused is not None
    pid = scenario.override(_short("crazyflie-f", 0.1), {"flight_stack.kind": "pid"})
    assert sim._Loop(sim.resolve(pid), None).fused is not None  # the firmware's PID cascade: compiled
    for name in ("thesis-f", "crazyflie-swarm", "rendezvous-avoid", "thesis-f-realistic-pi"):  # the kernel's own law
        assert sim._Loop(sim.resolve(_short(name, 0.1)), None).fused.python is None
    user = sim._Loop(sim.resolve(sc), None, _wrapped).fused  # a user's controller: Python's, the rest compiled
    assert user is not None and user.python is not None


def _wrapped(ctx):
    """A user's controller: the thesis law, called through a plain function (the kernel cannot see into it)."""
    from mjquad.control.thesis import ThesisController

    inner = ThesisController(ctx)
    return lambda t, m, d, nu: inner(t, m, d, nu)


PYTHON_CASES = {  # runs whose controller stage is Python's, between the compiled halves of each tick
    "a user's controller on thesis-f-realistic (rotors, lag, aerodynamics, wind, sensing)": (
        _short("thesis-f-realistic"), _wrapped),
    "a user's controller on packets with loss, a gate and radio shadowing": (scenario.override(_short("radio-f", 3.0), {
        "network.semantics": "packet", "network.message_rate": 100.0, "network.loss.model": "bernoulli",
        "network.loss.p": 0.05, "network.radio.shadowing": 4.0}), _wrapped),
    "a user's controller with a virtual leader and the observer": (scenario.override(_short("thesis-helix"), {
        "observer.state_source": "observer", "observer.initial_error": [0.2, -0.1, 0.1]}), _wrapped),
    "offsets turning with a virtual leader on packets (the thesis law, Python's)": (scenario.override(
        _short("formation-helix"), {"network.semantics": "packet", "network.message_rate": 100.0}), None),
}


@pytest.mark.parametrize("name", list(PYTHON_CASES))
def test_a_python_controller_stage_between_the_compiled_halves_agrees_with_the_compiled_law(name, tmp_path):
    """A user's function around the thesis law flies as the kernel's own law does (the law's
    stages called from Python against the compiled tick's, to rounding: numpy's trigonometry
    beside libm's); the thesis law that is Python's stage (offsets turning on packets) as the same
    code uncompiled."""
    sc, ctrl = PYTHON_CASES[name]
    loop = sim._Loop(sim.resolve(sc), None, ctrl)
    assert loop.fused is not None and loop.fused.python is not None and not loop.fused.chunks
    b = sim.run(sc, controller=ctrl)
    a = uncompiled([sc], tmp_path)[0] if ctrl is None else sim.run(sc)
    if ctrl is not None:
        assert sim._Loop(sim.resolve(sc), None).fused.python is None  # the reference: the kernel's own law
    assert a.status == b.status == "completed"
    for key in ("states", "inputs", "actuators"):
        _close(getattr(b, key), getattr(a, key), key)
    for key in ("delays", "lost"):
        np.testing.assert_array_equal(b.extra[key], a.extra[key], err_msg=key)
    for key, value in a.channels.items():
        np.testing.assert_array_equal(b.channels[key], value, err_msg=key)


@pytest.mark.parametrize("safety", [False, True])
def test_the_compiled_tick_diverges_as_uncompiled(safety, tmp_path):
    sc = _short("thesis-f", duration=5.0, gains="k2=0.26,0.43;k4=11,20,9.8,1.4")  # tilts past 85 deg at 2.3 s
    if safety:  # the filter's counters stop where the uncompiled run's do
        sc = scenario.override(sc, {"safety.mode": "delay-aware", "safety.graph": "consensus", "safety.distance": 3.0})
    (a,), b = uncompiled([sc], tmp_path), sim.run(sc)
    assert a.status == b.status == "diverged"
    assert (a.status_time, a.reason) == (b.status_time, b.reason)
    _close(b.states, a.states, "states")
    assert a.meta.get("safety") == b.meta.get("safety")
    if safety:
        assert a.meta["safety"]["corrected_ticks"] > 0


def _pair(n=6, seed=0):
    rng = np.random.default_rng(seed)
    pos, eul = rng.normal(scale=5.0, size=(n, 3)), rng.normal(scale=0.3, size=(n, 3))
    site = fleet_mod.build(fleet_mod.FleetSpec(positions=pos, euler=eul))
    xfrc = fleet_mod.build(fleet_mod.FleetSpec(positions=pos, euler=eul, actuation="xfrc"))
    return rng, site, xfrc


def test_xfrc_route_gives_the_site_motors_accelerations_to_1e_9():
    """mj_forward on one state with one wrench both ways: qacc agrees to 1e-9 (relative)."""
    rng, site, xfrc = _pair()
    n = site.n_agents
    ds, dx = site.make_data(), xfrc.make_data()
    qpos = ds.qpos.reshape(n, 7).copy()
    qpos[:, 3:] += rng.normal(scale=0.2, size=(n, 4))  # an arbitrary attitude (MuJoCo normalises it)
    qvel = rng.normal(size=6 * n)
    for d in (ds, dx):
        d.qpos[:], d.qvel[:] = qpos.ravel(), qvel
    thrust, torque = rng.uniform(5.0, 9.0, size=n), rng.normal(scale=0.1, size=(n, 3))
    ds.ctrl.reshape(n, 4)[:, 0], ds.ctrl.reshape(n, 4)[:, 1:] = thrust, torque
    fleet_mod.apply_body_wrench(dx, xfrc, thrust, torque, quat_to_matrix(qpos[:, 3:]))
    mujoco.mj_forward(site.model, ds)
    mujoco.mj_forward(xfrc.model, dx)
    scale = np.abs(ds.qacc).max()
    assert np.abs(ds.qacc - dx.qacc).max() <= 1e-9 * scale
    # the kernel's own write (R from the quaternion in compiled code) gives the same
    dx.xfrc_applied[:] = 0.0
    kernel.write_xfrc(np.column_stack([thrust, torque]), dx.qpos.reshape(n, 7), dx.qvel.reshape(n, 6), 0.0,
                      dx.xfrc_applied[xfrc.body_rows])
    mujoco.mj_forward(xfrc.model, dx)
    assert np.abs(ds.qacc - dx.qacc).max() <= 1e-9 * scale


def test_xfrc_transmission_over_a_run_stays_far_below_a_centimetre():
    """The wrench held in world axes over a step (site motors turn with the body inside RK4's
    substeps): over 20 s of thesis-f the positions differ by micrometres."""
    sc = _short("thesis-f", duration=20.0)
    site, xfrc = sim.run(sc), sim.run(_fleet(sc, transmission="xfrc"))
    gap = np.abs(site.states[..., :3] - xfrc.states[..., :3]).max()
    print(f"site vs xfrc over 20 s: {gap:.3g} m")
    assert 0.0 < gap < 1e-4, gap
    # MujocoPlant.apply's own xfrc write (numpy: a subclass overriding the protocol is driven
    # through it) gives the kernel's to rounding
    short = _fleet(_short("thesis-f", duration=3.0), transmission="xfrc")
    np.testing.assert_allclose(sim.run(short, plant=_through_the_protocol()).states, sim.run(short).states, rtol=0,
                               atol=1e-9)


def _through_the_protocol() -> str:
    """A registered plant: MujocoPlant with ``step`` overridden (the same steps), so the tick drives
    it through the Plant protocol, its own ``apply`` writing the command."""
    from mjquad.vehicles.mujoco_plant import MujocoPlant, fleet_spec
    from mjquad.vehicles.registry import PLANTS

    class Protocol(MujocoPlant):
        def step(self, n):
            super().step(n)

    name = "test-mujoco-through-the-protocol"
    if name not in PLANTS:
        PLANTS.register(name, lambda ctx: Protocol(fleet_mod.build_cached(fleet_spec(ctx)), ctx.allocation))
    return name


def test_compiled_chunks_are_the_path_taken_and_call_mj_step():
    """The chunk path is the one taken (not a silent fallback)."""
    lp = sim._Loop(sim.resolve(_short("thesis-f", 0.05)), None)
    assert lp.fused is not None
    t0 = lp.plant.data.time
    status, _, _ = lp.run(False)
    assert status == "completed" and lp.plant.data.time == pytest.approx(t0 + 0.05)  # mj_step ran 50 times
    assert lp.rec.n == 6 and np.all(lp.rec.times[:6] == np.arange(6) / 100.0)  # rows written in the kernel


@pytest.mark.slow
@pytest.mark.parametrize("name, seconds", [("thesis-f-realistic", 3.0), ("radio-f", 8.0), ("faults-f", 72.0),
                                           ("thesis-tv-random", 3.0), ("crazyflie-f", 3.0), ("thesis-helix", 8.0)])
def test_a_tick_from_python_draws_its_inputs_as_a_one_tick_chunk(name, seconds):
    """A watched run ticks from Python, each tick's inputs (delays, message losses, noise, wind,
    shadowing, a virtual leader's rows) drawn by the chunks' own code for a chunk of one tick: the
    same bits as the chunks; a virtual leader's rows within 1e-12 m (numpy's trig over a chunk's
    times or one time)."""
    sc = _short(name, seconds)
    lp = sim._Loop(sim.resolve(sc), None)
    assert lp.fused.chunks
    chunked = sim.run(sc)
    ticked = sim.run(sc, watch=lambda view: None)
    assert chunked.status == ticked.status == "completed" and chunked.times.size == ticked.times.size
    if sc.leader.motion == "physical":
        assert np.array_equal(chunked.states, ticked.states) and np.array_equal(chunked.inputs, ticked.inputs)
        assert np.array_equal(chunked.extra["delays"], ticked.extra["delays"])
    else:
        assert np.max(np.abs(chunked.states - ticked.states)) < 1e-12


def test_random_delay_block_gives_the_per_tick_draws():
    from mjquad.network.delays import RandomDelay

    model = RandomDelay(tau=0.5, bound=0.1, rate=10.0)
    one, many = model.sampler(5, np.random.default_rng(7)), model.sampler(5, np.random.default_rng(7))
    times = np.arange(0, 2500) / 1000.0
    want = np.array([one(t) for t in times])
    got = np.empty_like(want)
    for a in range(0, times.size, 333):  # chunks that straddle hold segments
        many.block(times[a:a + 333], got[a:a + 333])
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("topology, actuation, given, route", [
    ("ring:4", "wrench", "auto", "site"),
    ("ring:7", "wrench", "auto", "site"),
    ("ring:8", "wrench", "auto", "xfrc"),
    ("ring:64", "wrench", "auto", "xfrc"),
    ("ring:64", "wrench", "site", "site"),
    ("ring:4", "wrench", "xfrc", "xfrc"),
    ("ring:64", "rotors", "auto", "site"),  # rotor lag is MuJoCo's actuator state
])
def test_the_default_transmission_takes_xfrc_from_eight_vehicles(topology, actuation, given, route):
    from mjquad.scenario.schema import AUTO_XFRC_AGENTS

    assert AUTO_XFRC_AGENTS == 8
    sc = dataclasses.replace(_short("thesis-ring6", 0.01), topology=topology)
    sc = _fleet(sc, actuation=actuation, transmission=given)
    assert scenario.preset("thesis-ring6").fleet.transmission == "auto"
    plant = sim.make_plant(sim.resolve(sc))
    assert (plant.model.nu == 0) == (route == "xfrc")  # xfrc_applied: no actuators in the model
    r = sim.run(sc)
    assert r.status == "completed"


_SWITCH_RUN = """
import json, sys
import numpy as np
from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim
import dataclasses
sc = dataclasses.replace(scenario.preset("thesis-tv-sine"), duration=1.0)
lp = sim._Loop(sim.resolve(sc), None)
r = sim.run(sc)
from mjquad.sim import kernel
np.save(sys.argv[1], r.states)
print(json.dumps({"compiled": kernel.COMPILED, "fused": lp.fused is not None,
                  "chunks": bool(lp.fused is not None and lp.fused.chunks), "status": r.status}))
"""


def _switched(tmp_path, env, name):
    import json
    import os
    import subprocess
    import sys

    out = tmp_path / f"{name}.npy"
    p = subprocess.run([sys.executable, "-c", _SWITCH_RUN, str(out)], capture_output=True, text=True, timeout=600,
                       env={**os.environ, **env})
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1]), np.load(out), p.stderr


def test_mjquad_no_compile_runs_the_same_code_as_plain_python(tmp_path):
    on, a, _ = _switched(tmp_path, {"MJQUAD_NO_COMPILE": "0"}, "compiled")
    off, b, err = _switched(tmp_path, {"MJQUAD_NO_COMPILE": "1"}, "plain")
    assert on == {"compiled": True, "fused": True, "chunks": True, "status": "completed"}
    assert off == {"compiled": False, "fused": True, "chunks": False, "status": "completed"}
    _close(b, a, "states")  # the same code: libm's math in both, sums in the same order
    print("uncompiled == compiled bit for bit:", np.array_equal(a, b))


def test_without_numba_the_same_tick_runs_as_python_and_says_so_in_one_line(tmp_path):
    import subprocess
    import sys

    _, compiled, _ = _switched(tmp_path, {"MJQUAD_NO_COMPILE": "0"}, "compiled")
    code = "import sys; sys.modules['numba'] = None\n" + _SWITCH_RUN
    out = tmp_path / "python.npy"
    p = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    assert json.loads(p.stdout.strip().splitlines()[-1]) == {"compiled": False, "fused": True, "chunks": False,
                                                            "status": "completed"}
    lines = [x for x in p.stderr.splitlines() if x.startswith("mjquad:")]
    assert len(lines) == 1 and "numba cannot be imported" in lines[0] and "runs as plain Python" in lines[0], p.stderr
    assert "Traceback" not in p.stderr
    _close(np.load(out), compiled, "states")


def test_cli_no_compile_flag(tmp_path):
    import json
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "MJQUAD_NO_COMPILE"}
    code = ("import sys; from mjquad.cli import main; rc = main(sys.argv[1:]); "
            "from mjquad.sim import kernel; print('COMPILED', kernel.COMPILED); sys.exit(rc)")
    p = subprocess.run([sys.executable, "-c", code, "run", "thesis-f", "--set", "duration=0.5", "--no-compile", "-q",
                        "--out", str(tmp_path / "r")], capture_output=True, text=True, timeout=600, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "COMPILED False" in p.stdout
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["status"] == "completed"


def test_runs_on_threads_give_the_runs_alone_bits():
    base = _short("thesis-tv-random", 1.0)
    scs = [dataclasses.replace(base, seed=s) for s in range(4)]
    alone = [sim.run(sc) for sc in scs]
    together = sim.run_many(scs, threads=2)
    assert len({r.states.tobytes() for r in alone}) == 4  # the runs differ: the comparison can fail
    for a, b in zip(alone, together):
        for key in ("times", "states", "inputs", "actuators"):
            np.testing.assert_array_equal(b.__dict__[key], a.__dict__[key], err_msg=key)
        assert a.status == b.status == "completed"
    with pytest.raises(ConfigError, match="threads = 0"):
        sim.run_many(scs, threads=0)
