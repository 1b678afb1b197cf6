"""Batched fleets (mjquad.sim.batch.run_batch, mjquad.network.batch): every fleet of a batch is
bit-identical to running it alone with mjquad.run (np.array_equal on trajectories, channel
counters, statuses and the summary's metrics); the batched network against B solo Networks
tick by tick; the refusals."""

import dataclasses

import numpy as np
import pytest

from mjquad.core.errors import ConfigError
from mjquad.network.batch import BLOCK, BatchNetwork
from mjquad.network.delays import ConstantDelay, DelayModel, RandomDelay, SinusoidalDelay, TraceDelay
from mjquad.network.layer import Network
from mjquad.network.loss import BernoulliLoss, GilbertElliottLoss, LossModel
from mjquad.scenario import config as S
from mjquad.sim import batch
from mjquad.sim import loop as sim

ARRAYS = ("times", "states", "inputs", "actuators")


def _assert_same(solo, got):
    """Everything a run computes, bit for bit (meta's wall_time and the batch entry aside)."""
    for k in ARRAYS:
        assert np.array_equal(getattr(solo, k), getattr(got, k)), k
    assert solo.extra.keys() == got.extra.keys()
    for k in solo.extra:
        assert np.array_equal(solo.extra[k], got.extra[k]), k
    assert solo.channels.keys() == got.channels.keys()
    for k in solo.channels:
        assert np.array_equal(solo.channels[k], got.channels[k]), k
    assert (solo.status, solo.status_time, solo.reason) == (got.status, got.status_time, got.reason)
    assert solo.metrics() == got.metrics()  # t_c, l2-norm, final error, peak tilt, separation: exact
    a, b = solo.summary(), got.summary()
    for s in (a, b):
        s.pop("wall_time"), s.pop("batch", None)
    assert a == b


def _check_batch(scenarios, **kw):
    results = batch.run_batch(scenarios, nthread=2, **kw)
    assert len(results) == len(scenarios)
    for sc, got in zip(scenarios, results):
        _assert_same(sim.run(sc, fused=False, **kw), got)  # the numpy tick: the batch computes its floats
    return results


def _o(sc, **kv):
    return S.override(sc, kv)


def test_four_fleets_different_delays_delay_models_and_seeds_equal_their_solo_runs(tmp_path):
    trace = tmp_path / "trace.csv"
    t = np.linspace(0.0, 10.0, 201)
    trace.write_text("time, delay\n" + "\n".join(f"{a:.6f}, {0.3 + 0.1 * np.sin(3 * a):.6f}" for a in t))
    base = dataclasses.replace(S.preset("thesis-tv-sine"), duration=2.0)  # sine: frequencies from the seed
    scs = [_o(base, seed=1),
           _o(base, seed=2, **{"network.delay.model": "random", "network.delay.tau": 0.4, "network.delay.bound": 0.2}),
           _o(base, seed=3, **{"network.delay.model": "constant", "network.delay.tau": 0.3, "network.delay.bound": 0.0}),
           _o(base, seed=4, **{"network.delay.model": "trace", "network.delay.trace": str(trace),
                               "network.delay.spread": 2.0, "network.delay.bound": 0.0})]
    results = _check_batch(scs)
    assert [r.meta["batch"] for r in results] == [{"size": 4, "index": i} for i in range(4)]
    # the fleets really differ: each its own delays
    assert len({r.extra["delays"].tobytes() for r in results}) == 4
    assert len({r.states.tobytes() for r in results}) == 4


def test_packet_fleets_with_their_own_losses_equal_their_solo_runs():
    base = _o(dataclasses.replace(S.preset("thesis-tv-random"), duration=1.5),
              **{"network.semantics": "packet", "network.message_rate": 100.0})
    scs = [_o(base, seed=5, **{"network.loss.model": "bernoulli", "network.loss.p": 0.3}),
           _o(base, seed=6, **{"network.loss.model": "gilbert", "network.loss.p_gb": 0.1, "network.loss.p_bg": 0.3}),
           _o(base, seed=7, **{"network.delay.model": "sine"}),
           _o(base, seed=8, **{"network.delay.model": "constant", "network.loss.model": "bernoulli", "network.loss.p": 0.5})]
    results = _check_batch(scs)
    dropped = [int(r.channels["dropped"].sum()) for r in results]
    assert dropped[2] == 0 and min(dropped[0], dropped[1], dropped[3]) > 0


