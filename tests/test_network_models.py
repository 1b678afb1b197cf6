"""Time-varying delays, loss models and the two network semantics (issue: chapter 6)."""

import numpy as np
import pytest

from mjquad.core.errors import ConfigError
from mjquad.network.delays import ConstantDelay, RandomDelay, SinusoidalDelay, TraceDelay
from mjquad.network.layer import Network
from mjquad.network.loss import BernoulliLoss, GilbertElliottLoss

DT = 0.001


def test_sinusoid_bounds_and_frequencies():
    m = SinusoidalDelay(0.1, 0.01, frequencies=(0.5, 1.0))
    f = m.sampler(2, np.random.default_rng(0))
    t = np.arange(0, 4, DT)
    d = np.array([f(x) for x in t])
    assert d.min() >= 0.09 - 1e-15 and d.max() <= 0.11 + 1e-15
    np.testing.assert_allclose(d[:, 1], 0.1 + 0.01 * np.sin(2 * np.pi * 1.0 * t), atol=1e-15)
    with pytest.raises(ConfigError, match="frequencies has 2 values; the topology has 3"):
        m.sampler(3, np.random.default_rng(0))


def test_drawn_frequencies_follow_the_seed():
    m = SinusoidalDelay(0.1, 0.01)
    a = m.channel_frequencies(8, np.random.default_rng(1))
    b = m.channel_frequencies(8, np.random.default_rng(1))
    c = m.channel_frequencies(8, np.random.default_rng(2))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.all((a >= 0.1) & (a <= 1.0)) and np.unique(a).size == 8


def test_random_delay_is_bounded_and_held_between_redraws():
    m = RandomDelay(0.1, 0.05, rate=10.0)
    f = m.sampler(4, np.random.default_rng(3))
    t = np.arange(0, 2, DT)
    d = np.array([f(x) for x in t])
    assert d.min() >= 0.05 and d.max() <= 0.15
    seg = np.floor(t * 10 + 1e-9).astype(int)
    for s in range(20):
        block = d[seg == s]
        assert np.all(block == block[0])  # held within a 0.1 s segment
    assert np.unique(d[:, 0]).size == 20


def test_trace_file(tmp_path):
    p = tmp_path / "wifi.csv"
    p.write_text("time,delay\n0,0.05\n1,0.07\n2,0.06\n10,0.05\n")
    m = TraceDelay.from_csv(str(p))
    f = m.sampler(2, np.random.default_rng(0))
    np.testing.assert_allclose(f(0.5), [0.06, 0.06])
    m.check_covers(9.0)
    with pytest.raises(ConfigError, match="covers 10 s; the run needs 12 s"):
        m.check_covers(12.0)
    bad = tmp_path / "bad.csv"
    bad.write_text("0,0.1\n1,abc\n")
    with pytest.raises(ConfigError, match="line 2"):
        TraceDelay.from_csv(str(bad))
    with pytest.raises(ConfigError, match="not found"):
        TraceDelay.from_csv(str(tmp_path / "missing.csv"))


@pytest.mark.parametrize(
    "make,needle",
    [
        (lambda: SinusoidalDelay(0.1, 0.2), "would go negative"),
        (lambda: RandomDelay(0.1, -0.01), "network.delay.bound"),
        (lambda: RandomDelay(0.1, 0.01, rate=0.0), "network.delay.rate"),
        (lambda: BernoulliLoss(1.2), "network.loss.p"),
        (lambda: GilbertElliottLoss(-0.1, 0.5), "network.loss.p_gb"),
    ],
)
def test_bad_parameters(make, needle):
    with pytest.raises(ConfigError, match=needle):
        make()


def test_bernoulli_loss_rate():
    f = BernoulliLoss(0.3).sampler(10, np.random.default_rng(4))
    lost = np.array([f() for _ in range(5000)])
    # 50000 Bernoulli(0.3) draws: sd of the mean 0.002; allow 4 sd
    assert lost.mean() == pytest.approx(0.3, abs=0.008)


