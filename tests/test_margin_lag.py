"""Exact delay margin with a first-order actuator lag.

Checked by residuals on the lagged characteristic equation and by a direct simulation of the
linear delayed system with the lag as an extra state, on both sides of the margin.
"""

from __future__ import annotations

import cmath
import dataclasses
import json
import math

import numpy as np
import pytest

from mjquad.cli.app import main
from mjquad.control.gains import PRESETS
from mjquad.core.errors import ConfigError
from mjquad.design import margin
from mjquad.network import topology

LAGS = (0.0, 0.0125, 0.025, 0.05, 0.1, 0.15)  # s, the table's grid


def _char(local_gain, k, lam, s, tau, lag):
    """(lag s + 1) s^n - l(s) - lam k(s) exp(-s tau): the loop with its input behind the lag."""
    n = len(local_gain)
    d = (lag * s + 1) * s**n - sum(local_gain[j] * s**j for j in range(n))
    q = lam * sum(k[j] * s**j for j in range(n))
    return d - q * cmath.exp(-s * tau)


def _simulate_growth(local_gain, k, lam, tau, lag, t_end=80.0, dt=1e-3):
    """Late over early envelope of the chain's increments in a forward-Euler run (> 1: growing).

    State ``[e_0 .. e_(n-1), a]``: ``e_(n-1)' = a`` and ``lag a' = l e + lam k e(t - tau) - a``;
    ``lag = 0``: no actuator state, ``e_(n-1)' = l e + lam k e(t - tau)``.
    """
    n = len(local_gain)
    m = n + 1 if lag > 0 else n
    a, bk = np.eye(m, k=1), np.zeros((m, m))  # a chain of integrators, the actuator state last
    if lag > 0:
        a[n, :n], a[n, n], bk[n, :n] = np.asarray(local_gain) / lag, -1.0 / lag, lam * np.asarray(k) / lag
    else:
        a[n - 1] += np.asarray(local_gain)
        bk[n - 1] = lam * np.asarray(k)
    delay = int(round(tau / dt))
    steps = int(t_end / dt)
    x = np.zeros((steps + 1, m))
    x[: delay + 1, :n] = 1.0  # constant initial history, actuator at rest
    for i in range(delay, steps):
        x[i + 1] = x[i] + dt * (a @ x[i] + bk @ x[i - delay])
    v = np.abs(np.diff(x[:, 0]))  # increments: l[0] = 0 leaves a zero pole in the local loop
    q = len(v) // 4
    return v[-q:].max() / v[q: 2 * q].max()


@pytest.mark.parametrize("name,case", [("thesis-f-0.5", "f"), ("thesis-e-0.5", "e"), ("thesis-ring6-0.3", "ring:6")])
def test_zero_lag_is_the_ideal_margin_bit_for_bit(name, case):
    top = topology.resolve(case)
    ideal, zero = margin.delay_margin(top, PRESETS[name]), margin.delay_margin(top, PRESETS[name], 0.0)
    assert dataclasses.astuple(ideal) == dataclasses.astuple(zero)


def test_zero_lag_keeps_the_previous_version_numbers():
    # printed by the version before the lag existed (mjquad margin --topology f --gains thesis-f-0.5 --json)
    m = margin.delay_margin(topology.case("f"), PRESETS["thesis-f-0.5"], 0.0)
    assert m.z.margin == pytest.approx(1.4915907188933566, rel=1e-12)
    assert m.xy.margin == pytest.approx(2.907649933099042, rel=1e-12)


@pytest.mark.parametrize("lag", LAGS[1:])
@pytest.mark.parametrize("name,case", [("thesis-f-0.5", "f"), ("thesis-e-0.6", "e"), ("thesis-tv-e", "e")])
def test_lagged_margin_puts_a_root_on_the_imaginary_axis(name, case, lag):
    g = PRESETS[name]
    m = margin.delay_margin(topology.resolve(case), g, lag)
    assert m.motor_tau == lag
    for sub, lg, k in ((m.z, g.l2, g.k2), (m.xy, g.l4, g.k4)):
        assert sub.stable_at_zero and 0 < sub.margin < math.inf
        s = 1j * sub.omega
        scale = lag * abs(s) ** (len(lg) + 1) + abs(s) ** len(lg) + 1
        assert abs(_char(lg, k, sub.critical_eigenvalue, s, sub.margin, lag)) < 1e-8 * scale


