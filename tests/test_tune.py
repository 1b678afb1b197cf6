"""Gains tuned on the exact delay margin (mjquad.design.tune, ``mjquad tune``).

The decay rate comes from the rightmost characteristic root, found by a Chebyshev discretisation of
the delay system and polished by Newton steps: checked against the polynomial roots at tau = 0,
against a much finer discretisation, and against the exact margin (the root crosses the axis there).
The search is checked by what it promises (the tuned margin is no smaller than the LMI design's at
no slower decay, and the other way round), and MuJoCo brackets one tuned margin at 0.9x and 1.1x.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mjquad.control.gains import PRESETS, Gains
from mjquad.design import margin, tune
from mjquad.network import topology

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
CASES = [("e", "thesis-tv-e"), ("f", "thesis-f-0.5"), ("e", "thesis-e-0.1"), ("ring:6", "thesis-ring6-0.3")]


@pytest.mark.parametrize("case, name", CASES)
def test_the_rightmost_root_crosses_the_axis_at_the_exact_margin(case, name):
    top, g = topology.case(case) if ":" not in case else topology.resolve(case), PRESETS[name]
    lam = margin.loop_eigenvalues(top)
    m = margin.delay_margin(top, g)
    for local, k, mm in ((g.l2, g.k2, m.z.margin), (g.l4, g.k4, m.xy.margin)):
        assert tune.abscissa(local, k, lam, 0.98 * mm) < 0 < tune.abscissa(local, k, lam, 1.02 * mm)
        # at tau = 0 the roots are the polynomial's
        poly = max(np.roots(np.polysub(*margin.characteristic(local, k, x))).real.max() for x in lam)
        assert tune.abscissa(local, k, lam, 0.0) == pytest.approx(poly, abs=1e-12)


@pytest.mark.parametrize("tau", [0.05, 0.3, 0.8, 1.5])
@pytest.mark.parametrize("lag", [0.0, 0.05])
def test_the_discretisation_agrees_with_a_three_times_finer_one(tau, lag):
    g = PRESETS["thesis-f-0.5"]
    for lam in (-0.586, -2.0, -4.0):
        for local, k in ((g.l2, g.k2), (g.l4, g.k4)):
            d, q = margin.characteristic(local, k, lam, lag)
            coarse, fine = tune.rightmost_root(d, q, tau), tune.rightmost_root(d, q, tau, nodes=48)
            assert coarse.real == pytest.approx(fine.real, abs=1e-9)
            assert abs(np.polyval(d, coarse) - np.polyval(q, coarse) * np.exp(-coarse * tau)) < 1e-9  # a root


@pytest.mark.slow
def test_decay_objective_keeps_the_margin_and_decays_faster_same_bits_twice():
    top = topology.case("f")
    r = tune.tune(top, 0.5, objective="decay")
    assert r.tuned.margin >= r.lmi.margin - 1e-9 and r.constraint == r.lmi.margin
    assert r.tuned.decay > 1.5 * r.lmi.decay  # measured: 0.163 against 0.096 1/s
    again = tune.tune(top, 0.5, objective="decay")
    assert again.tuned.gains.k2 == r.tuned.gains.k2 and again.tuned.gains.k4 == r.tuned.gains.k4
    # the reported figures are those of the gains (recomputed from scratch)
    fresh = tune.assess(top, Gains(r.tuned.gains.k2, r.tuned.gains.k4), 0.5)
    assert fresh.margin == r.tuned.margin and fresh.decay == r.tuned.decay


def test_cli_tune_json_tuned_margin_at_least_the_lmi_designs_at_the_same_decay():
    p = subprocess.run([sys.executable, "-m", "mjquad", "tune", "--topology", "f", "--json", "--no-run"],
                       capture_output=True, text=True, timeout=300, env=ENV)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert set(d["tuned"]) >= {"gains", "margin", "decay", "t_c"} and set(d["lmi"]) >= {"gains", "margin", "tau_max"}
    assert d["lmi"]["tau_max"] == pytest.approx(0.768, abs=1e-9)  # Theorem 1 on case f (thesis: 768 ms)
    assert d["tuned"]["decay"] >= d["constraint"] - 1e-9 and d["constraint"] == d["lmi"]["decay"]
    assert d["tuned"]["margin"] > 1.3 * d["lmi"]["margin"]  # measured: 2.54 s against 1.64 s
    # the tuned gains' margin, recomputed by `mjquad margin` from the printed gains
    k2, k4 = d["tuned"]["gains"]["k2"], d["tuned"]["gains"]["k4"]
    spec = f"k2={k2[0]!r},{k2[1]!r};k4={','.join(repr(x) for x in k4)}"
    p = subprocess.run([sys.executable, "-m", "mjquad", "margin", "--topology", "f", "--gains", spec, "--json"],
                       capture_output=True, text=True, timeout=120, env=ENV)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["margin"] == pytest.approx(d["tuned"]["margin"], rel=1e-12)


@pytest.mark.parametrize("args, needle", [
    (["--objective", "fast"], "--objective 'fast'"),
    (["--tau", "-1"], "--tau = -1"),
    (["--tau", "nan"], "--tau"),
    (["--motor-tau", "-0.1"], "--motor-tau = -0.1"),
    (["--min-decay", "0"], "--min-decay = 0"),
    (["--objective", "decay", "--min-decay", "0.1"], "--min-decay goes with --objective margin"),
    (["--tau", "5"], "5"),  # beyond Theorem 1's tau_max on f (0.768 s): no LMI design to start from
])
def test_cli_tune_bad_input_is_one_line_exit_2(args, needle):
    p = subprocess.run([sys.executable, "-m", "mjquad", "tune", "--topology", "f", "--no-run", *args],
                       capture_output=True, text=True, timeout=120, env=ENV)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert len(p.stderr.strip().splitlines()) == 1 and needle in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert p.stdout == ""


def test_cli_tune_unknown_topology_is_one_line():
    p = subprocess.run([sys.executable, "-m", "mjquad", "tune", "--topology", "zz", "--no-run"],
                       capture_output=True, text=True, timeout=120, env=ENV)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "zz" in p.stderr, p.stderr


# Case f, objective margin, measured: the tuned gains' exact margin is 2.542 s (the z loop at the
# largest |lambda| = 4); at 0.9x its rightmost root is at -0.019/s (x, y), at 1.1x +0.023/s (z).
TUNED_F = Gains((0.15292552183006852, 0.1250689999361296),
                (0.8625430493493116, 1.1343763205859587, 2.788288744516187, 0.008229953179916837), name="tuned-f")
NEAR = ((0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (0.0, 1.0, 1.5), (0.0, -1.0, 1.0))  # one follower 0.5 m up: z excited


def test_the_bracketed_gains_are_what_tune_finds():
    m = tune.assess(topology.case("f"), TUNED_F, 0.5)
    assert m.margin == pytest.approx(2.5418, abs=1e-3) and m.margin_z == m.margin


def _bracket_run(frac: float):
    from mjquad.scenario import config as C
    from mjquad.sim import loop

    m = tune.assess(topology.case("f"), TUNED_F, 0.5).margin
    sc = C.override(C.preset("thesis-f"), {"network.delay.tau": frac * m, "duration": 300.0, "record_rate": 10.0})
    sc = dataclasses.replace(sc, initial=dataclasses.replace(sc.initial, preset=None, positions=NEAR))
    r = loop.run(sc, gains=TUNED_F)
    e, t = r.consensus_error, r.times
    return r, [float(e[(t >= a) & (t < a + 50)].max()) for a in (50, 100, 150, 200, 250)]


@pytest.mark.slow
def test_mujoco_brackets_the_tuned_margin():
    below, env = _bracket_run(0.9)  # measured envelopes: 0.041, 0.014, 0.0048, 0.0018, 0.00066 m
    assert below.status == "completed" and below.summary()["t_c"] is not None
    assert all(b < 0.5 * a for a, b in zip(env, env[1:])), env
    above, env = _bracket_run(1.1)  # measured: 1.58, 2.89, 3.15, 3.19, 3.20 m (grows, then a bounded swing)
    assert above.summary()["t_c"] is None
    assert env[1] > 1.5 * env[0] and min(env) > 1.0, env


@pytest.mark.slow
@pytest.mark.parametrize("case", list("abcdefghijk"))
def test_every_catalogue_case_tunes_to_at_least_the_lmi_margin_at_the_same_decay(case):
    r = tune.tune(topology.case(case), 0.5)
    assert r.tuned.margin >= r.lmi.margin and r.tuned.decay >= r.lmi.decay - 1e-9
    assert r.tuned.margin > 1.2 * r.lmi.margin  # measured: 1.29x (a) to 6.5x (d)
