"""Exact delay margin: residuals on the characteristic equation and a direct DDE simulation."""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

from mjquad.design import margin
from mjquad.network import topology
from mjquad.control.gains import PRESETS, Gains


def _char(local_gain, k, lam, s, tau):
    """d(s) - lam k(s) exp(-s tau) of the loop e' = (A + B l) e + lam B k e(t - tau)."""
    n = len(local_gain)
    d = s**n - sum(local_gain[j] * s**j for j in range(n))
    q = lam * sum(k[j] * s**j for j in range(n))
    return d - q * cmath.exp(-s * tau)


def _simulate_growth(local_gain, k, lam, tau, t_end=80.0, dt=2e-3):
    """Ratio of the late to the early envelope of a forward-Euler DDE run (> 1: growing)."""
    n = len(local_gain)
    a = np.eye(n, k=1)
    a[-1] += np.asarray(local_gain)
    bk = np.zeros((n, n))
    bk[-1] = lam * np.asarray(k)
    lag = int(round(tau / dt))
    steps = int(t_end / dt)
    x = np.zeros((steps + 1, n))
    x[: lag + 1] = 1.0  # constant initial history
    for i in range(lag, steps):
        x[i + 1] = x[i] + dt * (a @ x[i] + bk @ x[i - lag])
    # Drop the s = 0 direction: l[0] = 0 gives A + B l a zero pole, so compare increments.
    v = np.abs(np.diff(x[:, 0]))
    q = len(v) // 4
    return v[-q:].max() / v[q: 2 * q].max()


@pytest.mark.parametrize("name,case", [("thesis-f-0.5", "f"), ("thesis-e-0.5", "e"), ("thesis-ring6-0.3", "ring:6")])
def test_margin_root_is_on_the_imaginary_axis(name, case):
    g = PRESETS[name]
    m = margin.delay_margin(topology.resolve(case), g)
    for sub, lg, k in ((m.z, g.l2, g.k2), (m.xy, g.l4, g.k4)):
        s = 1j * sub.omega
        scale = abs(s) ** len(lg) + 1
        assert abs(_char(lg, k, sub.critical_eigenvalue, s, sub.margin)) < 1e-8 * scale


def test_every_eigenvalue_is_used():
    top = topology.case("f")
    m = margin.delay_margin(top, PRESETS["thesis-f-0.5"])
    assert len(m.z.loops) == top.n_agents - 1
    assert m.margin == min(l.margin for l in m.z.loops + m.xy.loops)


def test_simulation_decays_below_and_grows_above_margin():
    g = PRESETS["thesis-e-0.5"]
    m = margin.delay_margin(topology.case("e"), g)
    lam = m.z.critical_eigenvalue.real
    assert _simulate_growth(g.l2, g.k2, lam, 0.9 * m.z.margin) < 1
    assert _simulate_growth(g.l2, g.k2, lam, 1.1 * m.z.margin) > 1


def test_unstable_at_zero_is_flagged():
    g = Gains((-1.0, 0.5), PRESETS["thesis-e-0.5"].k4)  # negative k2[0]: the z loop is unstable
    m = margin.delay_margin(topology.case("e"), g)
    assert not m.z.stable_at_zero and m.z.margin == 0.0 and m.margin == 0.0
    assert m.as_dict()["stable_at_zero"] is False


def test_delay_independent_stability_is_infinite():
    r = margin.loop_margin((-1.0, -2.0), (0.1, 0.0), -1.0)  # tiny coupling: |q/d| < 1 at every w
    assert r.stable_at_zero and math.isinf(r.margin) and r.crossovers == ()


def test_stability_switch_detected():
    # A weakly damped oscillator with delayed stiffness: the classic case of stability switches.
    lg, k, lam = (-1.0, -0.1), (0.5, 0.0), -1.0
    r = margin.loop_margin(lg, k, lam)
    assert r.stable_at_zero and r.stable_again_at is not None and r.stable_again_at > r.margin
    assert _simulate_growth(lg, k, lam, 0.5 * r.margin, t_end=150) < 1
    assert _simulate_growth(lg, k, lam, 0.5 * (r.margin + r.stable_again_at), t_end=150) > 1
    next_loss = r.margin + 2 * math.pi / r.omega  # the destabilising crossing's next passage
    assert r.stable_again_at < next_loss
    assert _simulate_growth(lg, k, lam, 0.5 * (r.stable_again_at + next_loss), t_end=300) < 1
    sub = margin.subsystem_margin("z", lg, k, [lam])
    assert sub.stability_switches


def test_directed_complex_eigenvalues():
    a = np.array([[0, 0, 0, 0], [1, 0, 0, 1], [0, 1, 0, 0], [0, 0, 1, 0]], dtype=float)
    top = topology.from_adjacency(a, "directed")
    m = margin.delay_margin(top, PRESETS["thesis-e-0.1"])
    assert any(abs(l.eigenvalue.imag) > 1e-6 for l in m.z.loops)
    for l in m.z.loops:
        if math.isfinite(l.margin) and l.margin > 0:
            val = min(abs(_char(PRESETS["thesis-e-0.1"].l2, PRESETS["thesis-e-0.1"].k2, l.eigenvalue, sg * 1j * l.omega, l.margin)) for sg in (1, -1))
            assert val < 1e-8


def test_margin_refused_above_its_size_limit():
    from mjquad.core.errors import TopologyError

    top = topology.ring(margin.MARGIN_MAX_AGENTS + 1)
    with pytest.raises(TopologyError, match=rf"{margin.MARGIN_MAX_AGENTS + 1} agents") as exc:
        margin.delay_margin(top, PRESETS["thesis-ring6-0.3"])
    assert "\n" not in str(exc.value) and "taumax" in str(exc.value)
