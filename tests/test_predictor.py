"""The predictor baseline flies thesis-f where the thesis law no longer converges in time.

Measured with ``python -m mjquad.bench.predictor`` (120 s runs, cutoff 0.1 m): at tau = 1.75 s the
thesis law has not converged after 120 s (error 0.18 m) while the predictor reaches t_c = 46.9 s.
A 60 s run of the predictor checks the latter with a looser bound.
"""

import dataclasses

import numpy as np

from mjquad.core import metrics
from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim

TAU = 1.75  # s: beyond the thesis law's measured convergence boundary (1.73 s) for thesis-f


def test_predictor_converges_on_thesis_f_at_a_long_delay():
    sc = dataclasses.replace(scenario.preset("thesis-f").with_delay(TAU), duration=60.0)
    r = sim.run(sc, controller="predictor")
    assert r.status == "completed", r.reason
    assert r.meta["controller"] == "predictor"
    np.testing.assert_allclose(r.extra["delays"][-1], TAU)  # the network really delivered 1.75 s old states
    e = np.array([metrics.consensus_error(s) for s in r.states])
    assert e[0] > 10.0  # m: the followers start 10-14 m away
    t_c = r.metrics()["t_c"]
    assert t_c is not None and t_c < 52.0  # measured 46.9 s
    last = r.times >= 50.0
    assert e[last].max() < sc.cutoff
