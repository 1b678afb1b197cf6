"""Measured states (mjquad.vehicles.sensors): noise std and bias from samples,
sample-and-hold at the sensor rate, latency as a shift, seeded bits."""

import numpy as np
import pytest

from mjquad.core.rotation import body_rate_to_euler_rate
from mjquad.scenario.schema import SensingConfig
from mjquad.vehicles import sensors as S

N = 4


def _truth(k):
    """A known, moving true state at tick k: every component a different function of k."""
    s = np.zeros((N, 12))
    s[:, 0:3] = k * 0.001 + np.arange(N)[:, None]
    s[:, 3:6] = 0.1 * np.sin(k * 0.01 + np.arange(3))
    s[:, 6:9] = k * 0.002
    nu = np.tile(0.05 * np.cos(k * 0.02 + np.arange(3)), (N, 1))
    s[:, 9:12] = body_rate_to_euler_rate(s[:, 3:6], nu)
    return s, nu


def test_noise_std_and_bias_measured_from_samples():
    cfg = SensingConfig(position_noise=0.02, attitude_noise=0.003, velocity_noise=0.05, rate_noise=0.01,
                        position_bias=(0.1, -0.2, 0.3), attitude_bias=(0.01, 0.0, -0.02),
                        velocity_bias=(0.0, 0.5, 0.0), rate_bias=(0.001, 0.002, 0.003))
    sens = S.Sensors(cfg, N, 1000.0, seed=1)
    err = np.empty((10_000, N, 12))
    for k in range(len(err)):
        s, nu = _truth(k)
        m, m_nu = sens(k, s, nu)
        err[k, :, 0:9] = m[:, 0:9] - s[:, 0:9]
        err[k, :, 9:12] = m_nu - nu
        np.testing.assert_allclose(m[:, 9:12], body_rate_to_euler_rate(m[:, 3:6], m_nu), rtol=1e-12)
    e = err.reshape(-1, 12)
    std = np.repeat([0.02, 0.003, 0.05, 0.01], 3)
    bias = np.concatenate([cfg.position_bias, cfg.attitude_bias, cfg.velocity_bias, cfg.rate_bias])
    np.testing.assert_allclose(e.std(axis=0), std, rtol=0.02)  # 40000 samples: 0.35 % standard error
    assert np.all(np.abs(e.mean(axis=0) - bias) < 4 * std / np.sqrt(len(e)))  # 4 standard errors
    assert abs(np.corrcoef(e[:-N, 0], e[N:, 0])[0, 1]) < 0.02  # white from sample to sample


def test_sample_and_hold_at_the_sensor_rate():
    sens = S.Sensors(SensingConfig(rate=100.0), N, 1000.0, seed=0)  # a sample every 10 ticks
    for k in range(35):
        s, nu = _truth(k)
        m, m_nu = sens(k, s, nu)
        held, hnu = _truth(10 * (k // 10))
        np.testing.assert_array_equal(m[:, 0:9], held[:, 0:9])
        np.testing.assert_array_equal(m_nu, hnu)


@pytest.mark.parametrize("rate", [None, 250.0])
def test_latency_is_a_shift(rate):
    sens = S.Sensors(SensingConfig(latency=0.012, rate=rate), N, 1000.0, seed=0)  # 12 ticks
    period = 1 if rate is None else 4
    for k in range(60):
        s, nu = _truth(k)
        m, _ = sens(k, s, nu)
        src = max(((k - 12) // period) * period, 0)  # the newest sample at least 12 ticks old
        np.testing.assert_array_equal(m[:, 0:9], _truth(src)[0][:, 0:9])


def test_same_seed_same_bits():
    cfg = SensingConfig(position_noise=0.01, rate_noise=0.01)
    runs = []
    for seed in (7, 7, 8):
        sens = S.Sensors(cfg, N, 500.0, seed)
        runs.append(np.array([sens(k, *_truth(k))[0] for k in range(300)]))
    assert np.array_equal(runs[0], runs[1]) and not np.allclose(runs[0], runs[2])
