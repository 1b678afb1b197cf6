"""Rotor actuation on MuJoCo: the motor lag's step response, rotor limits in realistic
runs, the recorded rotor arrays, the Crazyflie's hover, and the plant's extra seams."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mjquad.control.mixer import ALLOCATIONS
from mjquad.control.protocol import Wrench
from mjquad.core.result import Result
from mjquad.scenario import presets as P
from mjquad.scenario import schema
from mjquad.scenario.config import preset
from mjquad.scenario.overrides import override_assignments
from mjquad.sim import loop as sim
from mjquad.vehicles.spec import CRAZYFLIE2, HUMMINGBIRD

G = 9.8
STEP = 1.0 - math.exp(-1.0)  # a first-order lag reaches 63.2 % of a step after one time constant


def _scenario(name="thesis-f", duration=0.2, rate=None, **sets):
    sc = dataclasses.replace(preset(name), duration=duration)
    if rate is not None:
        sc = dataclasses.replace(sc, physics_rate=rate, control_rate=rate, record_rate=rate)
    return override_assignments(sc, [f"{k}={v}" for k, v in sets.items()])


def _held(wrench_of_t):
    """A controller factory that ignores the state and commands ``wrench_of_t(t, n)`` (N, 4)."""
    def factory(ctx):
        def control(t, state, delivery, rates):
            w = wrench_of_t(t, ctx.n_agents)
            return Wrench.of(w[:, 0], w[:, 1:])
        return control
    return factory


def test_allocation_names_agree_with_the_mixer():
    assert schema.ALLOCATIONS == ALLOCATIONS


def test_presets_use_the_assets_motor_constants():
    r = HUMMINGBIRD.rotors
    assert (r.tau_up, r.tau_down) == P.HUMMINGBIRD_MOTOR_TAU == (0.0125, 0.025)  # RotorS hummingbird.xacro
    assert CRAZYFLIE2.rotors.tau_up == P.CRAZYFLIE_MOTOR_TAU
    f = preset("thesis-f-realistic").fleet
    assert (f.actuation, f.actuator_limits, f.motor_tau, f.motor_tau_down) == ("rotors", True, 0.0125, 0.025)


def test_motor_lag_step_reaches_63_percent_at_each_time_constant():
    """RotorS's 0.0125 s up / 0.025 s down at 2 kHz (25 and 50 steps): a yaw command drives the
    front/back rotors up and the left/right ones down, from hover, at t = 0."""
    hover = HUMMINGBIRD.mass * G
    sc = _scenario(duration=0.1, rate=2000.0, **{"fleet.actuation": "rotors", "fleet.actuator_limits": "true",
                                                  "fleet.motor_tau": 0.0125, "fleet.motor_tau_down": 0.025})
    w = np.array([hover, 0.0, 0.0, 0.04])
    r = sim.run(sc, controller=_held(lambda t, n: np.tile(w, (n, 1))))
    assert r.status == "completed"
    f, cmd, t = r.extra["rotor_thrusts"], r.extra["rotor_commands"], r.times
    f0 = hover / 4
    target = cmd[1, 0]  # every agent, every tick: the same command
    assert abs(cmd - cmd[1]).max() < 1e-12
    assert target[0] > f0 > target[1]  # front up, left down
    np.testing.assert_allclose(f[0], f0, rtol=1e-12)  # spun up at hover before the step
    frac = (f - f0) / (target - f0)  # (T, N, 4) fraction of the step reached
    i_up, i_down = int(np.argmin(abs(t - 0.0125))), int(np.argmin(abs(t - 0.025)))
    assert t[i_up] == pytest.approx(0.0125, abs=1e-12) and t[i_down] == pytest.approx(0.025, abs=1e-12)
    up, down = frac[i_up][:, [0, 2]], frac[i_down][:, [1, 3]]
    assert np.all(abs(up / STEP - 1) < 0.02) and np.all(abs(down / STEP - 1) < 0.02)  # the acceptance: 2 %
    assert np.all(abs(up - STEP) < 1e-5) and np.all(abs(down - STEP) < 1e-5)  # and in fact RK4-exact
    assert np.all(abs(frac[i_up][:, [1, 3]] - (1 - math.exp(-0.5))) < 1e-5)  # down rotors: half their constant


def test_without_lag_the_rotors_follow_the_command_at_once():
    hover = HUMMINGBIRD.mass * G
    sc = _scenario(duration=0.05, **{"fleet.actuation": "rotors"})
    r = sim.run(sc, controller=_held(lambda t, n: np.tile([1.2 * hover, 0.0, 0.0, 0.0], (n, 1))))
    np.testing.assert_allclose(r.extra["rotor_thrusts"], 1.2 * hover / 4, rtol=1e-12)
    # the vehicles accelerate at 0.2 g: the rotors act where the wrench did
    z = r.states[:, :, 2] - r.states[0, :, 2]
    np.testing.assert_allclose(z[-1], 0.5 * 0.2 * G * r.times[-1] ** 2, rtol=1e-6)


REALISTIC = [n for n, sc in P.PRESETS.items() if sc.fleet.actuation == "rotors"]


@pytest.mark.parametrize("name", REALISTIC)
def test_realistic_rotor_thrusts_stay_in_the_box(name):
    sc = _scenario(name, duration=4.0)
    assert sc.fleet.actuator_limits
    r = sim.run(sc)
    f_max = sim.vehicle_spec(sc).rotors.f_max
    for key in ("rotor_thrusts", "rotor_commands"):
        a = r.extra[key]
        assert a.shape == (len(r.times), r.states.shape[1], 4) and np.isfinite(a).all()
        assert a.min() >= 0.0 and (a <= f_max).all(), key
    assert r.status == "completed"


def test_a_saturating_run_stays_in_the_box_and_reports_it():
    """Rotor limit 2.0 N (hover 1.754 N): thesis-f's first climb saturates; the box holds."""
    sc = _scenario(duration=4.0, **{"fleet.actuation": "rotors", "fleet.actuator_limits": "true",
                                    "fleet.rotor_max_thrust": 2.0, "fleet.motor_tau": 0.0125})
    r = sim.run(sc)
    s = r.summary()
    f, sat = r.extra["rotor_thrusts"], r.extra["saturated"]
    assert f.min() >= 0.0 and f.max() <= 2.0
    assert 0.0 < s["saturated_fraction"] <= 1.0 and s["saturated_fraction"] == sat.any(axis=1).mean()
    assert s["peak_rotor_thrust"] == f.max() and s["peak_rotor_thrust"] > 1.9


