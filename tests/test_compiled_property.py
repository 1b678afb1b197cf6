"""Random scenarios: the compiled run against the same code run uncompiled (MJQUAD_NO_COMPILE=1),
within the stated tolerance, for every key the compiled tick covers (topology, delay model and its
parameters, torque map, transmission, rates, integrator, gains, seed, a virtual leader, rotor actuators with
their limits, allocation policy and motor lag, packets with loss models and queues, formations in the
world frame or turning with a virtual leader, with the separation and contact monitors, model mismatch, the channel gate: faults and radio range, sensing, aerodynamics and wind, the position observer, geometric flight stacks, the law's options, either derivative source). Runs the tick does not cover
are Python's between the compiled halves in both modes (tests/test_kernel.py, PYTHON_CASES).

Drawn with a fixed seed: a few cases in the quick suite, more under ``-m slow``.
"""

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mjquad.scenario import config as S
from mjquad.sim import loop as sim

REL = 1e-9  # of each array's scale: the same code, libm's math in both, sums in the same order

TOPOLOGIES = ["a", "c", "d", "e", "f", "h", "k", "ring:3", "ring:5", "ring:8", "rgg:12:6"]
GAINS = ["thesis-f-0.5", "thesis-ring6-0.3", "thesis-e-0.3"]


