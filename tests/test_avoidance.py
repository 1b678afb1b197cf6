"""Collision avoidance on delayed information: the CBF filter's closed form and margin
rule, and the closed-loop acceptance runs (rendezvous-avoid; delay-unaware vs delay-aware at
tau = 0.5 s)."""

import dataclasses

import numpy as np
import pytest

from mjquad.control import safety as sf
from mjquad.core.errors import ConfigError
from mjquad.network.layer import Delivery
from mjquad.scenario import config as S
from mjquad.sim import loop as sim


def test_margin_rule():
    age = np.array([0.0, 0.1, 0.5])
    aware = sf.SafetySettings("delay-aware", 0.54, v_max=1.5, a_max=2.0)
    np.testing.assert_allclose(aware.margin(age), 0.54 + 1.5 * age + 0.5 * 2.0 * age**2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(sf.SafetySettings("delay-unaware", 0.54).margin(age), 0.54)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigError, match="safety.distance"):
            sf.SafetySettings("delay-aware", bad)


def _filter(mode="delay-unaware", **kw):
    """The filter on thesis-f's context, hearing every agent through the consensus delivery rows
    given by the test (no beacon network)."""
    setup = sim.resolve(S.preset("thesis-f"))
    rec, snd = sf.all_pairs(4)
    settings = sf.SafetySettings(mode, 0.54, receivers=rec, senders=snd, **kw)
    ctx = dataclasses.replace(sim.controller_context(setup), safety=settings)
    f = sf.SafetyFilter(sim.make_controller(setup), ctx)
    return f, rec, snd


def _delivery(state, snd, age):
    stacked = np.concatenate([state, state[snd]])
    return Delivery(stacked, 4, np.full(snd.size, age))


def test_closed_form_meets_the_active_constraint_with_equality_and_leaves_safe_pairs_alone():
    f, rec, snd = _filter(accel_limit=1e9, damping=0.0)
    s = np.zeros((4, 12))
    s[:, 0:3] = [[0, 0, 0], [1.0, 0, 0], [40, 0, 0], [0, 40, 0]]  # agent 1 close to the leader
    s[1, 6] = -1.0  # closing at 1 m/s
    virtual = np.zeros((4, 3))
    virtual[1, 2] = -2.0  # and accelerating towards it (x chain)
    da = f.correction(0.0, s, _delivery(s, snd, 0.0), virtual)
    assert np.all(da[[0, 2, 3]] == 0)  # the leader never yields; far agents are not touched
    # pair (1, 0): share 1; after the correction h'' + 2 lam h' + lam^2 h = 0 exactly
    lam, p, v = f.cfg.rate, s[1, :3] - s[0, :3], s[1, 6:9] - s[0, 6:9]
    a = np.array([(virtual[1, 2] + f.k_j * 0) / f.k_a, 0, 0]) + da[1]
    h = p @ p - 0.54**2
    residual = 2 * v @ v + 2 * p @ a + 2 * lam * (2 * p @ v) + lam**2 * h
    assert abs(residual) < 1e-12 and da[1, 0] > 0


def test_delay_aware_filter_brakes_earlier_than_delay_unaware():
    s = np.zeros((4, 12))
    s[:, 0:3] = [[0, 0, 0], [3.0, 0, 0], [40, 0, 0], [0, 40, 0]]
    s[1, 6] = -1.0
    virtual = np.zeros((4, 3))
    unaware = _filter("delay-unaware", damping=0.0)
    aware = _filter("delay-aware", damping=0.0)
    d_un = unaware[0].correction(0.0, s, _delivery(s, unaware[2], 0.5), virtual)
    d_aw = aware[0].correction(0.0, s, _delivery(s, aware[2], 0.5), virtual)
    # the same geometry is judged against D = 0.54 m, and against D + v_max tau + a_max tau^2 / 2 = 1.48 m
    un_brake = 0.0 if d_un is None else d_un[1, 0]
    assert d_aw is not None and d_aw[1, 0] > un_brake + 0.1 and un_brake >= 0


def test_filter_wraps_a_registered_controller_and_is_off_by_default():
    setup = sim.resolve(S.preset("thesis-f"))
    assert sim.safety_settings(S.preset("thesis-f"), setup.topology, np.zeros((4, 12))) is None
    sc = S.preset("rendezvous-avoid")
    setup = sim.resolve(sc)
    x0 = sim.initial_state(setup.positions, setup.euler)
    ctrl = sim.make_controller(setup, "predictor", safety=sim.safety_settings(sc, setup.topology, x0))
    assert isinstance(ctrl, sf.SafetyFilter) and not ctrl.fast
    d = _delivery(x0, np.asarray(setup.topology.senders), 0.5)
    w = ctrl(0.0, x0, d, np.zeros((4, 3)))
    assert w.actuators.shape == (4, 4) and np.all(np.isfinite(w.actuators))


# A head-on swap at tau = 0.5 s: followers 1 and 2 start 16 m apart on the x axis at 5 m and their
# slots are each other's side, so they fly straight at each other (about 1.5 m/s each).
HEAD_ON = dict(positions=((0, 0, 0), (-8, 0, 5), (8, 0, 5), (0, -10, 5)),
               offsets=((0, 0, 0), (4, 0, 5), (-4, 0, 5), (0, -6, 5)))


def _head_on(mode: str) -> dict:
    sc = S.preset("rendezvous-avoid")
    sc = dataclasses.replace(sc, duration=15.0, initial=S.InitialConfig(preset=None, positions=HEAD_ON["positions"]),
                             formation=S.FormationConfig(shape="explicit", offsets=HEAD_ON["offsets"]),
                             safety=dataclasses.replace(sc.safety, mode=mode))
    return sim.run(sc).summary()


@pytest.mark.slow
def test_at_tau_half_a_second_delay_unaware_breaks_d_where_delay_aware_holds():
    un, aw = _head_on("delay-unaware"), _head_on("delay-aware")
    d = aw["safety_distance"]
    assert un["min_separation_control_rate"] < d or un["collision_count"] > 0, un
    assert aw["min_separation_control_rate"] >= d and aw["contact_events"] == 0, aw


@pytest.mark.slow
def test_rendezvous_avoid_keeps_d_has_no_contacts_and_settles():
    """Settled: over the last 30 s every pairwise distance (leader included) varies by less than
    2 cm, i.e. the fleet holds one shape (the followers then circle the leader slowly as a rigid
    body: the delayed consensus pull has a tangential part the filter does not cancel)."""
    r = sim.run(S.preset("rendezvous-avoid"))
    s = r.summary()
    d = s["safety_distance"]
    assert d == pytest.approx(2 * 0.27) and s["status"] == "completed"
    assert s["min_separation_control_rate"] >= d and s["time_below_safety_distance"] == 0.0
    assert s["contact_events"] == 0 and s["collision_count"] == 0
    late = r.times >= r.times[-1] - 30.0
    pos = r.states[late, :, :3]
    iu = np.triu_indices(4, 1)
    dist = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)[:, iu[0], iu[1]]
    assert np.ptp(dist, axis=0).max() < 0.02, np.ptp(dist, axis=0)
