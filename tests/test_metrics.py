import numpy as np
import pytest

from mjquad.core import metrics


def _states(pos):
    s = np.zeros(pos.shape[:-1] + (12,))
    s[..., :3] = pos
    return s


def test_consensus_error_is_mean_follower_distance():
    pos = np.array([[[0, 0, 0], [3, 4, 0], [0, 0, 2]]], dtype=float)
    assert metrics.consensus_error(_states(pos))[0] == pytest.approx((5 + 2) / 2)


def test_consensus_time_interpolates_the_last_crossing():
    t = np.arange(0, 10.0, 1.0)
    e = np.array([5, 4, 3, 0.5, 2, 0.9, 0.5, 0.2, 0.1, 0.05])
    assert metrics.consensus_time(t, e, 1.0) == pytest.approx(4 + (2 - 1) / (2 - 0.9))
    assert metrics.consensus_time(t, e, 10.0) == 0.0
    assert metrics.consensus_time(t, np.ones(10) * 3, 1.0) is None  # never settles


def test_l2_norm_of_an_exponential():
    t = np.linspace(0, 10, 100001)
    e = np.exp(-t)
    assert metrics.l2_norm(t, e) == pytest.approx(np.sqrt(0.5 * (1 - np.exp(-20))), rel=1e-8)


def test_min_separation_and_tilt():
    pos = np.zeros((3, 3, 3))
    pos[:, 1, 0] = [5, 2, 1]
    pos[:, 2, 1] = [4, 4, 4]
    assert metrics.min_separation(_states(pos)) == pytest.approx(1.0)
    s = np.zeros((4, 2, 12))
    s[:, 1, 3] = np.radians([30, 0, 2, 1])  # roll
    m = metrics.summarize(np.arange(4.0), s, None, 0.1)
    assert m["max_tilt_deg"] == pytest.approx(30)
    assert m["late_max_tilt_deg"] == pytest.approx(2)  # t >= 1.5 s


def test_min_separation_of_a_large_fleet_uses_nearest_neighbours_and_agrees_with_all_pairs(monkeypatch):
    rng = np.random.default_rng(3)
    s = rng.normal(size=(4, 700, 12)) * 20.0
    s[2, 5, 0] = np.nan  # a diverged frame is skipped by both routes
    tree = metrics.min_separation(s)  # 700 > DENSE_SEPARATION_MAX: the k-d tree route
    finite = s[[0, 1, 3]]
    pos = finite[..., :3]
    d = np.linalg.norm(pos[:, :, None, :] - pos[:, None, :, :], axis=-1)
    d[:, np.arange(700), np.arange(700)] = np.inf
    assert tree == pytest.approx(float(d.min()), rel=1e-12)
