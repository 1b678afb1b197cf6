"""Property tests (hypothesis): the network history is np.interp over what was published, and the
consensus law sees only relative positions."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from mjquad.control.gains import Gains
from mjquad.control.thesis import ConsensusController, ControllerConfig
from mjquad.network import topology
from mjquad.network.delays import ConstantDelay
from mjquad.network.layer import Network

DT = 0.001
SETTINGS = settings(deadline=None, max_examples=100, database=None,  # writes nothing into the tree
                    suppress_health_check=[HealthCheck.too_slow])
values = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


# --------------------------------------------------------------------------- (a) history = np.interp
@st.composite
def publish_runs(draw):
    n = draw(st.integers(2, 4))
    k = draw(st.integers(1, 40))
    e = draw(st.integers(1, 6))
    senders = draw(hnp.arrays(np.intp, e, elements=st.integers(0, n - 1)))
    receivers = draw(hnp.arrays(np.intp, e, elements=st.integers(0, n - 1)))
    # a whole number of periods (the indexed fast path) or any delay (the interpolated read)
    tau = draw(st.one_of(st.integers(0, 45).map(lambda j: j * DT), st.floats(0.0, 0.045)))
    x0 = draw(hnp.arrays(float, (n, 12), elements=values))
    published = draw(hnp.arrays(float, (k, n, 12), elements=values))
    return n, receivers, senders, tau, x0, published


def _interp(t, x0, published):
    """np.interp of each (agent, coordinate) over the published samples at 0, DT, ...; with the
    initial state held before t = 0 (``initial_history="hold"``: sample -1 is x0)."""
    times = DT * np.arange(-1, len(published))
    series = np.concatenate([x0[None], published])  # (K + 1, N, 12)
    flat = series.reshape(len(times), -1)
    return np.array([np.interp(t, times, flat[:, c]) for c in range(flat.shape[1])]).reshape(x0.shape)


@SETTINGS
@given(publish_runs())
def test_history_is_linear_interpolation_of_the_published_samples(run):
    n, receivers, senders, tau, x0, published = run
    net = Network(receivers, senders, n, ConstantDelay(tau), DT, x0, "hold")
    scale = 1.0 + np.abs(published).max(initial=0.0) + np.abs(x0).max()
    for k, states in enumerate(published):
        t = k * DT
        net.publish(t, states)
        d = net.deliver(t)
        # a read within 1e-7 periods of a sample time is that sample (History.read: the float noise
        # of t - tau); the reference reads there too (hypothesis drew tau = 3e-12 s)
        p = (t - tau) / DT
        p = np.rint(p) if abs(p - np.rint(p)) < 1e-7 else p
        want = _interp(p * DT, x0, published[: k + 1])
        np.testing.assert_allclose(d.own, want, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(d.neighbours, want[senders], rtol=0, atol=1e-9 * scale)


# --------------------------------------------------------------------------- (b) translation invariance
@st.composite
def fleets(draw):
    top = topology.resolve(draw(st.sampled_from(topology.CATALOG_CASES)))
    n, e = top.n_agents, top.receivers.size
    gains = st.floats(-5.0, 5.0, allow_nan=False)
    k2 = tuple(draw(st.lists(gains, min_size=2, max_size=2)))
    k4 = tuple(draw(st.lists(gains, min_size=4, max_size=4)))
    positions = hnp.arrays(float, (n + e, 3), elements=st.floats(-50.0, 50.0))
    angles = hnp.arrays(float, (n + e, 3), elements=st.floats(-0.6, 0.6))  # tilt well below 90 deg
    rates = hnp.arrays(float, (n + e, 6), elements=st.floats(-5.0, 5.0))
    delivered = np.concatenate([draw(positions), draw(angles), draw(rates)], axis=1)
    current = np.concatenate([draw(positions)[:n], draw(angles)[:n], draw(rates)[:n]], axis=1)
    shift = draw(hnp.arrays(float, 3, elements=st.floats(-100.0, 100.0)))
    return top, Gains(k2, k4), delivered, current, shift


def _controller(top, gains):
    return ConsensusController(ControllerConfig(gains), top.receivers, top.senders, top.weights, top.n_agents)


def _shifted(states, shift):
    out = states.copy()
    out[..., :3] += shift
    return out


def _tol(*arrays):
    return 1e-9 * (1.0 + max(np.abs(a).max() for a in arrays))


@SETTINGS
@given(fleets())
def test_network_sum_sees_only_relative_positions(fleet):
    top, gains, delivered, _, shift = fleet
    law = _controller(top, gains)
    before = law.network_sum(delivered)
    after = law.network_sum(_shifted(delivered, shift))
    np.testing.assert_allclose(after, before, rtol=0, atol=_tol(delivered, shift) * max(1.0, top.weights.max()))


@SETTINGS
@given(fleets())
def test_inputs_unchanged_when_the_whole_fleet_moves_together(fleet):
    """The leader and every follower, current and delayed states alike, shifted by one vector:
    the thesis inputs u do not change, because the local gains' position entries are 0
    (l2[0] = l4[0] = 0: the poles at 0 of (5.1)) and the network term is a difference."""
    top, gains, delivered, current, shift = fleet
    assert gains.l2[0] == 0.0 and gains.l4[0] == 0.0
    law = _controller(top, gains)
    a = law(current, delivered)
    b = law(_shifted(current, shift), _shifted(delivered, shift))
    scale = _tol(delivered, current, shift) * (1.0 + np.abs(np.r_[gains.k2, gains.k4]).max() * top.weights.max() * top.n_agents)
    np.testing.assert_allclose(b.virtual, a.virtual, rtol=0, atol=scale)
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=scale * 10)


@SETTINGS
@given(fleets(), st.floats(-3.0, -0.1), st.floats(-3.0, -0.1))
def test_a_local_position_gain_breaks_the_invariance_by_exactly_l_times_the_shift(fleet, l2p, l4p):
    """Control: with non-zero position entries in l2 / l4 the virtual inputs move by l * shift
    (z chain: l2[0] * dz; y chain: l4[0] * dy; x chain: l4[0] * dx), the network term still not."""
    top, gains, delivered, current, shift = fleet
    g = Gains(gains.k2, gains.k4, l2=(l2p, gains.l2[1]), l4=(l4p,) + tuple(gains.l4[1:]))
    law = _controller(top, g)
    a = law(current, delivered)
    b = law(_shifted(current, shift), _shifted(delivered, shift))
    expected = np.array([l2p * shift[2], l4p * shift[1], l4p * shift[0]])
    scale = _tol(delivered, current, shift) * (1.0 + np.abs(np.r_[g.k2, g.k4]).max() * top.weights.max() * top.n_agents)
    np.testing.assert_allclose(b.virtual - a.virtual, np.broadcast_to(expected, a.virtual.shape), rtol=0,
                               atol=scale + 1e-9 * np.abs(expected).max())
