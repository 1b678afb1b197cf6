"""The exact delay margin predicts where the reference plant stops converging (issue: LMI)."""

import dataclasses

import numpy as np
import pytest

from mjquad.control import gains
from mjquad.design import margin
from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim
from mjquad.network import topology


def _z_envelope(frac: float) -> tuple[list[float], object]:
    m = margin.delay_margin(topology.case("e"), gains.PRESETS["thesis-e-0.5"]).margin
    assert m == pytest.approx(1.222, abs=0.002)  # z subsystem sets it
    sc = dataclasses.replace(
        scenario.preset("thesis-f"), topology="e", gains="thesis-e-0.5", initial=scenario.InitialConfig(preset="sphere-5.6"),
        duration=60.0, plant="reference", record_rate=50.0,
    ).with_delay(frac * m)
    r = sim.run(sc)
    z = np.abs(r.states[:, 1:, 2] - r.states[:, :1, 2]).max(axis=1)
    t = r.times
    return [float(z[(t >= a) & (t < a + 10)].max()) for a in (20, 30, 40, 50)], r


@pytest.mark.slow  # a minute of flight each side (the slow suite runs in CI after the quick one)
def test_decays_at_0_9_of_the_margin():
    env, r = _z_envelope(0.9)
    assert r.status == "completed"
    assert all(b < 0.8 * a for a, b in zip(env, env[1:])), env


@pytest.mark.slow
def test_grows_at_1_1_of_the_margin():
    env, r = _z_envelope(1.1)
    assert all(b > 1.1 * a for a, b in zip(env, env[1:])), env