def test_gilbert_elliott_rate_and_bursts():
    m = GilbertElliottLoss(p_gb=0.02, p_bg=0.2)
    f = m.sampler(1, np.random.default_rng(5))
    lost = np.array([f()[0] for _ in range(200_000)])
    assert lost.mean() == pytest.approx(m.stationary_loss, rel=0.05)  # 0.0909
    edges = np.diff(np.concatenate([[0], lost.astype(int), [0]]))
    bursts = np.nonzero(edges == -1)[0] - np.nonzero(edges == 1)[0]
    assert bursts.mean() == pytest.approx(1 / 0.2, rel=0.05)  # mean burst 5 messages


def _drive(net, frames):
    out = []
    for k, f in enumerate(frames):
        net.publish(k * DT, f)
        out.append(net.deliver(k * DT))
    return out


def _frames(n_agents=3, steps=400, seed=6):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(size=(steps, n_agents, 12)), axis=0)


def test_packet_equals_signal_for_constant_delay_at_control_rate():
    frames = _frames()
    kw = dict(receivers=[1, 2, 2], senders=[0, 0, 1], n_agents=3, delay=ConstantDelay(0.05), period=DT,
              initial_state=frames[0])
    sig = _drive(Network(**kw), frames)
    pkt = _drive(Network(**kw, semantics="packet"), frames)
    for a, b in zip(sig, pkt):
        np.testing.assert_array_equal(a.stacked, b.stacked)


def test_packet_newest_stamp_wins_and_counters_add_up():
    frames = _frames(steps=1000)
    net = Network([1, 2], [0, 1], 3, RandomDelay(0.05, 0.04, rate=200.0), DT, frames[0], semantics="packet",
                  loss=BernoulliLoss(0.2), rng=np.random.default_rng(7))
    ages = []
    for k, f in enumerate(frames):
        net.publish(k * DT, f)
        net.deliver(k * DT)
        ages.append(net.age.copy())
    c = net.counters
    assert np.all(c["sent"] == 1000)
    assert np.all(c["reordered"] > 0)  # delays jump by up to 80 ms every 5 ms: overtaking happens
    in_flight = c["sent"] - c["delivered"] - c["dropped"]
    assert np.all((in_flight >= 0) & (in_flight <= int(0.09 / DT) + 1))
    assert c["dropped"].sum() == pytest.approx(0.2 * 2000, abs=4 * np.sqrt(2000 * 0.16))
    stamps = 1000 * (np.arange(1000)[:, None] * DT - np.array(ages))  # newest stamp held, in ms
    assert np.all(np.diff(np.round(stamps), axis=0) >= 0)  # never goes back


def test_lost_link_holds_the_newest_message():
    frames = _frames(steps=50)
    net = Network([1], [0], 2, ConstantDelay(0.002), DT, frames[0, :2], semantics="packet", loss=BernoulliLoss(1.0))
    out = _drive(net, frames[:, :2])
    np.testing.assert_array_equal(out[-1].neighbours[0], frames[0, 0])  # only the initial fill
    assert net.counters["delivered"][0] == 0 and net.counters["dropped"][0] == 50


def test_message_rate_slower_than_control_rate():
    frames = _frames(steps=100)
    net = Network([1], [0], 3, ConstantDelay(0.0), DT, frames[0], semantics="packet", message_period=0.01)
    out = _drive(net, frames)
    # at t = 57 ms the newest message was sent at 50 ms
    np.testing.assert_array_equal(out[57].neighbours[0], frames[50, 0])
    assert net.counters["sent"][0] == 10
    with pytest.raises(ConfigError, match="message_rate"):
        Network([1], [0], 3, ConstantDelay(0.0), DT, frames[0], semantics="packet", message_period=0.0025)


