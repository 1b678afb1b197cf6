"""Radio range and path loss, switching graphs (mjquad.network.faults): masks, counters, runs."""

import dataclasses
import math

import numpy as np
import pytest

from mjquad.core.errors import ConfigError
from mjquad.network import faults
from mjquad.network.topology import case
from mjquad.scenario import config as S
from mjquad.sim import loop

F = case("f")  # channels (receiver, sender): [1,0] [1,2] [1,3] [2,0] [2,1] [2,3] [3,1] [3,2]


def _channel(r, s):
    return int(np.nonzero((F.receivers == r) & (F.senders == s))[0][0])


# --------------------------------------------------------------------------- radio, no physics
def test_log_distance_loss_curve():
    radio = faults.Radio(range=10.0, exponent=3.0, shadowing=6.0)
    d_1sigma = 10.0 * 10 ** (-6.0 / 30.0)  # where the mean margin is one sigma
    p = radio.loss_probability(np.array([10.0, d_1sigma, 1e-3]))
    np.testing.assert_allclose(p[:2], [0.5, 0.5 * math.erfc(1 / math.sqrt(2))], rtol=1e-12)
    assert p[2] < 1e-12
    np.testing.assert_array_equal(faults.Radio(10.0).loss_probability(np.array([9.9])), [0.0])


def test_range_masks_channels_by_distance_and_shadowing_loses_at_its_rate():
    radio = faults.Radio(range=10.0, exponent=2.0, shadowing=4.0)
    gate = faults.Gate(F.receivers, F.senders, 4, radio=radio, rng=np.random.default_rng(1))
    pos = np.array([[0.0, 0, 0], [8.0, 0, 0], [0, 30.0, 0], [0, 0, 0]])  # 2 is out of everyone's range
    lost = np.zeros(F.n_channels)
    n = 4000
    for k in range(n):
        gate.update(k * 1e-3, pos)
        lost += gate.lost & gate.up
    np.testing.assert_array_equal(gate.up, (F.receivers != 2) & (F.senders != 2))
    assert gate.unreached() == [2]
    d = np.linalg.norm(pos[F.receivers] - pos[F.senders], axis=1)
    p = radio.loss_probability(d)
    ch = _channel(1, 0)  # 8 m: p = Phi(20 log10(0.8) / 4) = 0.288
    assert lost[ch] / n == pytest.approx(p[ch], abs=4 * math.sqrt(p[ch] * (1 - p[ch]) / n))


def test_shadowing_needs_packets():
    with pytest.raises(ConfigError, match="network.radio.shadowing = 3.0: needs network.semantics = 'packet'"):
        S.override_assignments(S.preset("thesis-f"), ["network.radio.range=12", "network.radio.shadowing=3"])


# --------------------------------------------------------------------------- radio, physics
@pytest.fixture(scope="module")
def radio_run():
    """Range 12 m; agent 3 starts 14.2 m from agent 1 and 19.4 m from agent 2 (its only senders),
    11 m from the leader on which 1 and 2 converge: it joins once agent 1 closes within 12 m."""
    sc = S.override_assignments(S.preset("thesis-f"), [
        "duration=70", "physics_rate=500", "control_rate=500", "network.radio.range=12",
        "initial.positions=[[0, 0, 0], [8, 0, 4], [0, 8, 4], [0, -11, 0]]"])
    return loop.run(sc)


def test_radio_range_follower_starts_disconnected_and_joins_as_the_fleet_closes_in(radio_run):
    r = radio_run
    s = r.summary()
    ev = s["events"]
    assert {"time": 0.0, "kind": "unreached", "agents": [3]} in ev
    joined = [e for e in ev if e["kind"] == "reached"]
    assert len(joined) == 1 and joined[0]["agents"] == [3]
    t_join = joined[0]["time"]
    # at that tick agent 1 has just come within range of agent 3 (distance of the true positions)
    i = int(np.searchsorted(r.times, t_join))
    d13 = np.linalg.norm(r.states[:, 1, :3] - r.states[:, 3, :3], axis=1)
    assert d13[0] > 12.0 and d13[i - 1] > 12.0 - 0.05 and d13[i + 1] < 12.0 + 0.05
    # until then, agent 3 has no network term and sits still (rest is an equilibrium of its local law)
    assert np.abs(r.states[: i - 1, 3, :3] - r.states[0, 3, :3]).max() < 1e-9
    ch = s["channels"]
    k = _channel(3, 1)
    ticks_out = round(t_join * 500)
    assert ch["blocked"][k] == ticks_out and ch["delivered"][k] == ch["sent"][k] - ticks_out
    assert s["network_faults"]["unreached_at_end"] == []
    assert s["t_c"] is not None and s["final_error"] < s["cutoff"]


def test_radio_range_too_short_for_anyone_and_the_summary_says_so():
    sc = S.override_assignments(S.preset("thesis-f"), ["duration=1", "network.radio.range=5"])
    s = loop.run(sc).summary()
    assert s["network_faults"]["unreached_at_end"] == [1, 2, 3]
    assert s["channels"]["delivered"] == [0] * 8 and s["channels"]["blocked"] == [1001] * 8