def test_margin_falls_with_the_lag_on_thesis_f_gains():
    margins = [margin.delay_margin(topology.case("f"), PRESETS["thesis-f-0.5"], s).margin for s in LAGS]
    assert all(b < a for a, b in zip(margins, margins[1:])), margins


@pytest.mark.parametrize("name,case,sub", [("thesis-f-0.5", "f", "z"), ("thesis-tv-e", "e", "z")])
def test_linear_dde_with_lag_decays_below_and_grows_above_the_lagged_margin(name, case, sub):
    g, lag = PRESETS[name], 0.1
    m = margin.delay_margin(topology.resolve(case), g, lag)
    s = getattr(m, sub)
    lg, k = (g.l2, g.k2) if sub == "z" else (g.l4, g.k4)
    lam = s.critical_eigenvalue.real
    assert s.margin == m.margin
    assert _simulate_growth(lg, k, lam, 0.9 * s.margin, lag) < 1
    assert _simulate_growth(lg, k, lam, 1.1 * s.margin, lag) > 1
    ideal = margin.delay_margin(topology.resolve(case), g)
    if ideal.margin > 1.1 * m.margin:  # the lag's cost: the same delay converges without the lag
        assert _simulate_growth(lg, k, lam, 1.1 * s.margin, 0.0) < 1


def test_the_lag_moves_the_xy_margin_of_thesis_tv_e_below_z():
    g = PRESETS["thesis-tv-e"]
    m = margin.delay_margin(topology.case("e"), g, 0.15)
    assert m.xy.margin < m.z.margin  # at 0.15 s the x, y chains (higher crossover) set the margin
    lam = m.xy.critical_eigenvalue.real
    assert _simulate_growth(g.l4, g.k4, lam, 0.9 * m.xy.margin, 0.15, t_end=60) < 1
    assert _simulate_growth(g.l4, g.k4, lam, 1.1 * m.xy.margin, 0.15, t_end=60) > 1


def test_negative_or_nan_lag_is_refused():
    for bad in (-0.01, math.nan):
        with pytest.raises(ConfigError, match="motor_tau"):
            margin.delay_margin(topology.case("f"), PRESETS["thesis-f-0.5"], bad)


def test_cli_margin_with_lag(capsys):
    assert main(["margin", "--topology", "f", "--gains", "thesis-f-0.5", "--motor-tau", "0.1", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["motor_tau"] == 0.1
    assert d["margin"] == margin.delay_margin(topology.case("f"), PRESETS["thesis-f-0.5"], 0.1).margin
    assert main(["margin", "--topology", "f", "--gains", "thesis-f-0.5", "--motor-tau", "0,0.05,0.1", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["motor_tau"] for r in rows] == [0.0, 0.05, 0.1] and rows[0]["margin"] > rows[2]["margin"]
    assert main(["margin", "--topology", "f", "--gains", "thesis-f-0.5", "--motor-tau", "0,0.1"]) == 0
    out = capsys.readouterr().out
    assert "| 0.1 | 1.3203 |" in out


@pytest.mark.parametrize("bad", ["-0.1", "x", "0,-1", "inf"])
def test_cli_bad_lag_is_one_line_exit_2(capsys, bad):
    assert main(["margin", "--topology", "f", "--gains", "thesis-f-0.5", "--motor-tau", bad]) == 2
    err = capsys.readouterr().err.strip()
    assert "--motor-tau" in err and "\n" not in err and "Traceback" not in err


def test_python_api_takes_the_lag():
    import mjquad

    m = mjquad.delay_margin("f", "thesis-f-0.5", motor_tau=0.1)
    assert m.margin == margin.delay_margin(topology.case("f"), PRESETS["thesis-f-0.5"], 0.1).margin and m.motor_tau == 0.1
