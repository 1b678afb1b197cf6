"""The fused tick (mjquad.sim.kernel) against the numpy tick, and the xfrc transmission against
the site motors: same bits where the kernel claims them, same accelerations to 1e-9."""

import dataclasses

import mujoco
import numpy as np
import pytest

from mjquad.core.errors import ConfigError
from mjquad.core.rotation import quat_to_matrix
from mjquad.scenario import config as scenario
from mjquad.scenario.schema import GraphConfig
from mjquad.sim import kernel
from mjquad.sim import loop as sim
from mjquad.vehicles import fleet as fleet_mod


def _short(name: str, duration: float = 2.0, **changes) -> scenario.Scenario:
    return dataclasses.replace(scenario.preset(name), duration=duration, **changes)


def _fleet(sc, **changes):
    return dataclasses.replace(sc, fleet=dataclasses.replace(sc.fleet, **changes))


CASES = {
    "thesis-f (whole-period constant delay)": _short("thesis-f"),
    "thesis-tv-sine (interpolated reads)": _short("thesis-tv-sine"),
    "thesis-tv-random (held random delays)": _short("thesis-tv-random"),
    "thesis-ring6": _short("thesis-ring6"),
    "torque_map thesis": _fleet(_short("thesis-f"), torque_map="thesis"),
    "ring:3": dataclasses.replace(_short("thesis-ring6"), topology="ring:3"),
    "rgg:40:6 (14 links each: numpy's pairwise sums)": dataclasses.replace(_short("thesis-ring6", 1.0), topology="rgg:40:6"),
    "physics at 2 kHz, records at 50 Hz": _short("thesis-f", 1.0, physics_rate=2000.0, record_rate=50.0),
    "two agents": dataclasses.replace(_short("thesis-ring6"), topology=GraphConfig(adjacency=((0, 0), (1, 0)))),
}


@pytest.mark.parametrize("name", list(CASES))
def test_fused_tick_gives_the_numpy_ticks_bits(name):
    sc = CASES[name]
    a, b = sim.run(sc, fused=False), sim.run(sc, fused=True)
    for key in ("times", "states", "inputs", "actuators"):
        np.testing.assert_array_equal(getattr(b, key), getattr(a, key), err_msg=key)
    for key in ("delays", "lost"):
        np.testing.assert_array_equal(b.extra[key], a.extra[key], err_msg=key)
    for key, value in a.channels.items():
        np.testing.assert_array_equal(b.channels[key], value, err_msg=key)
    sa, sb = a.summary(), b.summary()
    for key in ("wall_time",):
        sa.pop(key), sb.pop(key)
    assert sa == sb


def test_fused_tick_through_strided_xfrc_rows_agrees_with_the_numpy_tick():
    """xfrc_applied's vehicle rows are a strided view at six agents (the compiled signature of such a
    view must be found, not only compiled). The kernel's xfrc writer and the numpy one round the
    turned wrench differently (measured: 9e-16 m at most over 2 s): agreement within 1e-12."""
    sc = _fleet(_short("thesis-ring6"), transmission="xfrc")
    a, b = sim.run(sc, fused=False), sim.run(sc, fused=True)
    assert a.status == b.status == "completed"
    for key in ("states", "inputs", "actuators"):
        np.testing.assert_allclose(getattr(b, key), getattr(a, key), rtol=1e-9, atol=1e-12, err_msg=key)


def test_fused_tick_covers_only_what_it_computes_the_same():
    sc = _short("thesis-f", duration=0.1)
    assert sim._Loop(sim.resolve(sc), None).fused is not None
    assert sim._Loop(sim.resolve(sc), "reference").fused is None
    packet = dataclasses.replace(sc, network=dataclasses.replace(sc.network, semantics="packet"))
    assert sim._Loop(sim.resolve(packet), None).fused is None
    with pytest.raises(ConfigError, match="fused = True"):
        sim.run(packet, fused=True)
    current = _fleet(sc, derivative_source="current")
    assert sim._Loop(sim.resolve(current), None).fused is None
    leader = dataclasses.replace(_short("thesis-waypoints", duration=0.1))
    assert sim._Loop(sim.resolve(leader), None).fused is None