# --------------------------------------------------------------------------- switching
def test_switching_schedule_masks_the_channels_of_each_graph():
    sc = S.override_assignments(S.preset("thesis-f"), [
        "duration=3", "network.switching.mode=\"schedule\"", "network.switching.graphs=[\"f\", \"a\", \"f\"]",
        "network.switching.times=[0, 1, 2]"])
    s = loop.run(sc).summary()
    sw = [(e["time"], e["graph"]) for e in s["events"] if e["kind"] == "switch"]
    assert sw == [(0.0, "f"), (1.0, "a"), (2.0, "f")]
    a = case("a")
    in_a = np.isin(F.receivers * 4 + F.senders, a.receivers * 4 + a.senders)
    np.testing.assert_array_equal(s["channels"]["blocked"], np.where(in_a, 0, 1000))
    assert not [e for e in s["events"] if e["kind"] == "unreached"]  # a reaches every follower


def test_markov_switching_is_seeded_and_holds_for_dwell_on_average():
    masks = np.eye(3, dtype=bool)
    draw = lambda seed: faults.Switching.markov(masks, ("x", "y", "z"), 2.0, 1e4, np.random.default_rng(seed))
    a, b, c = draw(1), draw(1), draw(2)
    np.testing.assert_array_equal(a.times, b.times)
    assert not np.array_equal(a.times[:10], c.times[:10])
    hold = np.diff(a.times)
    assert hold.mean() == pytest.approx(2.0, abs=4 * 2.0 / math.sqrt(hold.size))
    assert np.all(np.diff(a.graph) != 0)  # each jump goes to another graph


def test_markov_switching_run_keeps_the_other_streams_bits():
    """The chain draws from its own stream: a Markov run whose graphs are all the full topology
    reproduces the plain seeded random-delay run bit for bit."""
    base = dataclasses.replace(S.preset("thesis-tv-random"), duration=1.0, seed=7)
    sw = S.override_assignments(base, ["network.switching.mode=\"markov\"", "network.switching.graphs=[\"e\", \"e\"]",
                                       "network.switching.dwell=0.2"])
    plain, switched = loop.run(base), loop.run(sw)  # both compiled
    assert sum(e["kind"] == "switch" for e in switched.summary()["events"]) > 1
    np.testing.assert_array_equal(plain.states, switched.states)


@pytest.mark.parametrize("sets, message", [
    (["network.switching.graphs=[\"f\", \"g\"]"], "network.switching.graphs\\[1\\] = 'g': channel 0 -> 3"),
    (["network.switching.graphs=[\"f\", \"ring:5\"]"], "5 agents; the topology has 4"),
    (["network.switching.times=[0, 0]"], "network.switching.times = \\[0.0, 0.0\\]: expected one ascending"),
])
def test_bad_switching_is_refused(sets, message):
    base = ["network.switching.mode=\"schedule\"", "network.switching.graphs=[\"f\", \"a\"]", "network.switching.times=[0, 5]"]
    with pytest.raises(ConfigError, match=message):
        S.override_assignments(S.preset("thesis-f"), base + sets)


# --------------------------------------------------------------------------- queues
def _queued_network(**kw):
    from mjquad.network.delays import ConstantDelay
    from mjquad.network.layer import Network

    x0 = np.zeros((4, 12))
    return Network(F.receivers, F.senders, 4, ConstantDelay(0.05), 0.01, x0, semantics="packet", **kw)


def _drive(net, ticks=400):
    ages = []
    for k in range(ticks):
        t = k * 0.01
        net.publish(t, np.full((4, 12), t))
        net.deliver(t)
        ages.append(net.age.copy())
    return np.array(ages)


def test_queue_limits_throughput_to_the_channel_rate_and_overflow_drops_the_rest():
    net = _queued_network(capacity=3, channel_rate=40.0)  # 100 messages/s offered, 40 carried
    ages = _drive(net)
    c = net.counters
    carried = c["sent"] - c["overflow"]
    assert np.all(np.abs(carried - 40.0 * 4.0) <= 3)  # 4 s at 40 Hz (+ the queue's first fill)
    np.testing.assert_array_equal(c["dropped"], c["overflow"])
    assert np.all(c["delivered"] <= carried) and np.all(carried - c["delivered"] <= 4)  # in flight at the end
    # late, never later than the delay + a full queue's wait + one message period
    assert ages[100:].max() <= 0.05 + 3 / 40.0 + 0.01 + 1e-9 and ages[100:].min() > 0.05


def test_queue_that_keeps_up_changes_nothing():
    plain, queued = _queued_network(), _queued_network(capacity=1, channel_rate=100.0)
    np.testing.assert_array_equal(_drive(plain), _drive(queued))
    assert queued.counters["queued"].sum() == 0 and queued.counters["overflow"].sum() == 0


@pytest.mark.parametrize("sets", [["network.capacity=4"], ["network.channel_rate=50", "network.capacity=4"]])
def test_queue_keys_need_each_other_and_packets(sets):
    with pytest.raises(ConfigError, match="give both or neither, with semantics = 'packet'"):
        S.override_assignments(S.preset("thesis-f"), sets)