def test_fleets_that_diverge_stop_at_their_own_tick_as_alone():
    # network gains x10: unstable for tau = 0.5 and 1.0 s within 2 s (tilt beyond 85 deg), stable at 0
    base = _o(dataclasses.replace(S.preset("thesis-f"), duration=2.5),
              gains={"k2": [2.284, 3.318], "k4": [7.886, 14.242, 6.958, 1.174]})
    results = _check_batch([_o(base, **{"network.delay.tau": t}) for t in (0.0, 0.5, 1.0)])
    assert [r.status for r in results] == ["completed", "diverged", "diverged"]
    assert results[2].status_time < results[1].status_time < 2.5
    ref = _check_batch([_o(base, **{"network.delay.tau": t}) for t in (0.0, 0.5)], plant="reference")
    assert [r.status for r in ref] == ["completed", "diverged"]


def test_reference_plant_and_virtual_leader_batches_equal_their_solo_runs():
    f = dataclasses.replace(S.preset("thesis-f"), duration=1.0)
    _check_batch([_o(f, seed=1, **{"network.delay.tau": 0.4}), _o(f, seed=2)], plant="reference")
    w = dataclasses.replace(S.preset("thesis-waypoints"), duration=1.0)
    _check_batch([_o(w, seed=1), _o(w, seed=2, **{"network.delay.tau": 0.3})])


def test_xfrc_transmission_batch_equals_its_solo_numpy_runs():
    # Against the numpy tick (fused=False): in xfrc mode sim.kernel's fused tick differs from the
    # numpy tick by ~1e-17 m (measured 2026-12-13), so "alone" has two answers there; the batch
    # computes the numpy tick's floats (MujocoPlant._write_xfrc itself on the flattened fleets).
    f = _o(dataclasses.replace(S.preset("thesis-f"), duration=1.0), **{"fleet.transmission": "xfrc"})
    scs = [_o(f, seed=1, **{"network.delay.tau": 0.3}), _o(f, seed=2)]
    for sc, got in zip(scs, batch.run_batch(scs, nthread=2)):
        _assert_same(sim.run(sc, fused=False), got)


@pytest.mark.parametrize("n", [1, 2, 4, 14, 40])
def test_the_thesis_law_on_a_fleet_axis_gives_each_fleet_its_solo_floats(n):
    # what run_batch relies on: the law vectorised over a leading axis, here on complete graphs
    # (in-degree up to 39: reduceat's pairwise sums past 8 terms) and N = 1 (numpy's gemv path)
    from mjquad.control.thesis import ConsensusController, ControllerConfig

    rec = np.repeat(np.arange(1, n), n - 1)
    snd = np.array([j for i in range(1, n) for j in range(n) if j != i], dtype=np.intp)
    gains = sim.resolve(S.preset("thesis-f")).gains
    law = ConsensusController(ControllerConfig(gains, 9.8), rec, snd, np.random.default_rng(2).uniform(0.5, 2, rec.size), n)
    rng = np.random.default_rng(1)
    s, stacked = rng.normal(scale=0.3, size=(6, n, 12)), rng.normal(scale=0.3, size=(6, n + rec.size, 12))
    got = law(s, stacked)
    for b in range(6):
        want = law(s[b], stacked[b])
        assert np.array_equal(want.u, got.u[b]) and np.array_equal(want.virtual, got.virtual[b])


