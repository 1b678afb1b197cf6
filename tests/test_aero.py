"""The aerodynamic terms (mjquad.vehicles.aero) against their formulas, and in MuJoCo."""

import math

import mujoco
import numpy as np
import pytest

from mjquad.scenario.schema import AeroConfig
from mjquad.vehicles import aero, names
from mjquad.vehicles.spec import HUMMINGBIRD

M, G = 0.716, 9.8
P = aero.params_for("hummingbird", AeroConfig(), HUMMINGBIRD.rotors.positions)


def _rotations(n, seed=0):
    q = np.random.default_rng(seed).standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = np.empty((n, 9))
    for k in range(n):
        mujoco.mju_quat2Mat(R[k], q[k])
    return R.reshape(n, 3, 3)


def _model(**on):
    return aero.Aerodynamics(AeroConfig(**on), P, 5, M, G)


def test_floor_is_where_the_scene_puts_it():
    model = mujoco.MjModel.from_xml_path(str(names.SCENE_XML))
    assert model.geom(names.FLOOR_GEOM).pos[2] == aero.FLOOR_Z


def test_body_drag_isotropic_is_attitude_free_and_opposes_the_airspeed():
    p = aero.params_for("hummingbird", AeroConfig(body_drag_coefficients=(0.02, 0.02, 0.02)))
    a = aero.Aerodynamics(AeroConfig(body_drag=True), p, 5, M, G)
    rng = np.random.default_rng(1)
    v, wind = rng.standard_normal((5, 3)) * 3, rng.standard_normal((5, 3)) * 2
    f, t = a.wrench(np.zeros((5, 3)), v, _rotations(5), np.zeros((5, 4)), wind)
    va = v - wind
    np.testing.assert_allclose(f, -0.02 * np.linalg.norm(va, axis=1, keepdims=True) * va, rtol=1e-12)
    assert np.all(t == 0)


def test_body_drag_per_axis_in_body_frame():
    a = _model(body_drag=True)
    R = _rotations(5, 2)
    v = np.random.default_rng(3).standard_normal((5, 3))
    f, _ = a.wrench(np.zeros((5, 3)), v, R, np.zeros((5, 4)), None)
    vb = np.einsum("nji,nj->ni", R, v)
    want = np.einsum("nij,nj->ni", R, -np.linalg.norm(vb, axis=1, keepdims=True) * np.array(P.body_drag) * vb)
    np.testing.assert_allclose(f, want, rtol=1e-12, atol=1e-15)


