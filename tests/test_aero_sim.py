"""On MuJoCo through the closed loop: a vehicle holding position in a
constant wind settles at the tilt its drag model predicts (within 5 %); with drag off it does
not tilt. Ground effect and downwash checked as force balances on the compiled fleet."""

import math

import mujoco
import numpy as np
import pytest

from mjquad.scenario import schema as S
from mjquad.sim import loop
from mjquad.vehicles import aero
from mjquad.vehicles.spec import HUMMINGBIRD

WIND = 4.0  # m/s along +x
M, G = HUMMINGBIRD.mass, 9.8


def _hold(aero_cfg, duration=40.0, wind=(WIND, 0.0, 0.0), z=10.0, fleet=None):
    """A follower holding station on a stationary virtual leader at (0, 0, z), in the wind."""
    sc = S.Scenario(fleet=fleet or S.FleetConfig(),
        name="hold", topology=S.GraphConfig(adjacency=((0, 0), (1, 0))), gains="thesis-f-0.5",
        network=S.NetworkConfig(delay=S.DelayConfig(tau=0.05)),
        initial=S.InitialConfig(preset=None, positions=((0, 0, z), (0, 0, z))),
        leader=S.LeaderConfig(motion="waypoints", waypoints=((0.0, 0.0, z),), dwell=1e6),
        aero=aero_cfg, wind=S.WindConfig(mean=wind), duration=duration,
        physics_rate=250.0, control_rate=250.0, record_rate=10.0,
    )
    r = loop.run(sc)
    assert r.status == "completed", r.reason
    eta = r.states[:, 1, 3:6]
    return r, np.arccos(np.clip(np.cos(eta[:, 0]) * np.cos(eta[:, 1]), -1, 1))  # tilt of body z from world z


def _settled(r, tilt, seconds=5.0):
    last = r.times > r.times[-1] - seconds
    speed = np.linalg.norm(r.states[last, 1, 6:9], axis=1)
    return tilt[last].mean(), tilt[last].std(), speed.max()


def test_isotropic_body_drag_tilt_is_atan_drag_over_weight():
    c = 0.02  # N/(m/s)^2 on every axis: F = c |w|^2 whatever the attitude
    r, tilt = _hold(S.AeroConfig(body_drag=True, body_drag_coefficients=(c, c, c)))
    mean, wobble, speed = _settled(r, tilt)
    want = math.atan(c * WIND**2 / (M * G))
    assert mean == pytest.approx(want, rel=0.05) and wobble < 0.01 * want and speed < 0.05
    np.testing.assert_array_equal(r.extra["wind"][-1], np.tile([WIND, 0.0, 0.0], (2, 1)))  # recorded


ROTORS = S.FleetConfig(actuation="rotors", actuator_limits=True, motor_tau=0.0125, motor_tau_down=0.025)


@pytest.mark.parametrize("fleet", [None, ROTORS], ids=["wrench", "rotors-lagged"])
def test_rotor_and_body_drag_tilt_is_the_models_force_balance(fleet):
    """Wrench mode (rotor thrusts: the rotor image of the wrench) and real rotors (the lagged
    actual thrusts feed the H-force) settle at the same force balance."""
    cfg = S.AeroConfig(body_drag=True, rotor_drag=True)  # the Hummingbird's RotorS / RotorPy constants
    r, tilt = _hold(cfg, fleet=fleet)
    mean, wobble, _ = _settled(r, tilt)
    model = aero.Aerodynamics(cfg, aero.params_for("hummingbird", cfg, HUMMINGBIRD.rotors.positions), 1, M, G)
    want = aero.hover_tilt(model, WIND, M, G)
    body_only = math.atan(0.5e-2 * WIND**2 / (M * G))
    assert want > 2 * body_only  # the H-force dominates at hover: 4 c_rd w_h |v| = 0.29 N at 4 m/s
    assert mean == pytest.approx(want, rel=0.05) and wobble < 0.01 * want  # 2.7 % low at 40 s, 0.7 % at 60 s
    # Still drifting downwind (the thesis gains' slow position mode): at the airspeed it flies, the
    # force balance holds tighter (1.0 % at 40 s).
    drift = r.states[r.times > r.times[-1] - 5.0, 1, 6].mean()
    assert 0 < drift < 0.3 and mean == pytest.approx(aero.hover_tilt(model, WIND - drift, M, G), rel=0.02)


def test_no_drag_no_tilt():
    r, tilt = _hold(S.AeroConfig(ground_effect=True), duration=10.0)  # aero on, wind on, no drag term
    assert tilt.max() < 1e-6


