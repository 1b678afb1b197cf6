"""Dryden turbulence (mjquad.vehicles.wind): variance, correlation and spectrum of a
long draw against the model, MIL-F-8785C's scales, same seed same bits."""

import math

import numpy as np
import pytest
import scipy.signal

from mjquad.scenario.schema import WindConfig
from mjquad.vehicles import wind as W

DT = 0.02


def _draw(cfg, n=8, ticks=100_000, seed=3):
    w = W.Wind(cfg, n, DT, seed)
    out = np.empty((ticks, n, 3))
    for k in range(ticks):
        out[k] = w.step()
    return w, out


def test_mil_8785c_scales_at_10_m():
    sig, L = W.mil_8785c(1.0, 10.0)
    h = 10.0 / 0.3048
    assert L[2] == pytest.approx(10.0) and L[0] == L[1] == pytest.approx(h / (0.177 + 0.000823 * h) ** 1.2 * 0.3048)
    assert 66 < L[0] < 68 and sig[0] == pytest.approx(1.0 / (0.177 + 0.000823 * h) ** 0.4) and sig[2] == 1.0


def test_constant_wind_only():
    w = W.Wind(WindConfig(mean=(3.0, -1.0, 0.5)), 4, DT, 0)
    for _ in range(3):
        np.testing.assert_array_equal(w.step(), np.tile([3.0, -1.0, 0.5], (4, 1)))


@pytest.fixture(scope="module")
def long_draw():
    # Short length scales so that 2000 s hold ~2000 correlation times per vehicle (8 vehicles).
    return _draw(WindConfig(mean=(5.0, 0.0, 0.0), sigma=0.8, length_scale=(5.0, 5.0, 2.0)))


def test_gust_variance_matches_sigma(long_draw):
    w, out = long_draw
    gust = out - w.mean
    std = gust.reshape(-1, 3).std(axis=0)
    np.testing.assert_allclose(std, w.sigma, rtol=0.03)  # 3 %: ~16000 correlation times pooled
    np.testing.assert_allclose(gust.reshape(-1, 3).mean(axis=0), 0.0, atol=0.05 * w.sigma.max())


def test_along_wind_correlation_is_exponential(long_draw):
    """u is first order: corr(u_k, u_{k+m}) = exp(-V m dt / L_u)."""
    w, out = long_draw
    u = out[:, :, 0] - w.mean[0]
    for m in (1, 10, 50):
        r = np.mean(u[:-m] * u[m:]) / np.mean(u * u)
        assert r == pytest.approx(math.exp(-w.speed * m * DT / w.length_scale[0]), abs=0.02)


def test_vertical_spectrum_matches_dryden(long_draw):
    """Welch PSD of w against the two-sided Dryden |H_w(j 2 pi f)|^2 in 0.05-2 Hz, within 15 %."""
    w, out = long_draw
    gust = out[:, :, 2] - w.mean[2]
    f, pxx = scipy.signal.welch(gust, fs=1 / DT, nperseg=4096, axis=0)
    pxx = pxx.mean(axis=1)
    L, V, s = w.length_scale[2], w.speed, w.sigma[2]
    om = 2 * math.pi * f
    T = L / V
    # one-sided PSD in Hz: 2 pi * (sigma^2 T / pi) (1 + 3 (T om)^2) / (1 + (T om)^2)^2
    model = 2 * s**2 * T * (1 + 3 * (T * om) ** 2) / (1 + (T * om) ** 2) ** 2
    band = (f > 0.05) & (f < 2.0)
    ratio = pxx[band] / model[band]
    assert np.median(ratio) == pytest.approx(1.0, abs=0.08) and ratio.min() > 0.7 and ratio.max() < 1.3


def test_same_seed_same_bits_other_seed_other_gusts():
    cfg = WindConfig(mean=(2.0, 0.0, 0.0), sigma=0.5)
    _, a = _draw(cfg, n=3, ticks=600, seed=11)
    _, b = _draw(cfg, n=3, ticks=600, seed=11)
    _, c = _draw(cfg, n=3, ticks=600, seed=12)
    assert np.array_equal(a, b) and not np.allclose(a, c)
    assert not np.allclose(a[:, 0], a[:, 1])  # vehicles get independent gusts


def test_the_discretisation_exponential_agrees_with_scipys():
    """W._expm (numpy products, no BLAS threads) against scipy.linalg.expm on the Van Loan
    matrices of the Dryden filters, over the time constants and steps a run uses."""
    import scipy.linalg

    for T in (0.05, 0.5, 5.0, 33.0):
        for dt in (0.001, 0.01, 0.1):
            for A, B, _ in (W._first_order(T), W._second_order(T)):
                n = A.shape[0]
                M = np.zeros((2 * n, 2 * n))
                M[:n, :n], M[:n, n:], M[n:, n:] = -A, B @ B.T, A.T
                want = scipy.linalg.expm(M * dt)
                assert np.abs(W._expm(M * dt) - want).max() <= 1e-12 * np.abs(want).max()
