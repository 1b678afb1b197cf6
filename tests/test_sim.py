"""The closed loop on MuJoCo against the thesis's numbers and the reference plant (3.24)."""

import dataclasses

import numpy as np
import pytest

from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim
from mjquad.core.result import Result

THESIS_TC_F = 44.7  # s, Table 5.2, case f, tau = 0.5 s, cutoff 0.1 m
THESIS_TC_RING6 = 86.3  # s, section 5.3, ring of 6, tau = 0.3 s, cutoff 0.5 m


@pytest.fixture(scope="module")
def thesis_f_runs():
    sc = scenario.preset("thesis-f")
    return sim.run(sc), sim.run(sc, plant="reference")


def test_thesis_f_consensus_time_within_5_percent(thesis_f_runs):
    mj, _ = thesis_f_runs
    assert mj.status == "completed"
    tc = mj.metrics()["t_c"]
    assert tc == pytest.approx(THESIS_TC_F, rel=0.05)


def test_mujoco_matches_reference_plant(thesis_f_runs):
    mj, ref = thesis_f_runs
    np.testing.assert_array_equal(mj.times, ref.times)
    gap = np.abs(mj.states[..., :3] - ref.states[..., :3]).max()
    assert gap <= 0.01, f"largest position difference {gap:g} m"
    assert mj.metrics()["t_c"] == pytest.approx(ref.metrics()["t_c"], rel=0.005)


def test_followers_converge_and_leader_stays(thesis_f_runs):
    mj, _ = thesis_f_runs
    assert mj.metrics()["final_error"] < 0.1
    assert np.abs(mj.states[:, 0, :3]).max() < 1e-9  # the leader hovers at the origin
    # attitude converges to level (the control objective of 3.5), yaw to 0
    assert np.abs(mj.states[-1, :, 3:6]).max() < 1e-3


@pytest.mark.slow
def test_thesis_ring6_consensus_time_within_5_percent():
    r = sim.run(scenario.preset("thesis-ring6"))
    assert r.status == "completed"
    assert r.metrics()["t_c"] == pytest.approx(THESIS_TC_RING6, rel=0.05)


def test_large_delay_diverges_with_valid_result():
    sc = dataclasses.replace(scenario.preset("thesis-f").with_delay(3.0), duration=60.0)
    r = sim.run(sc)
    assert r.status == "diverged"
    assert 0 < r.status_time < 60.0
    assert r.reason
    assert np.all(np.isfinite(r.states))
    assert r.times[-1] == pytest.approx(r.status_time)


def test_same_seed_same_bits_and_another_seed_differs():
    """Random delays and packet loss draw from the seed: same seed, same bits; new seed, new run."""
    base = dataclasses.replace(scenario.preset("thesis-tv-random"), duration=2.0)
    net = dataclasses.replace(base.network, semantics="packet", loss=scenario.LossConfig(model="bernoulli", p=0.3))
    sc = dataclasses.replace(base, network=net)
    a, b = sim.run(sc), sim.run(sc)
    assert a.states.tobytes() == b.states.tobytes()
    assert a.actuators.tobytes() == b.actuators.tobytes()
    for k in ("delivered", "dropped", "reordered"):
        np.testing.assert_array_equal(a.channels[k], b.channels[k])
    c = sim.run(dataclasses.replace(sc, seed=1))
    assert not np.array_equal(c.extra["delays"], a.extra["delays"])
    assert not np.array_equal(c.channels["dropped"], a.channels["dropped"])


def test_duration_off_the_recording_grid_records_the_end():
    r = sim.run(dataclasses.replace(scenario.preset("thesis-f"), duration=0.123))
    assert r.times[-1] == pytest.approx(0.123) and r.times[-2] == pytest.approx(0.12)


def test_control_rate_below_physics_rate_holds_commands():
    sc = dataclasses.replace(scenario.preset("thesis-f"), duration=5.0, control_rate=250.0, record_rate=50.0)
    r = sim.run(sc)
    assert r.status == "completed"
    assert r.times[1] - r.times[0] == pytest.approx(0.02)


def test_result_round_trip(tmp_path):
    sc = dataclasses.replace(scenario.preset("thesis-f"), duration=1.0)
    r = sim.run(sc)
    r.save(tmp_path / "run")
    back = Result.load(tmp_path / "run")
    np.testing.assert_array_equal(back.states, r.states)
    assert back.status == r.status and back.cutoff == r.cutoff
    assert back.summary()["t_c"] == r.summary()["t_c"]
