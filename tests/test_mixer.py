"""The mixer (mjquad.control.mixer): hover, exact inversion, and the allocation policies' promises."""

from __future__ import annotations

import numpy as np
import pytest

from mjquad.control.mixer import Mixer
from mjquad.vehicles.spec import CRAZYFLIE2, HUMMINGBIRD

G = 9.8
VEHICLES = [HUMMINGBIRD, CRAZYFLIE2]


def _mixer(spec, limited=True, policy="yaw-first"):
    r = spec.rotors
    return Mixer(r.allocation(), r.f_max, limited, policy)


@pytest.mark.parametrize("spec", VEHICLES, ids=lambda s: s.name)
def test_hover_is_m_g_over_4_per_rotor(spec):
    f = _mixer(spec)(np.array([spec.mass * G, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(f, spec.mass * G / 4, rtol=1e-9, atol=0)


def test_allocation_is_the_plus_frame_of_the_hummingbird():
    # [T, tau_x, tau_y, tau_z] = A f with rotors front (+x), left (+y), back, right; c_M = 0.016 m
    l, c = 0.17, 0.016
    want = [[1, 1, 1, 1], [0, l, 0, -l], [-l, 0, l, 0], [c, -c, c, -c]]
    np.testing.assert_allclose(HUMMINGBIRD.rotors.allocation(), want, atol=1e-15)


def _random_feasible(spec, rng, n):
    """Wrenches A f of rotor thrusts drawn strictly inside the box."""
    r = spec.rotors
    f = rng.uniform(0.01, 0.99, size=(n, 4)) * r.f_max
    return f, f @ r.allocation().T


@pytest.mark.parametrize("spec", VEHICLES, ids=lambda s: s.name)
def test_feasible_wrenches_are_realised_exactly(spec):
    rng = np.random.default_rng(1)
    f_true, w = _random_feasible(spec, rng, 1000)
    m = _mixer(spec)
    f = m(w)
    np.testing.assert_allclose(f, f_true, rtol=1e-9, atol=1e-12 * spec.rotors.f_max.max())
    scale = np.abs(w).max(axis=0)
    np.testing.assert_allclose(m.wrench(f) / scale, w / scale, rtol=0, atol=1e-9)


def _infeasible(spec, rng, n):
    """Wrenches with thrust in [0, 4 f_max], roll/pitch up to 0.6x and yaw up to 3x the torque box."""
    r, A = spec.rotors, spec.rotors.allocation()
    f_max = r.f_max.max()
    box = np.abs(A[1:]).sum(axis=1) * f_max  # torque magnitude one axis can reach at most
    w = np.empty((n, 4))
    w[:, 0] = rng.uniform(0.0, 4 * f_max, n)
    w[:, 1:] = rng.uniform(-1, 1, (n, 3)) * box * [0.6, 0.6, 3.0]
    return w


@pytest.mark.parametrize("spec", VEHICLES, ids=lambda s: s.name)
def test_yaw_first_keeps_thrust_then_roll_pitch_and_stays_in_the_box(spec):
    rng = np.random.default_rng(2)
    w = _infeasible(spec, rng, 4000)
    m = _mixer(spec)
    f = m(w)
    f_max = spec.rotors.f_max
    assert (f >= 0).all() and (f <= f_max).all()
    got = m.wrench(f)
    tol = 1e-9 * f_max.max()
    np.testing.assert_allclose(got[:, 0], w[:, 0], atol=tol)  # thrust kept exactly
    # roll/pitch: kept exactly when feasible at zero yaw, else scaled along their own direction
    rp_alone = m.exact(np.column_stack([w[:, :3], np.zeros(len(w))]))
    rp_ok = ((rp_alone >= 0) & (rp_alone <= f_max)).all(axis=1)
    assert rp_ok.sum() > 100 and (~rp_ok).sum() > 100  # both branches exercised
    np.testing.assert_allclose(got[rp_ok, 1:3], w[rp_ok, 1:3], atol=tol)
    b = got[:, 1:3] / np.where(w[:, 1:3] == 0, 1, w[:, 1:3])
    assert np.all(np.abs(b[~rp_ok, 0] - b[~rp_ok, 1]) < 1e-6) and (b[~rp_ok] <= 1 + 1e-9).all()
    # yaw: the same sign, never more than asked, and reduced only as far as needed (a rotor is at a bound)
    a = got[:, 3] / w[:, 3]
    assert (a >= -1e-9).all() and (a <= 1 + 1e-9).all()
    reduced = a < 1 - 1e-9
    assert reduced.sum() > 100 and m.at_limit(f[reduced]).all()


def test_yaw_is_given_up_before_roll_and_pitch():
    m = _mixer(HUMMINGBIRD)
    hover = HUMMINGBIRD.mass * G
    w = np.array([hover, 0.5, 0.0, 0.5])  # 0.5 N m of yaw is beyond the box (0.19 N m)
    got = m.wrench(m(w))
    np.testing.assert_allclose(got[:3], w[:3], atol=1e-12)
    assert 0 < got[3] < 0.19
    assert m.at_limit(m(w))


def test_clip_policy_clamps_each_rotor_and_unlimited_is_the_exact_inverse():
    rng = np.random.default_rng(3)
    w = _infeasible(HUMMINGBIRD, rng, 200)
    clip, free = _mixer(HUMMINGBIRD, policy="clip"), _mixer(HUMMINGBIRD, limited=False)
    np.testing.assert_array_equal(clip(w), np.clip(free(w), 0.0, HUMMINGBIRD.rotors.f_max))
    np.testing.assert_allclose(free.wrench(free(w)), w, atol=1e-12)
    f = free(w)
    outside = ((f < 0) | (f > HUMMINGBIRD.rotors.f_max)).any(axis=1)
    assert outside.sum() > 50 and free.at_limit(f)[outside].all()  # flagged though not enforced


def test_batched_shapes_pass_through():
    m = _mixer(HUMMINGBIRD)
    w = np.tile([7.0, 0.0, 0.0, 0.0], (3, 5, 1))
    assert m(w).shape == (3, 5, 4) and m.at_limit(m(w)).shape == (3, 5)
