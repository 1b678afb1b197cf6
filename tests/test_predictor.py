"""The predictor baseline flies thesis-f at a delay the thesis law cannot take.

tau = 1.6 s lies between the exact linear delay margins of the two laws for thesis-f-0.5 on f
(thesis 1.492 s, predictor 1.695 s; ``mjquad.bench.predictor.exact_margins``). There the thesis law
is unstable (its error dips to 2 mm around 150 s, then grows: 2.3 m by 400 s) while the predictor
converges (measured, 120 s: t_c = 37.0 s, error shrinking about 6x every 20 s). A 60 s run checks
the predictor with a looser bound.
"""

import dataclasses

import numpy as np
import pytest

from mjquad.bench.predictor import exact_margins
from mjquad.core import metrics
from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim

TAU = 1.6  # s


def test_tau_lies_between_the_two_exact_margins():
    m = exact_margins()
    assert m["thesis"] < TAU < m["predictor"]


@pytest.mark.slow  # half a minute of flight (the slow suite runs in CI after the quick one)
def test_predictor_converges_on_thesis_f_beyond_the_thesis_margin():
    sc = dataclasses.replace(scenario.preset("thesis-f").with_delay(TAU), duration=60.0)
    r = sim.run(sc, controller="predictor")
    assert r.status == "completed", r.reason
    assert r.meta["controller"] == "predictor"
    np.testing.assert_allclose(r.extra["delays"][-1], TAU)  # the network really delivered 1.6 s old states
    e = np.array([metrics.consensus_error(s) for s in r.states])
    assert e[0] > 10.0  # m: the followers start 10-14 m away
    t_c = r.metrics()["t_c"]
    assert t_c is not None and t_c < 45.0  # measured 37.0 s
    late, later = e[(r.times >= 40) & (r.times < 50)].max(), e[r.times >= 50].max()
    assert later < 0.5 * late and later < 0.05  # m: still shrinking at the end (measured 0.077 then 0.031)