def _still_pair(aero_cfg, positions, vehicle="hummingbird"):
    """Two vehicles at rest, level, each commanded its weight; the realism wrench of tick 0 applied."""
    sc = S.Scenario(name="pair", topology=S.GraphConfig(adjacency=((0, 0), (1, 0))), gains="thesis-f-0.5",
                    initial=S.InitialConfig(preset=None, positions=positions), aero=aero_cfg,
                    fleet=S.FleetConfig(vehicle=vehicle))
    setup = loop.resolve(sc)
    plant = loop.make_plant(setup)
    m = loop.vehicle_spec(sc).mass
    plant.apply(np.full(2, m * G), np.zeros((2, 3)))
    real = loop._Realism(sc, plant, 2)
    s = plant.state()  # tick 0's wrench from the model, onto the free joints (as the kernel's aero_wrench)
    f, tb = real.aero.joint_wrench(s[:, 0:3], s[:, 6:9], plant.rotation(), plant.rotor_thrusts(), None, True)
    plant.apply_joint_wrench(f, tb)
    mujoco.mj_forward(plant.model, plant.data)
    return plant, real, m


@pytest.mark.parametrize("h", [0.15, 0.3, 1.0])
def test_ground_effect_force_balance_in_mujoco(h):
    """Hubs h above the floor: the vehicle's vertical acceleration is g (1 + gain) - g = g gain."""
    z = aero.FLOOR_Z + h - HUMMINGBIRD.rotors.positions[0, 2]
    plant, real, m = _still_pair(S.AeroConfig(ground_effect=True), ((0, 0, z), (5, 0, z)))
    gain = 1 / (1 - (0.1 / (4 * h)) ** 2) - 1
    acc = plant.data.qacc.reshape(2, 6)
    np.testing.assert_allclose(acc[:, 2], G * gain, rtol=1e-6)
    np.testing.assert_allclose(acc[:, [0, 1, 3, 4, 5]], 0, atol=1e-9)


def test_downwash_pushes_the_lower_vehicle_down_in_mujoco():
    cfg = S.AeroConfig(downwash=True, downwash_coefficients=(2267.18, 0.16, -0.11))
    plant, real, m = _still_pair(cfg, ((0, 0, 5.0), (0.0, 0.02, 6.0)))  # agent 1 is 1 m above agent 0
    beta = 0.16 * 1.0 - 0.11
    force = 2267.18 * (0.1 / 4) ** 2 * math.exp(-0.5 * (0.02 / beta) ** 2)  # N, with the Hummingbird's R
    acc = plant.data.qacc.reshape(2, 6)
    np.testing.assert_allclose(acc[:, 2], [-force / m, 0.0], rtol=1e-6, atol=1e-9)


def test_joint_wrench_equals_the_body_wrench_at_the_origin():
    """qfrc_applied [F world, tau body] on the free joints gives the same accelerations as
    xfrc_applied [F, R tau] at a centre of mass at the frame origin (the loop's route)."""
    sc = S.Scenario(name="q", aero=S.AeroConfig(body_drag=True))
    a, b = (loop.make_plant(loop.resolve(sc)) for _ in range(2))
    rng = np.random.default_rng(0)
    qvel = rng.standard_normal(a.data.qvel.shape)
    F, tau_b = rng.standard_normal((4, 3)), 0.1 * rng.standard_normal((4, 3))
    for p in (a, b):
        p.data.qvel[:] = qvel
        mujoco.mj_forward(p.model, p.data)
    a.apply_external(F, np.einsum("nij,nj->ni", a.rotation(), tau_b))
    b.apply_joint_wrench(F, tau_b)
    for p in (a, b):
        mujoco.mj_forward(p.model, p.data)
    np.testing.assert_allclose(b.data.qacc, a.data.qacc, rtol=1e-12, atol=1e-12)
    assert np.abs(a.data.qacc).max() > 1.0


def test_crazyflie_flies_with_every_effect():
    """The Crazyflie's constants (its README) drive the same terms: a short crazyflie-f run with
    all of them and a light wind completes, in its rotor box, and the wind is recorded."""
    import dataclasses

    from mjquad.scenario import config as C

    sc = dataclasses.replace(C.preset("crazyflie-f"), duration=1.0,
                             aero=S.AeroConfig(rotor_drag=True, body_drag=True, ground_effect=True, downwash=True),
                             wind=S.WindConfig(mean=(0.5, 0.0, 0.0), sigma=0.1))
    r = loop.run(sc)
    assert r.status == "completed" and r.extra["wind"].shape == (len(r.times), 4, 3)
    f = r.extra["rotor_thrusts"]
    assert f.min() >= 0 and f.max() <= loop.vehicle_spec(sc).rotors.f_max[0]