def test_rotor_records_round_trip_and_wrench_runs_have_none(tmp_path):
    sc = _scenario(duration=0.5, **{"fleet.actuation": "rotors", "fleet.actuator_limits": "true"})
    r = sim.run(sc)
    r.save(tmp_path / "rotors")
    back = Result.load(tmp_path / "rotors")
    for key in ("rotor_commands", "rotor_thrusts", "saturated"):
        np.testing.assert_array_equal(back.extra[key], r.extra[key])
    assert back.extra["saturated"].dtype == bool
    assert back.summary()["saturated_fraction"] == r.summary()["saturated_fraction"] == 0.0
    ideal = sim.run(_scenario(duration=0.5))
    assert "rotor_thrusts" not in ideal.extra and "saturated_fraction" not in ideal.summary()


def test_rotor_mode_without_limits_or_lag_matches_the_wrench_mode():
    """Unlimited, instant rotors realise the wrench exactly: the same flight as the site motors
    (to round-off: the wrench is summed from four rotor forces)."""
    a = sim.run(_scenario(duration=3.0))
    b = sim.run(_scenario(duration=3.0, **{"fleet.actuation": "rotors"}))
    assert abs(a.states - b.states).max() < 1e-9
    np.testing.assert_allclose(b.extra["rotor_commands"].sum(axis=-1), a.actuators[..., 0], rtol=1e-12)


def _crazyflie_at_rest(duration):
    """crazyflie-f with every agent at the origin, level, yaw 0: the law commands hover."""
    sc = dataclasses.replace(preset("crazyflie-f"), duration=duration)
    return dataclasses.replace(sc, initial=schema.InitialConfig(preset=None, positions=((0.0, 0.0, 0.0),) * 4))


def test_crazyflie_hovers_on_its_rotors():
    r = sim.run(_crazyflie_at_rest(3.0))
    hover = CRAZYFLIE2.mass * G / 4  # 0.06615 N per rotor
    np.testing.assert_allclose(r.extra["rotor_thrusts"], hover, rtol=1e-9)
    np.testing.assert_allclose(r.extra["rotor_commands"], hover, rtol=1e-9)
    assert abs(r.states[:, :, :3]).max() < 1e-9 and abs(r.states[:, :, 6:9]).max() < 1e-9  # no drift
    assert not r.extra["saturated"].any()


