"""Model mismatch: the compiled plant has the asked mass, inertia and centre of
mass (and they act physically in MuJoCo), while the controller keeps the nominal values."""

import dataclasses

import mujoco
import numpy as np
import pytest

from mjquad.core.errors import ConfigError
from mjquad.scenario import config as C
from mjquad.scenario.schema import MismatchConfig
from mjquad.sim import loop
from mjquad.vehicles import mismatch
from mjquad.vehicles.spec import HUMMINGBIRD

M, J = HUMMINGBIRD.mass, HUMMINGBIRD.inertia


def _loop(cfg, seed=0):
    sc = dataclasses.replace(C.preset("thesis-f"), mismatch=cfg, seed=seed, duration=0.01)
    return loop._Loop(loop.resolve(sc), None)


def test_compiled_values_are_what_was_asked_and_the_controller_keeps_the_nominal():
    cfg = MismatchConfig(mass=0.1, inertia=(0.2, -0.1, 0.05), com_offset=(0.004, -0.002, 0.001), payload=0.05)
    lp = _loop(cfg)
    model, ids = lp.plant.model, lp.plant.fleet.body_id
    np.testing.assert_allclose(model.body_mass[ids], M * 1.1 + 0.05, rtol=1e-12)
    np.testing.assert_allclose(model.body_inertia[ids], np.tile(J * [1.2, 0.9, 1.05], (4, 1)), rtol=1e-12)
    np.testing.assert_allclose(model.body_ipos[ids], np.tile([0.004, -0.002, 0.001], (4, 1)), atol=1e-15)
    np.testing.assert_allclose(model.body_subtreemass[lp.plant.fleet.frame_body_id], M * 1.1 + 0.05, rtol=1e-12)
    assert lp.ctrl.mass == M and np.array_equal(lp.ctrl.inertia, J)  # nominal


def test_heavier_plant_sinks_under_the_nominal_hover_thrust():
    """Physically: thrust m_nom g on a plant of mass m accelerates it by g (m_nom / m - 1)."""
    lp = _loop(MismatchConfig(mass=0.08, payload=0.02))
    pl = lp.plant
    pl.apply(np.full(4, M * 9.8), np.zeros((4, 3)))
    mujoco.mj_forward(pl.model, pl.data)
    m = M * 1.08 + 0.02
    np.testing.assert_allclose(pl.data.qacc.reshape(4, 6)[:, 2], 9.8 * (M / m - 1), rtol=1e-9)


def test_com_offset_gives_the_torque_the_controller_does_not_expect():
    """Thrust equal to the weight, at the nominal CoM: no net force, so the body turns about its
    true CoM at alpha = (-c x T e3) / I (c = the offset)."""
    c = np.array([0.005, 0.0, 0.0])
    lp = _loop(MismatchConfig(com_offset=tuple(c)))
    pl = lp.plant
    pl.set_agent_state(0, np.zeros(12))  # level (table 5.1 yaws the followers; vehicle 0 is level)
    pl.apply(np.full(4, M * 9.8), np.zeros((4, 3)))
    mujoco.mj_forward(pl.model, pl.data)
    alpha = pl.data.qacc.reshape(4, 6)[0, 3:6]
    np.testing.assert_allclose(alpha, -np.cross(c, [0, 0, M * 9.8]) / J, rtol=1e-6, atol=1e-9)
    assert alpha[1] > 0  # CoM ahead (+x) of the thrust: the nose drops (positive pitch rate)


def test_spread_per_vehicle_from_the_seed():
    n = 4000
    cfg = MismatchConfig(spread=0.05, com_spread=0.002)
    nominal = (np.full(n, M), np.tile(J, (n, 1)), np.zeros((n, 3)))
    a = mismatch.draw(cfg, *nominal, seed=3)
    b = mismatch.draw(cfg, *nominal, seed=3)
    c = mismatch.draw(cfg, *nominal, seed=4)
    assert np.array_equal(a.mass, b.mass) and not np.allclose(a.mass, c.mass)
    assert np.std(a.mass / M - 1) == pytest.approx(0.05, rel=0.05)  # 4000 draws: 1.1 % standard error
    assert np.std(a.inertia / J - 1, axis=0) == pytest.approx([0.05] * 3, rel=0.05)
    assert np.std(a.com, axis=0) == pytest.approx([0.002] * 3, rel=0.05)
    assert abs(np.mean(a.mass / M - 1)) < 4 * 0.05 / np.sqrt(n)


def test_mismatch_needs_the_mujoco_plant():
    sc = dataclasses.replace(C.preset("thesis-f"), mismatch=MismatchConfig(mass=0.1), plant="reference")
    with pytest.raises(ConfigError, match="mismatch"):
        loop._Loop(loop.resolve(sc), None)
