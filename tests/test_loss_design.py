"""Design under packet loss (mjquad.design.loss, the loss block of mjquad.design.lmi, `design --loss`).

At p = 0 the problem is Theorem 1's (same tau_max on cases a-k); the loss block is continuous as its
bound goes to zero; the staleness inequality it rests on holds on sampled signals; the certified
delay falls with p; a fixed-gain certificate is for the given gain; and MuJoCo runs inside the
certified region converge (slow).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from mjquad.control.gains import PRESETS
from mjquad.core.errors import ConfigError
from mjquad.design import lmi, loss
from mjquad.network import topology

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


@pytest.mark.parametrize("case", list("abcdefghijk"))
def test_at_p_zero_the_loss_lmi_is_theorem_1(case):
    """The problem posed is Theorem 1's own (the same cached LMI), so its tau_max is Theorem 1's:
    the thesis's Tables 5.2-5.4 within 2 ms (THESIS.md), and equal to `lmi.tau_max` on e and f."""
    from mjquad.thesis.constants import TAU_MAX_MS

    top = topology.case(case)
    bound = loss.loss_bound(top, 0.0, 20.0)
    assert bound.run == 0 and bound.gain == 0.0
    got = lmi.tau_max(top, loss=bound)
    assert lmi.problem(top, lmi.XY, loss_gain=bound.gain).lmi() is lmi.problem(top, lmi.XY).lmi()
    assert got.tau_max * 1000 == pytest.approx(TAU_MAX_MS[case], abs=2.0)
    if case in "ef":
        thm1 = lmi.tau_max(top)
        assert (got.z.tau_max, got.xy.tau_max) == (thm1.z.tau_max, thm1.xy.tau_max)


@pytest.mark.parametrize("case", ["e", "f"])
def test_the_loss_block_is_continuous_as_its_bound_vanishes(case):
    top = topology.case(case)
    thm1 = lmi.tau_max(top)
    for sub, ref in ((lmi.Z, thm1.z.tau_max), (lmi.XY, thm1.xy.tau_max)):
        prob = lmi.problem(top, sub, loss_gain=1e-10)
        assert prob.lmi().spec.loss
        assert lmi.subsystem_tau_max(prob, guess=ref).tau_max == pytest.approx(ref, abs=1.5e-3)  # one grid step


def test_the_run_bound_is_the_smallest_the_union_bound_allows():
    top = topology.case("f")
    for p, rate in ((0.1, 20.0), (0.5, 20.0), (0.3, 1000.0), (0.9, 10.0)):
        b = loss.loss_bound(top, p, rate, 120.0, 0.99)
        em = b.channels * 120.0 * rate
        assert em * p ** (b.run + 1) <= 0.01 < em * p ** b.run
        assert b.age == b.run / rate and b.coupling == 6.0 and b.channels == 6
    d = loss.loss_bound(topology.case("d"), 0.5, 20.0)  # no follower links: the losses cannot destabilise
    assert d.run == 0 and d.coupling == 0.0


def test_the_staleness_inequality_holds_on_sampled_signals():
    """int |x(t) - x(t - a(t))|^2 <= a_bar^2 int |x'|^2 for held messages with loss runs <= delta."""
    rng = np.random.default_rng(3)
    h, dt, n = 0.05, 1e-3, 60_000  # 20 Hz messages, a 1 kHz grid, 60 s
    t = np.arange(n) * dt
    freqs = rng.uniform(0.05, 3.0, 8)
    x = sum(np.sin(2 * np.pi * f * t + rng.uniform(0, 6)) / (1 + f) for f in freqs)
    xd = np.gradient(x, dt)
    for p, delta in ((0.3, 6), (0.6, 12)):
        lost = rng.random(n // 50 + 1) < p
        run = 0
        for k in range(len(lost)):  # cap the runs at delta, as the certificate assumes
            run = run + 1 if lost[k] else 0
            if run > delta:
                lost[k], run = False, 0
        held_k = np.zeros(len(lost), dtype=int)
        for k in range(1, len(lost)):
            held_k[k] = held_k[k - 1] if lost[k] else k
        slot = (t / h).astype(int)
        extra = (slot - held_k[slot]) * h  # the age a loss run adds
        idx = np.clip(np.round((t - extra) / dt).astype(int), 0, n - 1)
        w = x - x[idx]
        assert np.sum(w * w) * dt <= (delta * h) ** 2 * np.sum(xd * xd) * dt
        assert np.sum(w * w) > 0


def test_the_certified_delay_falls_with_loss_and_a_given_gain_is_certified_as_given():
    top, g = topology.case("f"), PRESETS["thesis-f-0.5"]
    best = [lmi.tau_max(top, loss=loss.loss_bound(top, p, 20.0)).tau_max for p in (0.0, 0.1, 0.3)]
    assert best[0] > best[1] > best[2] > 0  # measured: 0.768, 0.543, 0.373 s
    bound = loss.loss_bound(top, 0.1, 20.0)
    given = lmi.tau_max(top, loss=bound, gains=g)
    assert 0 < given.tau_max <= best[1]  # measured: 0.495 s
    prob = lmi.problem(top, lmi.XY, loss_gain=bound.gain, fixed_k=g.k4)
    r = prob.solve(given.xy.tau_max)
    assert r.feasible and r.k == pytest.approx(g.k4, rel=1e-6)
    assert not prob.solve(given.xy.tau_max + 0.002).feasible


def test_designed_gains_under_loss_are_certified_where_they_were_designed():
    top = topology.case("f")
    bound = loss.loss_bound(top, 0.3, 20.0)
    g = lmi.design_gains(top, 0.3, loss=bound)
    assert g.provenance["loss"]["run"] == bound.run == 11
    assert lmi.tau_max(top, loss=bound, gains=g).tau_max >= 0.3
    with pytest.raises(Exception, match="under loss p = 0.3"):
        lmi.design_gains(top, 0.5, loss=bound)  # above the certified 0.373 s


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "mjquad", "design", "--topology", "f", *args],
                          capture_output=True, text=True, timeout=120, env=ENV)