def test_rotor_drag_is_the_sum_of_the_per_rotor_h_forces():
    a = _model(rotor_drag=True)
    R = _rotations(5, 4)
    rng = np.random.default_rng(5)
    v, f_rot, wind = rng.standard_normal((5, 3)) * 4, rng.uniform(0.5, 5.0, (5, 4)), rng.standard_normal((5, 3))
    f, t = a.wrench(np.zeros((5, 3)), v, R, f_rot, wind)
    r = np.array(P.rotor_positions)
    for n in range(5):  # one vehicle and one rotor at a time, in body axes
        vb = R[n].T @ (v[n] - wind[n])
        vperp = vb * [1, 1, 0]
        Fi = [-P.rotor_drag * math.sqrt(f_rot[n, i] / P.thrust_constant) * vperp for i in range(4)]
        np.testing.assert_allclose(f[n], R[n] @ np.sum(Fi, axis=0), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(t[n], R[n] @ np.sum([np.cross(r[i], Fi[i]) for i in range(4)], axis=0),
                                   rtol=1e-10, atol=1e-15)


def test_rotor_drag_at_hover_matches_rotors_coefficient():
    """Hover (f = m g / 4 per rotor), 1 m/s airspeed: |H| = 4 c_rd w_hover (RotorS's model)."""
    a = _model(rotor_drag=True)
    w_h = math.sqrt(M * G / 4 / 8.54858e-6)
    f, _ = a.wrench(np.zeros((5, 3)), np.tile([1.0, 0, 0], (5, 1)), np.tile(np.eye(3), (5, 1, 1)),
                    np.full((5, 4), M * G / 4), None)
    np.testing.assert_allclose(f[:, 0], -4 * 8.06e-5 * w_h, rtol=1e-12)


def test_ground_effect_follows_cheeseman_bennett_and_fades_with_height():
    a = _model(ground_effect=True)
    z = aero.FLOOR_Z + np.array([0.2, 0.3, 0.5, 1.0, 5.0]) - 0.01  # hubs 0.2 ... 5 m above the floor
    pos = np.zeros((5, 3))
    pos[:, 2] = z
    level = np.tile(np.eye(3), (5, 1, 1))
    thr = np.full((5, 4), M * G / 4)
    f, t = a.wrench(pos, np.zeros((5, 3)), level, thr, None)
    h = np.array([0.2, 0.3, 0.5, 1.0, 5.0])
    np.testing.assert_allclose(f[:, 2], M * G * (1 / (1 - (0.1 / (4 * h)) ** 2) - 1), rtol=1e-9)
    np.testing.assert_allclose(f[:, :2], 0, atol=1e-15)
    np.testing.assert_allclose(t, 0, atol=1e-12)  # symmetric rotors, level: no torque
    assert f[4, 2] < 1e-4 * M * G < f[0, 2]


def test_ground_effect_tilted_rolls_away_from_the_floor():
    """Rolled by phi, the lower rotor (-y side for phi > 0) is nearer the floor and gains more."""
    a = _model(ground_effect=True)
    phi = 0.3
    R = np.array([[1, 0, 0], [0, math.cos(phi), -math.sin(phi)], [0, math.sin(phi), math.cos(phi)]])
    pos = np.zeros((5, 3))
    pos[:, 2] = aero.FLOOR_Z + 0.15
    f, t = a.wrench(pos, np.zeros((5, 3)), np.tile(R, (5, 1, 1)), np.full((5, 4), 1.0), None)
    gain = a.ground_gain(pos, np.tile(R, (5, 1, 1)))[0]
    assert gain[3] > gain[1]  # rotor_right (-y) is lower
    tb = R.T @ t[0]
    np.testing.assert_allclose(tb[0], 0.17 * (gain[1] - gain[3]), rtol=1e-9)  # r x (0, 0, f) about x


def test_downwash_pushes_the_lower_vehicle_down_by_the_fit():
    cfg = AeroConfig(downwash=True, downwash_coefficients=(2267.18, 0.16, -0.11))
    p = aero.params_for("crazyflie2", cfg)
    a = aero.Aerodynamics(cfg, p, 3, 0.027, G)
    pos = np.array([[0.0, 0.0, 0.0], [0.02, 0.01, 1.0], [20.0, 0.0, 2.0]])  # 0 under 1; 2 is 20 m away
    dw = a.downwash(pos)
    dz, dxy = 1.0, math.hypot(0.02, 0.01)
    beta = 0.16 * dz - 0.11
    want = 2267.18 * (2.31348e-2 / (4 * dz)) ** 2 * math.exp(-0.5 * (dxy / beta) ** 2)
    np.testing.assert_allclose(dw, [-want, 0.0, 0.0], rtol=1e-12)
    f, _ = a.wrench(pos, np.zeros((3, 3)), np.tile(np.eye(3), (3, 1, 1)), np.zeros((3, 4)), None)
    np.testing.assert_allclose(f[:, 2], [-want, 0, 0], rtol=1e-12)
    assert 0.2 * 0.027 * G < want < 0.027 * G  # a third of the weight at 1 m: it matters
    dz_min = (0.01 + 0.11) / 0.16  # beta = 1 cm: below it the fit's jet width goes negative
    close = a.downwash(np.array([[0.0, 0, 0], [0, 0, 0.1], [50, 0, 0]]))
    assert close[0] == pytest.approx(-2267.18 * (2.31348e-2 / (4 * dz_min)) ** 2, rel=1e-12)
    strong = AeroConfig(downwash=True, downwash_coefficients=(1e5, 0.16, -0.11))
    capped = aero.Aerodynamics(strong, aero.params_for("crazyflie2", strong), 3, 0.027, G).downwash(pos)
    assert capped[0] == pytest.approx(-0.027 * G, rel=1e-12)  # at most the upper vehicle's weight


def test_airspeed_is_velocity_minus_wind():
    a = _model(rotor_drag=True, body_drag=True)
    R, thr = _rotations(5, 6), np.full((5, 4), 1.7)
    w = np.random.default_rng(7).standard_normal((5, 3)) * 3
    f1, t1 = (x.copy() for x in a.wrench(np.zeros((5, 3)), np.zeros((5, 3)), R, thr, w))
    f2, t2 = a.wrench(np.zeros((5, 3)), -w, R, thr, None)
    np.testing.assert_allclose(f1, f2, rtol=1e-13)
    np.testing.assert_allclose(t1, t2, rtol=1e-13)


@pytest.mark.parametrize("name", sorted(aero.PARAMS))
def test_table_rotor_hubs_are_the_compiled_assets(name):
    from mjquad.vehicles.registry import VEHICLES

    np.testing.assert_allclose(aero.PARAMS[name].rotor_positions, VEHICLES.get(name).rotors.positions, atol=1e-7)