def draw(rng: np.random.Generator) -> dict:
    """A scenario as ``--set`` assignments, from the keys the compiled tick covers."""
    model = str(rng.choice(["constant", "constant-periods", "sine", "random"]))
    control = float(rng.choice([200.0, 500.0, 1000.0]))
    sets = {"topology": str(rng.choice(TOPOLOGIES)), "seed": int(rng.integers(0, 2**31)),
            "control_rate": control, "physics_rate": control * int(rng.choice([1, 2])),
            "integrator": str(rng.choice(["RK4", "Euler"])),
            "fleet.torque_map": str(rng.choice(["exact", "thesis"])),
            "fleet.transmission": str(rng.choice(["auto", "site", "xfrc"])),
            "gains": str(rng.choice(GAINS)), "duration": 0.6}
    if rng.random() < 0.3:  # a virtual leader on the helix (6.1): its rows and feedforward each tick
        sets["leader.motion"] = "helix"
    if sets["topology"] not in "abcdefghijk":  # Table 5.1 is four agents; (5.6) any number
        sets["initial.preset"] = "sphere-5.6"
    if model == "constant-periods":  # a whole number of control periods: the published-row path
        sets["network.delay.tau"] = int(rng.integers(0, 200)) / control
    else:
        sets["network.delay.model"] = model
        tau = float(rng.uniform(0.05, 0.9))
        sets["network.delay.tau"] = tau
        if model != "constant":
            sets["network.delay.bound"] = float(rng.uniform(0.0, tau))
    if rng.random() < 0.4:  # packets: a message rate, losses, queues
        sets["network.semantics"] = "packet"
        sets["network.message_rate"] = control / int(rng.choice([1, 2, 5, 10]))
        loss = str(rng.choice(["none", "bernoulli", "gilbert"]))
        if loss == "bernoulli":
            sets.update({"network.loss.model": loss, "network.loss.p": float(rng.uniform(0.0, 0.5))})
        elif loss == "gilbert":
            sets.update({"network.loss.model": loss, "network.loss.p_gb": float(rng.uniform(0.01, 0.2)),
                         "network.loss.p_bg": float(rng.uniform(0.1, 0.6))})
        if rng.random() < 0.3:
            sets.update({"network.capacity": int(rng.integers(1, 4)),
                         "network.channel_rate": float(rng.uniform(0.5, 2.0)) * sets["network.message_rate"]})
    if rng.random() < 0.4:  # rotor actuators: the mixer, its box and policy, the motor lag
        sets.update({"fleet.actuation": "rotors", "fleet.actuator_limits": bool(rng.random() < 0.7),
                     "fleet.allocation": str(rng.choice(["yaw-first", "clip"])),
                     "fleet.transmission": str(rng.choice(["auto", "site"]))})
        if rng.random() < 0.5:  # hover is 1.76 N a rotor: limits from often to seldom reached
            sets["fleet.rotor_max_thrust"] = float(rng.uniform(2.0, 4.0))
        if rng.random() < 0.6:
            sets["fleet.motor_tau"] = float(rng.uniform(0.005, 0.05))
            if rng.random() < 0.5:
                sets["fleet.motor_tau_down"] = float(rng.uniform(0.005, 0.08))
    if rng.random() < 0.3:  # a formation in the world frame, watched by the separation and contact monitors
        sets.update({"formation.shape": str(rng.choice(["line", "v", "circle", "grid"])),
                     "formation.spacing": float(rng.uniform(0.5, 3.0)), "formation.yaw": float(rng.uniform(0, 360)),
                     "fleet.vehicle_contacts": bool(rng.random() < 0.7)})
    if rng.random() < 0.3:  # the plant off the law's vehicle
        sets.update({"mismatch.mass": float(rng.uniform(-0.1, 0.1)),
                     "mismatch.inertia": [float(x) for x in rng.uniform(-0.1, 0.1, 3)],
                     "mismatch.com_offset": [float(x) for x in rng.uniform(-0.005, 0.005, 3)]})
    if rng.random() < 0.3:  # the channel gate (on signals and on packets)
        t0 = float(rng.uniform(0.05, 0.3))
        faults = [{"time": t0, "kind": str(rng.choice(["outage", "leader-loss"])), "until": t0 + float(rng.uniform(0.05, 0.2)),
                   "silence": str(rng.choice(["drop", "hold"]))}]
        if rng.random() < 0.5:
            faults.append({"time": faults[0]["until"] + float(rng.uniform(0.01, 0.1)), "kind": "motor-failure",
                           "agent": 1})  # after the silence: a failed vehicle's channels drop
        if rng.random() < 0.4:  # a sensor freezes: the law flies stale values, the record the truth
            faults.append({"time": float(rng.uniform(0.05, 0.5)), "kind": "sensor-freeze", "agent": 2})
        sets["faults"] = faults
        if rng.random() < 0.5:
            sets["network.radio.range"] = float(rng.uniform(3.0, 30.0))
    if rng.random() < 0.3:  # sensing: noise, biases, a sample rate, latency
        sets.update({"sensing.position_noise": float(rng.uniform(0.0, 0.01)),
                     "sensing.attitude_noise": float(rng.uniform(0.0, 0.01)),
                     "sensing.rate_noise": float(rng.uniform(0.0, 0.02)),
                     "sensing.velocity_bias": [float(x) for x in rng.uniform(-0.02, 0.02, 3)],
                     "sensing.rate": control / int(rng.choice([1, 2, 4])),
                     "sensing.latency": int(rng.integers(0, 6)) / control})
    if rng.random() < 0.3:  # aerodynamics and wind
        for term in ("rotor_drag", "body_drag", "ground_effect", "downwash"):
            sets[f"aero.{term}"] = bool(rng.random() < 0.6)
        sets["aero.body_drag"] = not any(sets[f"aero.{t}"] for t in ("rotor_drag", "ground_effect", "downwash")) or \
            sets["aero.body_drag"]  # at least one term
        if rng.random() < 0.7:
            sets.update({"wind.mean": [float(x) for x in rng.uniform(-3.0, 3.0, 3)],
                         "wind.sigma": float(rng.uniform(0.0, 0.8))})
    if rng.random() < 0.2:  # the law flies a position observer's estimates
        sets.update({"observer.state_source": "observer",
                     "observer.initial_error": [float(x) for x in rng.uniform(-0.3, 0.3, 3)]})
    if ("formation.shape" in sets and "leader.motion" in sets and "faults" not in sets
            and sets.get("network.semantics") != "packet" and sets["seed"] % 2 == 0):
        # half of these formations turn with the virtual leader (by the seed's parity: no draw, so
        # the other keys' draws stay as they were): their rows a chunk ahead
        sets["formation.frame"] = "leader"
    if "leader.motion" not in sets and "formation.frame" not in sets and sets["seed"] % 3 == 0:
        # a third of the others fly the law over geometric flight stacks (by the seed, as above)
        rate = control / (1 + (sets["seed"] // 3) % 2)
        sets.update({"flight_stack.kind": "se3", "flight_stack.rate": rate,
                     "flight_stack.outer_rate": rate / (5 * (1 + (sets["seed"] // 6) % 2)),
                     "flight_stack.setpoints": ("demand", "reference")[(sets["seed"] // 12) % 2]})
    elif "leader.motion" not in sets and sets["seed"] % 5 == 2:  # the law's options (control/options.py)
        sets.update({"controller.station_pole": 0.5, "controller.integral_gain": [0.5, 0.5],
                     "controller.integral_band": 0.05,
                     "controller.disturbance_bandwidth": [2.0, (0.0, 5.0)[(sets["seed"] // 5) % 2]]})
    if sets["seed"] % 7 == 3:  # erratum 1's mode: the delivered rows' vd, wd from the current rates
        sets["fleet.derivative_source"] = "current"
    return sets


def _scenario(sets: dict) -> S.Scenario:
    return S.override(S.preset("thesis-f"), sets)


_MONITORED = ("min_separation_control_rate", "min_separation_time", "time_below_safety_distance",
              "contact_events", "collision_count", "first_collision_time", "collision_pairs")


def _monitored(summary: dict) -> dict:
    """The separation and contact monitors' figures of a summary."""
    return {k: summary[k] for k in _MONITORED if k in summary}


_UNCOMPILED = """
import json, sys
import numpy as np
from mjquad.scenario import config as S
from mjquad.sim import kernel, loop as sim
assert not kernel.COMPILED
cases = json.loads(open(sys.argv[1]).read())
keys = json.loads(sys.argv[3])
_monitored = lambda summary: {k: summary[k] for k in keys if k in summary}
out = {}
for i, sets in enumerate(cases):
    sc = S.override(S.preset("thesis-f"), sets)
    fused = sim._Loop(sim.resolve(sc), None).fused
    assert fused is not None and fused.python is None, sets
    r = sim.run(sc)
    out[f"states{i}"], out[f"inputs{i}"], out[f"actuators{i}"] = r.states, r.inputs, r.actuators
    out[f"status{i}"] = np.array(r.status)
    for key, value in r.channels.items():
        out[f"channel.{key}{i}"] = value
    out[f"summary{i}"] = np.array(json.dumps(_monitored(r.summary())))
    out[f"safety{i}"] = np.array(json.dumps(r.meta.get("safety")))
np.savez(sys.argv[2], **out)
"""


def _check(cases, tmp_path):
    spec, got = tmp_path / "cases.json", tmp_path / "uncompiled.npz"
    spec.write_text(json.dumps(cases))
    p = subprocess.run([sys.executable, "-c", _UNCOMPILED, str(spec), str(got), json.dumps(_MONITORED)], capture_output=True, text=True,
                       timeout=1800, env={**os.environ, "MJQUAD_NO_COMPILE": "1"})
    assert p.returncode == 0, p.stderr[-3000:]
    plain = np.load(got)
    for i, sets in enumerate(cases):
        sc = _scenario(sets)
        fused = sim._Loop(sim.resolve(sc), None).fused
        assert fused is not None and fused.python is None, sets  # the compiled tick covers it, law and all
        r = sim.run(sc)
        assert str(plain[f"status{i}"]) == r.status, sets
        for key in ("states", "inputs", "actuators"):
            want, have = plain[f"{key}{i}"], getattr(r, key)
            assert have.shape == want.shape, (key, sets)
            np.testing.assert_array_equal(np.isnan(have), np.isnan(want), err_msg=f"{key} {sets}")  # a stack's inputs
            if np.isnan(want).all():
                continue
            scale = max(float(np.nanmax(np.abs(want))), 1e-300)
            assert np.nanmax(np.abs(have - want)) <= REL * scale, (key, sets)
        for key, value in r.channels.items():  # counters: equal; ages: the same sums of the same times
            np.testing.assert_allclose(value, plain[f"channel.{key}{i}"], rtol=REL, atol=0, err_msg=f"{key} {sets}")
        assert json.loads(str(plain[f"safety{i}"])) == r.meta.get("safety"), sets  # the filter's counters
        want, have = json.loads(str(plain[f"summary{i}"])), _monitored(r.summary())
        assert set(have) == set(want), sets
        for key, value in want.items():
            if isinstance(value, float):
                np.testing.assert_allclose(have[key], value, rtol=REL, atol=1e-12, err_msg=f"{key} {sets}")
            else:
                assert have[key] == value, (key, sets)


def test_random_scenarios_compiled_equal_uncompiled_within_tolerance(tmp_path):
    rng = np.random.default_rng(20261219)
    turning = {"leader.motion": "helix", "formation.shape": "circle", "formation.spacing": 2.0, "formation.frame": "leader",
               "network.delay.model": "random", "network.delay.tau": 0.2, "network.delay.bound": 0.1, "duration": 0.6}
    safety = {"leader.motion": "helix", "safety.mode": "delay-aware", "safety.graph": "consensus",
              "safety.distance": 30.0, "duration": 0.6}
    stacks = {"flight_stack.kind": "se3", "flight_stack.setpoints": "reference", "sensing.position_noise": 0.01,
              "wind.mean": [1.0, 0.0, 0.0], "wind.sigma": 0.3, "aero.rotor_drag": True, "duration": 0.6}
    pid = {"fleet.vehicle": "crazyflie2", "fleet.actuation": "rotors", "flight_stack.kind": "pid", "sensing.position_noise": 0.005,
           "flight_stack.setpoints": ("demand", "reference")[int(rng.integers(2))], "duration": 0.6}
    # the draws seldom give offsets that turn; the filter is not drawn (its update is Python's either way)
    _check([draw(rng) for _ in range(4)] + [turning, safety, stacks, pid], tmp_path)


@pytest.mark.slow
def test_many_random_scenarios_compiled_equal_uncompiled_within_tolerance(tmp_path):
    rng = np.random.default_rng(1219)
    _check([draw(rng) for _ in range(40)], tmp_path)


def test_the_draws_cover_every_kind_they_name():
    rng = np.random.default_rng(0)
    cases = [draw(rng) for _ in range(200)]
    for key, values in (("topology", TOPOLOGIES), ("gains", GAINS), ("fleet.transmission", ["auto", "site", "xfrc"]),
                        ("integrator", ["RK4", "Euler"]), ("fleet.torque_map", ["exact", "thesis"])):
        assert {c[key] for c in cases} == set(values), key
    assert {c.get("network.delay.model", "constant") for c in cases} == {"constant", "sine", "random"}
    assert {c.get("leader.motion", "none") for c in cases} == {"none", "helix"}
    assert {c.get("fleet.actuation", "wrench") for c in cases} == {"wrench", "rotors"}
    packets = [c for c in cases if c.get("network.semantics") == "packet"]
    assert {c.get("network.loss.model", "none") for c in packets} == {"none", "bernoulli", "gilbert"}
    assert any("network.capacity" in c for c in packets)
    rotors = [c for c in cases if c.get("fleet.actuation") == "rotors"]
    assert {c["fleet.allocation"] for c in rotors} == {"yaw-first", "clip"}
    assert {c["fleet.actuator_limits"] for c in rotors} == {True, False}
    assert any("fleet.motor_tau_down" in c for c in rotors) and any("fleet.rotor_max_thrust" in c for c in rotors)
    formations = [c for c in cases if "formation.shape" in c]
    assert {c["formation.shape"] for c in formations} == {"line", "v", "circle", "grid"}
    assert {c["fleet.vehicle_contacts"] for c in formations} == {True, False}
    assert {c.get("formation.frame", "world") for c in formations} == {"world", "leader"}
    assert any("mismatch.mass" in c for c in cases)
    gated = [c for c in cases if "faults" in c]
    assert {c["faults"][0]["kind"] for c in gated} == {"outage", "leader-loss"}
    assert {c.get("network.semantics", "signal") for c in gated} == {"signal", "packet"}
    assert any(len(c["faults"]) == 2 for c in gated) and any("network.radio.range" in c for c in gated)
    assert any(f["kind"] == "sensor-freeze" for c in gated for f in c["faults"])
    aero = [c for c in cases if "aero.body_drag" in c]
    assert all(any(c[f"aero.{t}"] for t in ("rotor_drag", "body_drag", "ground_effect", "downwash")) for c in aero)
    assert all(any(c[f"aero.{t}"] for c in aero) for t in ("rotor_drag", "body_drag", "ground_effect", "downwash"))
    assert any("wind.sigma" in c for c in aero)
    assert any(c.get("observer.state_source") == "observer" for c in cases)
    sensed = [c for c in cases if "sensing.rate" in c]
    assert len({c["sensing.rate"] / c["control_rate"] for c in sensed}) == 3 and any(c["sensing.latency"] for c in sensed)
    assert any(c.get("fleet.derivative_source") == "current" for c in cases)
    options = [c for c in cases if "controller.station_pole" in c]
    assert {c["controller.disturbance_bandwidth"][1] for c in options} == {0.0, 5.0}
    stacks = [c for c in cases if "flight_stack.kind" in c]
    assert {c["flight_stack.setpoints"] for c in stacks} == {"demand", "reference"}
    assert {c["flight_stack.rate"] < c["control_rate"] for c in stacks} == {True, False}
    assert {c["flight_stack.outer_rate"] * 5 < c["flight_stack.rate"] for c in stacks} == {True, False}
    for c in cases[:20] + rotors[:10] + packets[:10] + formations[:10] + gated[:10] + sensed[:10] + aero[:10] + stacks[:10] + options[:10]:
        dataclasses.replace(_scenario(c))  # every draw is a valid scenario