def test_plant_rotation_and_external_wrench():
    """apply_external adds a world-frame force at the centre of mass: a vehicle pushed with
    0.1 m g sideways accelerates at 0.1 g; rotation() is the body-to-world matrix."""
    sc = _scenario(duration=0.01, **{"fleet.actuation": "rotors"})
    setup = sim.resolve(sc)
    plant = sim.make_plant(setup)
    R = plant.rotation()
    yaw = setup.euler[:, 2]
    np.testing.assert_allclose(R[:, 0, 0], np.cos(yaw), atol=1e-12)
    np.testing.assert_allclose(R[:, 1, 0], np.sin(yaw), atol=1e-12)
    m = HUMMINGBIRD.mass
    n = plant.n_agents
    plant.apply(np.full(n, m * G), np.zeros((n, 3)))
    force = np.zeros((n, 3))
    force[:, 0] = 0.1 * m * G
    plant.apply_external(force, np.zeros((n, 3)))
    s0 = plant.state()
    plant.step(100)
    s1 = plant.state()
    np.testing.assert_allclose(s1[:, 6], 0.1 * G * 0.1, rtol=1e-9)
    np.testing.assert_allclose(s1[:, 8], 0.0, atol=1e-12)
    np.testing.assert_allclose(plant.rotor_thrusts(), m * G / 4, rtol=1e-12)
    assert s0[:, 6].max() == 0.0


def test_wrench_mode_reports_the_rotor_image_of_its_wrench():
    """In wrench mode rotor_thrusts() is A^-1 w of the applied wrench (what rotors would carry)."""
    plant = sim.make_plant(sim.resolve(_scenario(duration=0.01)))
    n = plant.n_agents
    tq = np.tile([0.01, -0.02, 0.003], (n, 1))
    plant.apply(np.full(n, 8.0), tq)
    f = plant.rotor_thrusts()
    w = f @ HUMMINGBIRD.rotors.allocation().T
    np.testing.assert_allclose(w[:, 0], 8.0, rtol=1e-12)
    np.testing.assert_allclose(w[:, 1:], tq, atol=1e-15)
    np.testing.assert_array_equal(plant.rotor_commands(), f)
    assert not hasattr(plant, "rotors") or plant.rotors is False


def test_crazyflie_asset_parameters_and_standalone_hover():
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(CRAZYFLIE2.vehicle_xml))
    body = m.body(CRAZYFLIE2.body)
    assert body.mass[0] == 0.027 and tuple(body.inertia) == (1.4e-5, 1.4e-5, 2.17e-5)  # README's table
    r = CRAZYFLIE2.rotors
    np.testing.assert_allclose(np.hypot(r.positions[:, 0], r.positions[:, 1]), 0.046, rtol=1e-6)
    np.testing.assert_allclose(r.f_max, 2.25 * 0.027 * G / 4, rtol=1e-12)  # thrust-to-weight 2.25
    np.testing.assert_array_equal(r.yaw_moment, [-0.005964552, 0.005964552, -0.005964552, 0.005964552])
    A = r.allocation()
    f_max = r.f_max[0]
    ranges = {a: m.actuator(a).ctrlrange for a in ("thrust", "roll", "pitch", "yaw")}
    np.testing.assert_allclose(ranges["thrust"], (0, 4 * f_max), atol=1e-6)
    for k, a in enumerate(("roll", "pitch", "yaw"), start=1):  # the box the rotor limit implies
        np.testing.assert_allclose(ranges[a][1], np.abs(A[k]).sum() / 2 * f_max * 1.0, rtol=1e-5)
    scene = mujoco.MjModel.from_xml_path(str(CRAZYFLIE2.scene_xml))
    d = mujoco.MjData(scene)
    mujoco.mj_resetDataKeyframe(scene, d, scene.key("hover").id)
    mujoco.mj_step(scene, d, nstep=1000)
    assert abs(d.qpos[:3]).max() < 1e-6


@pytest.mark.slow
def test_crazyflie_f_converges_through_the_delayed_network():
    """crazyflie-f for 60 s: it converges (to its 1 cm cutoff) under the thesis law through the
    0.5 s network, and, the law being linear and the chains vehicle-independent, its t_c is
    thesis-f's (43.17 s, golden) within 2 % despite the rotor limits and the 0.05 s motor lag."""
    r = sim.run(dataclasses.replace(preset("crazyflie-f"), duration=60.0))
    s = r.summary()
    assert s["status"] == "completed" and s["t_c"] is not None
    assert s["t_c"] == pytest.approx(43.174, rel=0.02)
    assert s["final_error"] < 0.5 * s["cutoff"]  # 2.5 mm at 60 s (2e-5 m at 120 s)
    f = r.extra["rotor_thrusts"]
    assert f.min() >= 0 and f.max() <= CRAZYFLIE2.rotors.f_max[0]


def test_streamed_rotor_records_equal_the_in_memory_ones(tmp_path):
    sc = _scenario("thesis-f-realistic", duration=0.6)
    a = sim.run(sc)
    b = sim.run(sc, stream=tmp_path / "s")
    b.save(tmp_path / "s")
    back = Result.load(tmp_path / "s")
    assert back.mapped
    for key in ("rotor_commands", "rotor_thrusts", "saturated"):
        np.testing.assert_array_equal(np.asarray(back.extra[key]), a.extra[key])
    assert back.summary()["peak_rotor_thrust"] == a.summary()["peak_rotor_thrust"]