def test_fused_tick_diverges_like_the_numpy_tick():
    sc = _short("thesis-f", duration=5.0, gains="k2=0.26,0.43;k4=11,20,9.8,1.4")  # tilts past 85 deg at 2.3 s
    a, b = sim.run(sc, fused=False), sim.run(sc, fused=True)
    assert a.status == b.status == "diverged"
    assert (a.status_time, a.reason) == (b.status_time, b.reason)
    np.testing.assert_array_equal(a.states, b.states)


def _pair(n=6, seed=0):
    rng = np.random.default_rng(seed)
    pos, eul = rng.normal(scale=5.0, size=(n, 3)), rng.normal(scale=0.3, size=(n, 3))
    site = fleet_mod.build(fleet_mod.FleetSpec(positions=pos, euler=eul))
    xfrc = fleet_mod.build(fleet_mod.FleetSpec(positions=pos, euler=eul, actuation="xfrc"))
    return rng, site, xfrc


def test_xfrc_route_gives_the_site_motors_accelerations_to_1e_9():
    """mj_forward on one state with one wrench both ways: qacc agrees to 1e-9 (relative)."""
    rng, site, xfrc = _pair()
    n = site.n_agents
    ds, dx = site.make_data(), xfrc.make_data()
    qpos = ds.qpos.reshape(n, 7).copy()
    qpos[:, 3:] += rng.normal(scale=0.2, size=(n, 4))  # an arbitrary attitude (MuJoCo normalises it)
    qvel = rng.normal(size=6 * n)
    for d in (ds, dx):
        d.qpos[:], d.qvel[:] = qpos.ravel(), qvel
    thrust, torque = rng.uniform(5.0, 9.0, size=n), rng.normal(scale=0.1, size=(n, 3))
    ds.ctrl.reshape(n, 4)[:, 0], ds.ctrl.reshape(n, 4)[:, 1:] = thrust, torque
    fleet_mod.apply_body_wrench(dx, xfrc, thrust, torque, quat_to_matrix(qpos[:, 3:]))
    mujoco.mj_forward(site.model, ds)
    mujoco.mj_forward(xfrc.model, dx)
    scale = np.abs(ds.qacc).max()
    assert np.abs(ds.qacc - dx.qacc).max() <= 1e-9 * scale
    # the kernel's own write (R from the quaternion in compiled code) gives the same
    dx.xfrc_applied[:] = 0.0
    kernel.write_xfrc(np.column_stack([thrust, torque]), dx.qpos.reshape(n, 7), dx.qvel.reshape(n, 6), 0.0,
                      dx.xfrc_applied[xfrc.body_rows])
    mujoco.mj_forward(xfrc.model, dx)
    assert np.abs(ds.qacc - dx.qacc).max() <= 1e-9 * scale


def test_xfrc_transmission_over_a_run_stays_far_below_a_centimetre():
    """The wrench held in world axes over a step (site motors turn with the body inside RK4's
    substeps): over 20 s of thesis-f the positions differ by micrometres."""
    sc = _short("thesis-f", duration=20.0)
    site, xfrc = sim.run(sc), sim.run(_fleet(sc, transmission="xfrc"))
    gap = np.abs(site.states[..., :3] - xfrc.states[..., :3]).max()
    print(f"site vs xfrc over 20 s: {gap:.3g} m")
    assert 0.0 < gap < 1e-4, gap
    short = _fleet(_short("thesis-f", duration=3.0), transmission="xfrc")  # the numpy route writes the same wrench
    np.testing.assert_allclose(sim.run(short, fused=False).states, sim.run(short).states, rtol=0, atol=1e-9)


# The facts the kernel's bit-exactness rests on, checked on this machine's numpy and BLAS (when one
# fails, the fused-vs-numpy tests above fail too; these name the reason).
def test_numpy_transcendentals_do_not_depend_on_an_elements_position():
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-1.4, 1.4, 301), rng.uniform(0.1, 1.0, 301)
    for f, args in ((np.tan, (x,)), (np.arcsin, (x / 1.5,)), (np.arctan2, (x, y))):
        whole = f(*args)
        for start, length in ((0, 1), (5, 3), (17, 8), (100, 13), (290, 11)):
            part = f(*(a[start: start + length] for a in args))
            np.testing.assert_array_equal(part, whole[start: start + length], err_msg=f.__name__)
        strided = f(*(a[::3] for a in args))
        np.testing.assert_array_equal(strided, whole[::3], err_msg=f.__name__)