# -- the network alone: B solo Networks against one BatchNetwork, tick by tick --------------------
@dataclasses.dataclass(frozen=True)
class _StepDelay(DelayModel):
    """A user's model (no vectorised form here: the batch calls its samplers one fleet at a time)."""

    low: float = 0.01
    high: float = 0.05

    @property
    def nominal(self):
        return self.low

    @property
    def max_delay(self):
        return self.high

    def sampler(self, n_channels, rng):
        offs = rng.uniform(0, 1, n_channels)
        return lambda t: np.where((t + offs) % 0.2 < 0.1, self.low, self.high)


@dataclasses.dataclass(frozen=True)
class _EveryThird(LossModel):
    def sampler(self, n_channels, rng):
        count = [0]

        def lost():
            count[0] += 1
            return np.full(n_channels, count[0] % 3 == 0)

        return lost


def _compare_networks(delays, losses, semantics, ticks, period=1e-3, message_period=None, initial_history="hold"):
    rng = np.random.default_rng(123)
    receivers, senders, n = np.array([1, 1, 2, 3, 3]), np.array([0, 2, 1, 0, 2]), 4
    b = len(delays)
    x0 = rng.normal(size=(b, n, 12))
    solo = [Network(receivers, senders, n, d, period, x0[i], initial_history, np.random.default_rng(10 + i), loss=l,
                    semantics=semantics, message_period=message_period, duration=ticks * period)
            for i, (d, l) in enumerate(zip(delays, losses))]
    net = BatchNetwork(receivers, senders, n, delays, period, x0, initial_history, [np.random.default_rng(10 + i) for i in range(b)],
                       losses, semantics, message_period, ticks * period)
    for k in range(ticks):
        t = k * period
        s = rng.normal(size=(b, n, 12))
        for i in range(b):
            solo[i].publish(t, s[i])
        net.publish(t, s)
        got = net.deliver(t)
        for i in range(b):
            want = solo[i].deliver(t)
            assert np.array_equal(want.stacked, got.stacked[i]), (k, i)
            assert np.array_equal(want.delays, got.delays[i]), (k, i)
    for i in range(b):
        want, have = solo[i].channel_report(), net.channel_report(i)
        assert all(np.array_equal(want[key], have[key]) for key in want), i


def test_batch_network_signal_equals_solo_networks_past_a_refill_of_the_random_draws():
    ticks = BLOCK + 300  # random at 1 kHz: the held draws' table is refilled once
    _compare_networks([RandomDelay(0.02, 0.01, rate=1000.0), SinusoidalDelay(0.03, 0.02), ConstantDelay(0.004),
                       RandomDelay(0.05, 0.05, rate=700.0), _StepDelay(),
                       TraceDelay((0.0, 3.0, 9.0), (0.01, 0.04, 0.02), spread=1.0)],
                      [None] * 6, "signal", ticks)


def test_batch_network_of_constant_whole_period_delays_reads_each_fleets_lag():
    _compare_networks([ConstantDelay(0.004), ConstantDelay(0.0), ConstantDelay(0.05)], [None] * 3, "signal", 200)
    _compare_networks([ConstantDelay(0.004), ConstantDelay(0.0105)], [None] * 2, "signal", 100, initial_history="zero")
    _compare_networks([ConstantDelay(0.02), RandomDelay(0.02, 0.01, rate=50.0)], [BernoulliLoss(0.2), None], "packet", 100,
                      message_period=2e-3, initial_history="zero")
    net = BatchNetwork([1], [0], 2, [ConstantDelay(0.004), ConstantDelay(0.0)], 1e-3, np.zeros((2, 2, 12)), "hold",
                       [np.random.default_rng(0)] * 2, [None, None])
    assert net._lag is not None  # the indexed read was the one compared


def test_batch_network_packets_equal_solo_networks_past_a_refill_of_the_loss_draws():
    ticks = BLOCK + 300  # a message every tick: the loss draws' table is refilled once
    _compare_networks([RandomDelay(0.02, 0.015, rate=300.0), ConstantDelay(0.01), SinusoidalDelay(0.03, 0.02),
                       _StepDelay(), ConstantDelay(0.0)],
                      [BernoulliLoss(0.3), GilbertElliottLoss(0.1, 0.4, 0.05, 0.9), None, _EveryThird(), BernoulliLoss(0.1)],
                      "packet", ticks)


