import dataclasses

import numpy as np
import pytest

from mjquad.design import bound
from mjquad.control import gains
from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim
from mjquad.network import topology


@pytest.fixture(scope="module")
def tv_run():
    sc = dataclasses.replace(scenario.preset("thesis-tv-sine"), duration=8.0, plant="reference")
    return sim.run(sc)


def test_bound_vanishes_without_delay_variation():
    sc = dataclasses.replace(scenario.preset("thesis-tv-sine"), duration=3.0, plant="reference").with_delay(0.1)
    sc = dataclasses.replace(sc, network=dataclasses.replace(sc.network, delay=scenario.DelayConfig(model="constant", tau=0.1)))
    r = sim.run(sc)
    b = bound.theorem2_bound(r, topology.case("e"), gains.PRESETS["thesis-tv-e"], 0.01, 0.18)
    for c in ("z", "x", "y"):
        assert b.bound[c].max() < 1e-9  # Delta = 0 for a constant delay
        assert b.observed[c].max() > 1.0


def test_bound_formula_by_hand(tv_run):
    """Recompute the z-chain bound at one instant from its definition (4.27)."""
    topo, g = topology.case("e"), gains.PRESETS["thesis-tv-e"]
    b = bound.theorem2_bound(tv_run, topo, g, 0.01, 0.18)
    k = 500  # t = 5 s
    t = tv_run.times[k]
    d2 = 0.0
    for e, j in enumerate(topo.senders):
        for col in (2, 8):  # z, zd
            f = lambda q: np.interp(q, tv_run.times, tv_run.states[:, j, col])
            d2 += (f(t - 0.1) - f(t - tv_run.extra["delays"][k, e])) ** 2
    deg2 = 3.0  # agent 2 in case e hears the leader, 3 and 4
    expected = np.sqrt(deg2 * (1.2419**2 + 1.4259**2) * d2 / (0.01 * 0.18))
    assert b.bound["z"][k] == pytest.approx(expected, rel=1e-9)
