"""Virtual leaders (6.4): prescribed states consistent with the decoupled model, and feed-forward."""

import dataclasses

import numpy as np
import pytest

from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim
from mjquad.control.thesis import chain_coordinates
from mjquad.control.leaders import Helix, Waypoints


def test_helix_state_is_consistent_with_its_chains():
    h = Helix(radius=10.0, period=60.0, climb=0.1)
    t = np.linspace(0, 60, 601)
    c = np.array([chain_coordinates(h.state(x), 9.8) for x in t])  # [z zd, x xd v vd, y yd w wd]
    dt = t[1] - t[0]
    # each chain coordinate is the derivative of the one before it (central differences)
    for a, b in ((0, 1), (2, 3), (3, 4), (4, 5), (6, 7), (7, 8), (8, 9)):
        fd = (c[2:, a] - c[:-2, a]) / (2 * dt)
        np.testing.assert_allclose(fd, c[1:-1, b], atol=2e-4)
    inp = np.array([h.chain_input(x) for x in t])
    np.testing.assert_allclose((c[2:, 5] - c[:-2, 5]) / (2 * dt), inp[1:-1, 2], atol=2e-5)
    assert np.degrees(np.abs(c[:, 4] / 9.8)).max() < 1.0  # tilt under 1 deg for r = 10 m, T = 60 s


def test_waypoints_jump_every_dwell():
    w = Waypoints(((0, 0, 20), (20, 0, 20)), dwell=30.0)
    assert w.state(29.999)[:3].tolist() == [0, 0, 20]
    assert w.state(30.0)[:3].tolist() == [20, 0, 20]
    assert w.state(500.0)[:3].tolist() == [20, 0, 20]  # holds the last one


def test_feedforward_makes_a_follower_on_the_leader_state_follow_exactly():
    """A follower in the leader's state, with consistent delayed states, gets the leader's own
    chain input: u'_i = l x_L + (u_L - l x_L) - 0 (6.4.2). Checked at several instants."""
    from mjquad.network import topology
    from mjquad.control.thesis import ConsensusController, ControllerConfig
    from mjquad.control.gains import PRESETS

    topo = topology.case("e")
    h = Helix()
    ctrl = ConsensusController(ControllerConfig(PRESETS["thesis-e-0.1"]), topo.receivers, topo.senders, topo.weights, 4)
    for t in (0.0, 7.3, 41.0):
        s = np.repeat(h.state(t)[None], 4, axis=0)
        lagged = np.repeat(h.state(t - 0.1)[None], 4, axis=0)
        ff = h.chain_input(t) - ctrl.local_law(h.state(t))
        cmd = ctrl(s, np.concatenate([lagged, lagged[topo.senders]]), ff)
        np.testing.assert_allclose(cmd.virtual[1:], np.repeat(h.chain_input(t)[None], 3, axis=0), atol=1e-12)


def test_followers_join_the_helix_in_mujoco():
    """With strong (Table 6.1 Theorem 2) gains the followers join the virtual leader's helix on
    MuJoCo rigid bodies: the feed-forward makes the error vanish, not just stay bounded, and the
    tilt settles at what the circle needs, atan(r w^2 / g) = 0.64 deg (6.4.2: below 1 deg)."""
    sc = dataclasses.replace(scenario.preset("thesis-helix"), gains="thesis-tv-e", duration=40.0)
    r = sim.run(sc)
    assert r.status == "completed"
    e = r.consensus_error
    assert e[0] > 10.0 and e[-1] < 0.01, (e[0], e[-1])
    m = r.metrics()
    assert m["late_max_tilt_deg"] == pytest.approx(np.degrees(np.arctan(10 * (2 * np.pi / 60) ** 2 / 9.8)), abs=0.02)