def test_loss_needs_packet_semantics():
    with pytest.raises(ConfigError, match="semantics = 'packet'"):
        Network([1], [0], 2, ConstantDelay(0.1), DT, np.zeros((2, 12)), loss=BernoulliLoss(0.1))


def test_signal_reads_follow_time_varying_delay():
    frames = np.repeat(np.arange(300.0)[:, None, None], 2, axis=1).repeat(12, axis=2)  # value = sample index
    m = SinusoidalDelay(0.1, 0.01, frequencies=(2.0,))
    net = Network([1], [0], 2, m, DT, frames[0])
    out = _drive(net, frames)
    for k in (150, 200, 299):
        t = k * DT
        expected = (t - (0.1 + 0.01 * np.sin(2 * np.pi * 2.0 * t))) / DT  # linear interpolation of k
        assert out[k].neighbours[0, 0] == pytest.approx(expected, abs=1e-9)


def test_sim_records_overdue_channels_under_loss():
    import dataclasses

    from mjquad.scenario import config as scenario
    from mjquad.sim import loop as sim

    base = scenario.preset("thesis-f")
    net = dataclasses.replace(base.network, semantics="packet", loss=scenario.LossConfig(model="bernoulli", p=0.5))
    r = sim.run(dataclasses.replace(base, network=net, duration=3.0))
    lost = r.extra["lost"]
    assert lost.shape == r.extra["delays"].shape and lost.dtype == bool
    # at p = 0.5 a channel misses two messages in a row a quarter of the time
    assert 0.1 < lost[50:].mean() < 0.4
    assert np.all(r.channels["dropped"] > 0)
    clean = sim.run(dataclasses.replace(base, duration=3.0))
    assert not clean.extra["lost"].any()


@pytest.mark.parametrize("semantics", ["signal", "packet"])
def test_a_network_from_python_is_the_ticks_stages_compiled_with_the_floats_of_the_code_as_written(
        semantics, monkeypatch):
    """Network and History called from Python run the stages the compiled tick runs
    (mjquad.network.stages, registered by the kernel); those compiled forms give what the same
    code interpreted gives, bit for bit: every delivered row, age and counter, through random
    delays, losses, a queue and channels going silent and holding."""
    from mjquad.core import compiled as stage_forms
    from mjquad.network import stages
    from mjquad.sim import kernel

    assert kernel.COMPILED and stages.form(stages.read_rows) is kernel.read_rows
    frames = _frames(n_agents=4, steps=300)
    packets = {"loss": BernoulliLoss(0.2), "capacity": 2, "channel_rate": 300.0} if semantics == "packet" else {}

    def drive():
        net = Network([1, 2, 3, 3], [0, 1, 2, 0], 4, RandomDelay(0.02, 0.015, rate=100.0), DT, frames[0],
                      rng=np.random.default_rng(3), semantics=semantics, **packets)
        rows, ages = [], []
        for k, f in enumerate(frames):
            if k == 100:  # channel 1 goes silent, channel 2 silent holding its last message
                net.set_channels(np.array([True, False, False, True]), np.array([False, False, True, False]))
            if k == 200:
                net.set_channels(np.ones(4, dtype=bool), np.zeros(4, dtype=bool))
            net.publish(k * DT, f)
            d = net.deliver(k * DT)
            rows.append(d.stacked.copy())
            ages.append(np.array(d.delays, dtype=float))
        return np.array(rows), np.array(ages), {k: v.copy() for k, v in net.counters.items()}

    compiled = drive()
    monkeypatch.setattr(stage_forms, "COMPILED", {})
    written = drive()
    assert np.isfinite(compiled[0]).all() and compiled[2]["blocked"].sum() > 0 and compiled[2]["delivered"].sum() > 0
    assert np.array_equal(compiled[0], written[0]) and np.array_equal(compiled[1], written[1])
    assert compiled[2].keys() == written[2].keys()
    for name in compiled[2]:
        assert np.array_equal(compiled[2][name], written[2][name]), name