# -- what a batch refuses, and how a list is split ------------------------------------------------
def test_a_batch_refuses_fleets_of_another_shape_naming_the_key():
    f = dataclasses.replace(S.preset("thesis-f"), duration=1.0)
    with pytest.raises(ConfigError, match=r"scenario 1 \(thesis-f\) has duration = 2\.0, scenario 0 1\.0") as e:
        batch.run_batch([f, dataclasses.replace(f, duration=2.0)])
    assert "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="has topology = "):
        batch.run_batch([f, _o(f, topology="ring:4")])
    with pytest.raises(ConfigError, match="has network.semantics = 'packet'"):
        batch.run_batch([f, _o(f, **{"network.semantics": "packet"})])
    with pytest.raises(ConfigError, match="has gains = "):  # same key, other numbers once resolved
        batch.run_batch([f, _o(f, gains={"k2": [0.3, 0.4], "k4": [0.7886, 1.4242, 0.6958, 0.1174]})])
    with pytest.raises(ConfigError, match=r"scenarios = \[\]"):
        batch.run_batch([])
    with pytest.raises(ConfigError, match="nthread = 0"):
        batch.run_batch([f], nthread=0)
    batch._check_memory([f], None, "50M")  # one run: about 19 MB (its model), accepted ...
    with pytest.raises(ConfigError, match=r"run_batch: 1000 fleets need about .* over the 50 MiB limit") as e:
        batch.run_batch([f] * 1000, max_memory="50M")  # ... 1000 recordings and histories: 0.28 GB, refused
    assert "\n" not in str(e.value)


def test_ctrl_c_stops_every_running_fleet_as_interrupted_with_its_rows(monkeypatch):
    f = dataclasses.replace(S.preset("thesis-f"), duration=1.0)
    calls = []

    def step(self, n, ids=None):
        calls.append(ids)
        if len(calls) == 50:
            raise KeyboardInterrupt

    monkeypatch.setattr(batch._MujocoFleets, "step", step)
    got = batch.run_batch([f, _o(f, seed=3)])
    assert [(r.status, r.status_time) for r in got] == [("interrupted", 0.049)] * 2
    assert [len(r.times) for r in got] == [5, 5] and got[0].times[-1] == 0.04  # rows of ticks 0, 10, .., 40
    assert got[0].channels["sent"].tolist() == [50] * len(got[0].channels["sent"])  # ticks 0..49 published


def test_groups_split_a_list_into_batches_run_batch_accepts():
    f = dataclasses.replace(S.preset("thesis-f"), duration=1.0)
    scs = [f, _o(f, seed=3), dataclasses.replace(f, duration=2.0), _o(f, **{"network.delay.tau": 0.7}),
           _o(f, topology="ring:4"), dataclasses.replace(f, duration=2.0, seed=9)]
    assert batch.groups(scs) == [[0, 1, 3], [2, 5], [4]]
    d = _o(f, gains="designed")  # designed at the delay: another delay, other gains, another group
    assert batch.groups([d, _o(d, seed=2), _o(d, **{"network.delay.tau": 0.7})]) == [[0, 1], [2]]
    for g in batch.groups(scs):
        batch.check_compatible([scs[i] for i in g])


def test_run_grouped_runs_any_list_in_batches_and_keeps_its_order():
    f = dataclasses.replace(S.preset("thesis-f"), duration=0.2)
    scs = [_o(f, seed=1), _o(f, topology="ring:4"), _o(f, **{"network.delay.tau": 0.3}), _o(f, seed=4)]
    got = batch.run_grouped(scs, batch_size=2)
    assert [r.meta["batch"]["size"] for r in got] == [2, 1, 2, 1]  # [0, 2], [1], [3]
    for sc, r in zip(scs, got):
        _assert_same(sim.run(sc, fused=False), r)
    with pytest.raises(ConfigError, match="batch_size = 0"):
        batch.run_grouped(scs, batch_size=0)
