"""Output feedback: position-only measurement, an onboard observer designed by an LMI, the law on
its estimates (mjquad.design.observer, mjquad.control.observer, ``[observer]``).

The LMI is checked by residuals; the observer by its error against the linear prediction; the
closed loop on MuJoCo by convergence (t_c against full state) and by the separation argument's
claim that the observer loop's exact margin is the plain one, bracketed by runs at 0.9x and 1.1x.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm

from mjquad.control.gains import PRESETS
from mjquad.control.observer import PositionObserver
from mjquad.core.errors import ConfigError
from mjquad.design import margin
from mjquad.design import observer as obs
from mjquad.network import topology
from mjquad.scenario import config as C


@pytest.mark.parametrize("decay, bandwidth", [(2.0, 10.0), (0.5, 20.0), (5.0, 6.0), (1e-2, 1e-1)])
def test_the_lmi_places_the_poles_in_the_strip_and_passes_its_residual_check(decay, bandwidth):
    g = obs.design_observer(decay, bandwidth)
    acl = obs.A - np.outer([g.l1, g.l2], obs.C[0])
    poles = np.linalg.eigvals(acl)
    assert np.all(poles.real < -decay) and np.all(poles.real > -bandwidth), poles
    assert g.max_eig < 0 and sorted(poles.real) == pytest.approx(sorted(p.real for p in g.poles), rel=1e-9)


@pytest.mark.parametrize("decay, bandwidth, needle", [(2.0, 2.0, "observer.bandwidth = 2.0"),
                                                      (0.0, 10.0, "observer.decay = 0.0"),
                                                      (float("nan"), 10.0, "observer.decay")])
def test_bad_observer_rates_are_one_line_errors(decay, bandwidth, needle):
    with pytest.raises(ConfigError, match=needle.replace(".", r"\.")) as e:
        obs.design_observer(decay, bandwidth)
    assert "\n" not in str(e.value)


def test_the_observer_error_follows_the_linear_prediction():
    """A vehicle tilted 10 deg in pitch under hover thrust (a known acceleration), its estimate
    started 0.5 m off: the error is expm((A - L C) t) e0 to within the Euler discretisation."""
    g = obs.design_observer(2.0, 10.0)
    h, n = 1e-3, 3000
    mass, grav = 0.68, 9.8
    att = np.array([[0.0, np.radians(10.0), 0.3]])
    thrust = np.array([mass * grav / np.cos(att[0, 1])])
    est = PositionObserver(g.l1, g.l2, h, mass, grav, np.array([[0.5, 0.0, 1.0]]))
    p, v = np.array([[0.0, 0.0, 1.0]]), np.zeros((1, 3))
    from mjquad.core.rotation import euler_to_matrix

    a = (thrust / mass)[:, None] * euler_to_matrix(att)[..., :, 2] - np.array([0, 0, grav])
    acl = obs.A - np.outer([g.l1, g.l2], obs.C[0])
    for k in range(1, n + 1):
        est.advance(p, att, thrust)
        p, v = p + h * v + 0.5 * h * h * a, v + h * a
        if k % 500 == 0:
            want = expm(acl * k * h) @ np.array([0.5, 0.0])
            got = np.array([est.p[0, 0] - p[0, 0], est.v[0, 0] - v[0, 0]])
            assert got == pytest.approx(want, abs=0.02 * 0.5)
    assert abs(est.p[0, 0] - p[0, 0]) < 0.5 * np.exp(-2.0 * n * h)  # at least the designed decay
    assert np.abs(est.p[0, 1:] - p[0, 1:]).max() < 1e-9 and np.abs(est.v - v)[0, 1:].max() < 1e-9


def test_the_observer_loop_margin_is_the_plain_one_by_separation():
    top, g = topology.case("f"), PRESETS["thesis-f-0.5"]
    loop_margin, plain = obs.observer_loop_margin(top, g, obs.design_observer(2.0, 10.0))
    assert loop_margin == plain.margin == margin.delay_margin(top, g).margin
    assert loop_margin == pytest.approx(1.4916, abs=1e-4)


@pytest.mark.parametrize("changes, needle", [
    ({"observer.state_source": "kalman"}, "observer.state_source"),
    ({"observer.state_source": "observer", "observer.bandwidth": 500.0}, "a tenth of control_rate"),
    ({"observer.decay": 20.0}, "observer.bandwidth = 10.0"),
    ({"observer.initial_error": [0.1, 0.2]}, "observer.initial_error"),
])
def test_observer_keys_are_checked(changes, needle):
    with pytest.raises(ConfigError, match=needle) as e:
        C.override(C.preset("thesis-f"), changes)
    assert "\n" not in str(e.value)


def test_the_observer_table_round_trips_through_toml():
    import tomllib

    sc = C.override(C.preset("thesis-f"), {"observer.state_source": "observer", "observer.initial_error": [0.5, 0, 0]})
    assert C.from_dict(tomllib.loads(C.to_toml(sc))) == sc



def _run(extra: dict, duration: float):
    from mjquad.sim import loop

    sc = C.override(C.preset("thesis-f"), {"duration": duration, **extra})
    return loop.run(sc)


def test_on_mujoco_the_estimate_converges_and_the_fleet_flies_as_on_full_state():
    """10 s of thesis-f, the estimate started 0.5 m off: its error decays at the designed rate (2/s
    or faster); started exact, the fleet flies as on full state (its consensus error within 1 mm:
    the acceleration model is MuJoCo's rigid body but for the held step)."""
    full = _run({}, 10.0)
    exact = _run({"observer.state_source": "observer"}, 10.0)
    assert np.abs(exact.consensus_error - full.consensus_error).max() < 1e-3
    r = _run({"observer.state_source": "observer", "observer.initial_error": [0.5, -0.3, 0.2]}, 10.0)
    assert r.status == "completed" and r.meta["observer"]["decay"] == 2.0
    err = np.linalg.norm(r.extra["observer_error"][:, :, :3], axis=2).max(axis=1)
    t = r.times
    assert err[0] == pytest.approx(np.linalg.norm([0.5, -0.3, 0.2]), rel=1e-12)
    for when in (1.0, 2.0, 4.0):  # measured: 1.9 mm at 1 s, 3 um at 5 s
        assert err[t <= when][-1] < err[0] * np.exp(-2.0 * when)
    assert err[t >= 8].max() < 1e-4
    assert "observer_error" not in full.extra


@pytest.mark.slow
def test_thesis_f_on_position_only_measurement_converges_and_costs_little():
    """120 s of thesis-f measured in position only (5 mm noise at 100 Hz): converges, t_c within
    1 s of full state's 43.17 s (measured: 43.21 s), the velocity estimate within 5 cm/s late."""
    full = _run({}, 120.0)
    r = _run({"observer.state_source": "observer", "sensing.position_noise": 0.005, "sensing.rate": 100.0}, 120.0)
    assert r.status == "completed" and full.summary()["t_c"] == pytest.approx(43.17, abs=0.01)
    assert r.summary()["t_c"] == pytest.approx(full.summary()["t_c"], abs=1.0)
    late = r.times > 60
    assert np.linalg.norm(r.extra["observer_error"][late][:, :, 3:], axis=2).max() < 0.05
    assert np.linalg.norm(r.extra["observer_error"][late][:, :, :3], axis=2).max() < 0.015


NEAR = ((0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (0.0, 1.0, 1.5), (0.0, -1.0, 1.0))  # one follower 0.5 m up: z excited


def _bracket(frac: float):
    from mjquad.sim import loop

    m, _ = obs.observer_loop_margin(topology.case("f"), PRESETS["thesis-f-0.5"], obs.design_observer(2.0, 10.0))
    sc = C.override(C.preset("thesis-f"), {"observer.state_source": "observer", "network.delay.tau": frac * m,
                                           "record_rate": 10.0})
    sc = dataclasses.replace(sc, initial=dataclasses.replace(sc.initial, preset=None, positions=NEAR))
    r = loop.run(sc)
    e, t = r.consensus_error, r.times
    return r, [float(e[(t >= a) & (t < a + 30)].max()) for a in (30, 60, 90)]


@pytest.mark.slow
def test_mujoco_brackets_the_observer_loops_margin():
    """The margin is 1.4916 s (the z loop at lambda = -4); at 0.9x its root is at -0.050/s, at 1.1x
    at +0.038/s."""
    below, env = _bracket(0.9)
    assert below.status == "completed" and below.summary()["t_c"] is not None
    assert all(b < 0.5 * a for a, b in zip(env, env[1:])), env
    above, env = _bracket(1.1)
    assert above.summary()["t_c"] is None
    assert all(b > 1.5 * a for a, b in zip(env, env[1:])) or above.status == "diverged", (above.status, env)


def test_cli_margin_with_an_observer_reports_its_gains_and_the_loop_margin():
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    p = subprocess.run([sys.executable, "-m", "mjquad", "margin", "--topology", "f", "--gains", "thesis-f-0.5",
                        "--observer", "2,10", "--json"], capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    g = obs.design_observer(2.0, 10.0)
    assert d["observer"]["l1"] == g.l1 and d["observer"]["l2"] == g.l2
    assert d["observer_loop_margin"] == d["margin"] == pytest.approx(1.4916, abs=1e-4)
    for bad, needle in (("2,x", "--observer '2,x'"), ("3,2", "observer.bandwidth = 2.0"), ("0,2", "observer.decay = 0.0")):
        p = subprocess.run([sys.executable, "-m", "mjquad", "margin", "--topology", "f", "--gains", "thesis-f-0.5",
                            "--observer", bad], capture_output=True, text=True, timeout=120, env=env)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and needle in p.stderr, p.stderr
        assert p.stdout == ""