def test_cli_design_loss_json_reports_tau_max_and_the_bound():
    p = _cli("--loss", "0.3", "--message-rate", "20", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["tau_max"] == pytest.approx(0.373, abs=1e-9) and d["loss"]["run"] == 11 and d["designed"] is None
    p = _cli("--loss", "0", "--json")
    assert p.returncode == 0 and json.loads(p.stdout)["tau_max"] == 0.768  # Theorem 1 on f (thesis: 768 ms)


@pytest.mark.parametrize("args, needle", [
    (["--loss", "1.0"], "--loss = 1.0"),
    (["--loss", "-0.1"], "--loss = -0.1"),
    (["--loss", "nan"], "--loss"),
    (["--loss", "0.1", "--message-rate", "0"], "--message-rate = 0"),
    (["--loss", "0.1", "--confidence", "1"], "--confidence = 1"),
    (["--loss", "0.1", "--time-varying", "--gamma", "0.01", "--s", "0.1"], "--loss extends Theorem 1"),
    (["--loss", "0.1", "--gains", "thesis-f-0.5", "--tau", "0.3"], "give one of them"),
    (["--tau", "0.5", "--gains", "thesis-f-0.5"], "go with --loss"),
    (["--loss", "0.1", "--gains", "nope"], "gains 'nope'"),
])
def test_cli_design_loss_bad_input_is_one_line_exit_2(args, needle):
    p = _cli(*args)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and needle in p.stderr, p.stderr
    assert p.stdout == "" and "Traceback" not in p.stderr


def test_loss_bound_refuses_bad_values_in_one_line():
    top = topology.case("f")
    for kw in ({"p": 1.5}, {"p": 0.1, "message_rate": -1.0}, {"p": 0.1, "duration": math.inf}):
        with pytest.raises(ConfigError) as e:
            loss.loss_bound(top, **{"message_rate": 20.0, **kw})
        assert "\n" not in str(e.value)


@pytest.mark.slow
def test_mujoco_runs_inside_the_certified_region_converge():
    """Gains designed at 0.3 s for 30 % loss of 20 Hz messages; runs at 0.9x the delay certified for
    them at each loss rate, two seeds each, converge (the map's fast settings: Euler at 200 Hz)."""
    from mjquad.scenario import config as C
    from mjquad.sim import loop

    top = topology.case("f")
    g = lmi.design_gains(top, 0.3, loss=loss.loss_bound(top, 0.3, 20.0))
    for p in (0.1, 0.3, 0.5):
        tau = lmi.tau_max(top, loss=loss.loss_bound(top, p, 20.0), gains=g).tau_max
        assert tau > 0.1, p
        for seed in (0, 1):
            sc = C.override(C.preset("thesis-f"), {
                "integrator": "Euler", "physics_rate": 200.0, "control_rate": 200.0, "network.semantics": "packet",
                "network.message_rate": 20.0, "network.loss.model": "bernoulli", "network.loss.p": p,
                "network.delay.tau": 0.9 * tau, "seed": seed, "duration": 150.0})
            r = loop.run(sc, gains=g)
            assert r.status == "completed" and r.summary()["t_c"] is not None, (p, seed, tau, r.status)
            assert sum(r.channels["dropped"]) > 0.5 * p * sum(r.channels["sent"])  # the losses happened


def test_cli_scan_loss_writes_the_curve_and_refuses_bad_input_leaving_nothing(tmp_path):
    out = tmp_path / "scan"
    p = subprocess.run([sys.executable, "-m", "mjquad", "scan", "loss", "--topology", "f", "--out", str(out),
                        "--ps", "0.3", "--message-rate", "20", "--gains", "thesis-f-0.5", "--workers", "1"],
                       capture_output=True, text=True, timeout=300, env=ENV)
    assert p.returncode == 0, p.stderr
    d = np.load(out / "loss_scan.npz")
    assert d["tau_max"].tolist() == [0.373] and d["tau_gains"].tolist() == [0.23] and d["runs"].tolist() == [11]
    assert (out / "loss_scan.png").stat().st_size > 10_000
    for args, needle in ((["--ps", "0,1.0"], "--ps: 1.0"), (["--message-rate", "0"], "--message-rate = 0"),
                         (["--gains", "zzz"], "gains 'zzz'")):
        bad = tmp_path / f"bad{len(args[1])}"
        p = subprocess.run([sys.executable, "-m", "mjquad", "scan", "loss", "--topology", "f", "--out", str(bad), *args],
                           capture_output=True, text=True, timeout=120, env=ENV)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and needle in p.stderr, p.stderr
        assert not bad.exists()