def test_numpy_cos_and_sin_are_libms():
    import math

    x = np.random.default_rng(4).normal(scale=0.7, size=2000)
    assert np.array_equal(np.cos(x), [math.cos(v) for v in x]) and np.array_equal(np.sin(x), [math.sin(v) for v in x])


def test_matmul_is_the_sequential_fma_chain_and_reduceat_the_pairwise_sum():
    import numba

    @numba.njit
    def chain(s, L, out):
        for i in range(s.shape[0]):
            for c in range(L.shape[1]):
                acc = 0.0
                for j in range(L.shape[0]):
                    acc = kernel._fma(s[i, j], L[j, c], acc)
                out[i, c] = acc

    rng = np.random.default_rng(5)
    L = np.zeros((10, 3))
    L[[0, 1], 0], L[[6, 7, 8, 9], 1], L[[2, 3, 4, 5], 2] = rng.normal(size=2), rng.normal(size=4), rng.normal(size=4)
    for n in (2, 4, 7, 64, 1024):
        s, out = rng.normal(size=(n, 10)), np.empty((n, 3))
        chain(s, L, out)
        np.testing.assert_array_equal(out, s @ L, err_msg=f"N = {n}")
    diff = rng.normal(size=(300, 10))
    starts = np.array([0, 1, 3, 12, 40, 200])
    want = np.add.reduceat(diff, starts, axis=-2)
    ends = list(starts[1:]) + [300]
    for h, (a, b) in enumerate(zip(starts, ends)):
        for j in range(10):
            got = diff[a, j] if b - a == 1 else diff[a, j] + kernel._pairwise(diff, a + 1, b - a - 1, j)
            assert got == want[h, j], (a, b, j)


def test_compiled_chunks_call_numpys_own_loops_and_mj_step():
    """The chunk path is the one taken (not a silent fallback), and the loops it calls give
    numpy's floats at every size and offset (a table read wrongly would not)."""
    nat = kernel.native()
    assert nat is not None
    rng = np.random.default_rng(3)
    call, none = np.zeros(7, np.int64), np.empty(0)
    for n in (1, 3, 8, 17, 2048):
        a, b, s = rng.normal(size=n), rng.normal(size=n), rng.uniform(-1, 1, n)
        out = np.empty((3, n))
        kernel._ufunc(nat[0], nat[1], call, a, b, out[0])
        kernel._ufunc(nat[2], nat[3], call, s, none, out[1])
        kernel._ufunc(nat[4], nat[5], call, a, none, out[2])
        np.testing.assert_array_equal(out, [np.arctan2(a, b), np.arcsin(s), np.tan(a)])
    lp = sim._Loop(sim.resolve(_short("thesis-f", 0.05)), None)
    assert lp.fused is not None and lp.fused.nat is not None
    t0 = lp.plant.data.time
    status, _, _ = lp.run(False)
    assert status == "completed" and lp.plant.data.time == pytest.approx(t0 + 0.05)  # mj_step ran 50 times
    assert lp.rec.n == 6 and np.all(lp.rec.times[:6] == np.arange(6) / 100.0)  # rows written in the kernel


def test_random_delay_block_gives_the_per_tick_draws():
    from mjquad.network.delays import RandomDelay

    model = RandomDelay(tau=0.5, bound=0.1, rate=10.0)
    one, many = model.sampler(5, np.random.default_rng(7)), model.sampler(5, np.random.default_rng(7))
    times = np.arange(0, 2500) / 1000.0
    want = np.array([one(t) for t in times])
    got = np.empty_like(want)
    for a in range(0, times.size, 333):  # chunks that straddle hold segments
        many.block(times[a:a + 333], got[a:a + 333])
    np.testing.assert_array_equal(got, want)
