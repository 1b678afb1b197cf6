"""The ``integrator`` scenario key: reaches MuJoCo's model; Euler at 1 kHz stays within 1 cm of
the reference plant (3.24) over thesis-f's 120 s (measured 1.5 mm; RK4 0.17 mm)."""

import dataclasses

import mujoco
import numpy as np
import pytest

from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim


def test_presets_keep_rk4_and_the_key_reaches_the_model():
    sc = scenario.preset("thesis-f")
    assert sc.integrator == "RK4"
    assert sim.make_plant(sim.resolve(sc)).model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    euler = dataclasses.replace(sc, integrator="Euler")
    assert sim.make_plant(sim.resolve(euler)).model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER


def test_euler_short_run_tracks_rk4():
    sc = dataclasses.replace(scenario.preset("thesis-f"), duration=5.0)
    rk4, euler = sim.run(sc), sim.run(dataclasses.replace(sc, integrator="Euler"))
    gap = np.abs(rk4.states[..., :3] - euler.states[..., :3]).max()
    assert 0.0 < gap < 5e-3, gap  # measured 1.53 mm (the yaw transient of the first seconds)


@pytest.mark.slow
def test_euler_at_1khz_stays_within_a_centimetre_of_the_reference_plant():
    sc = scenario.preset("thesis-f")
    ref, euler = sim.run(sc, plant="reference"), sim.run(dataclasses.replace(sc, integrator="Euler"))
    gap = np.abs(euler.states[..., :3] - ref.states[..., :3]).max()
    assert gap <= 0.01, f"largest position difference {gap:g} m"
    assert euler.metrics()["t_c"] == pytest.approx(ref.metrics()["t_c"], rel=0.005)
