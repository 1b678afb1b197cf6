"""The delayed-message layer, checked against MuJoCo's own sensor history buffers."""

import mujoco
import numpy as np
import pytest

from mjquad.core.errors import ConfigError
from mjquad.network.delays import ConstantDelay
from mjquad.network.layer import History, Network

DT = 0.001

# A hinge driven by a sinusoidal motor: its angle is a smooth, non-polynomial signal.
PENDULUM = """
<mujoco>
  <option timestep="{dt}" integrator="RK4" gravity="0 0 0"/>
  <worldbody><body><joint name="hinge" type="hinge" damping="0.05"/>
    <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="0.1"/></body></worldbody>
  <actuator><motor name="m" joint="hinge"/></actuator>
  <sensor><jointpos name="angle" joint="hinge" nsample="{nsample}" interp="linear"/></sensor>
</mujoco>
"""


@pytest.mark.parametrize("tau", [0.0, 0.005, 0.0123, 0.05])
def test_constant_delay_matches_mujoco_sensor_history(tau):
    nsample = int(np.ceil(0.06 / DT)) + 2
    m = mujoco.MjModel.from_xml_string(PENDULUM.format(dt=DT, nsample=nsample))
    d = mujoco.MjData(m)
    net = Network([0], [0], 1, ConstantDelay(tau), DT, np.zeros((1, 12)))
    out = np.zeros(1)
    worst, checked = 0.0, 0
    for k in range(200):
        t = k * DT
        d.ctrl[0] = np.sin(40.0 * t) + 0.5 * np.cos(97.0 * t)
        mujoco.mj_forward(m, d)
        net.publish(t, np.pad(d.sensordata[:1], (0, 11))[None])  # the same sample MuJoCo pushes
        mujoco.mj_step(m, d)  # pushes sensordata with timestamp t
        if t - tau < 0:
            continue
        ours = net.deliver(t).neighbours[0, 0]
        ptr = mujoco.mj_readSensor(m, d, 0, t - tau, out, 1)
        theirs = (ptr if ptr is not None else out)[0]
        worst = max(worst, abs(ours - theirs))
        checked += 1
    assert checked > 100
    assert worst < 1e-12, f"max |network - mj_readSensor| = {worst:g}"


def test_history_before_zero_hold_and_zero():
    x0 = np.arange(24.0).reshape(2, 12)
    hold = Network([1], [0], 2, ConstantDelay(0.1), DT, x0, "hold")
    zero = Network([1], [0], 2, ConstantDelay(0.1), DT, x0, "zero")
    for net in (hold, zero):
        net.publish(0.0, x0 + 100.0)
    np.testing.assert_array_equal(hold.deliver(0.0).neighbours[0], x0[0])
    np.testing.assert_array_equal(zero.deliver(0.0).neighbours[0], np.zeros(12))
    np.testing.assert_array_equal(hold.deliver(0.0).own, x0)


def test_interpolates_linearly_between_publish_instants():
    net = Network([1], [0], 2, ConstantDelay(0.0025), DT, np.zeros((2, 12)))
    for k in range(10):
        net.publish(k * DT, np.full((2, 12), float(k) ** 2))
    # t - tau = 0.0065 s lies between samples 6 (36) and 7 (49)
    got = net.deliver(9 * DT).neighbours[0, 0]
    assert got == pytest.approx(36 + 0.5 * 13, abs=1e-12)


def test_buffer_sized_from_largest_delay():
    h = History(np.zeros((3, 12)), DT, 0.5)
    assert h.size == 502  # 500 periods back, plus the current and one for interpolation
    net = Network([1, 2], [0, 1], 3, ConstantDelay(0.5), DT, np.zeros((3, 12)))
    for k in range(2000):
        net.publish(k * DT, np.full((3, 12), float(k)))
        got = net.deliver(k * DT).neighbours[:, 0]
        assert np.all(got == max(k - 500, 0))


def test_one_fleet_a_network_and_a_leading_axis_refused_by_its_shape():
    """A network carries one fleet's states (fleets side by side are separate runs); a leading
    batch axis is refused in one line that names the shape expected."""
    x0 = np.random.default_rng(1).normal(size=(5, 3, 12))
    with pytest.raises(ConfigError, match=r"initial_state has shape \(5, 3, 12\); expected \(3, 12\)"):
        Network([1, 2], [0, 1], 3, ConstantDelay(0.002), DT, x0)


def test_bad_input():
    with pytest.raises(ConfigError, match="network.delay.tau"):
        ConstantDelay(-0.1)
    with pytest.raises(ConfigError, match="initial_history"):
        Network([1], [0], 2, ConstantDelay(0.1), DT, np.zeros((2, 12)), "ones")


def test_whole_period_fast_path_equals_interpolated_read():
    """A constant delay of whole periods takes one indexed read; it must equal the general path."""
    rng = np.random.default_rng(8)
    frames = np.cumsum(rng.normal(size=(700, 3, 12)), axis=0)
    fast = Network([1, 2, 2], [0, 0, 1], 3, ConstantDelay(0.5), DT, frames[0])
    assert fast._lag == 500
    for k, f in enumerate(frames):
        fast.publish(k * DT, f)
        got = fast.deliver(k * DT).stacked
        general = fast.history.read(np.full(fast._readers.size, k * DT - 0.5), fast._readers)
        np.testing.assert_array_equal(got, general)
    assert np.all(fast.counters["delivered"] == 700) and np.all(fast.age == 0.5)
    assert Network([1], [0], 2, ConstantDelay(0.0105), DT, np.zeros((2, 12)))._lag is None
