"""Large fleets: the xfrc route and the fused tick at 64 and 1024 vehicles."""

import dataclasses

import numpy as np
import pytest

from mjquad.bench.scale import scenario_for
from mjquad.sim import loop as sim
from mjquad.sim import preflight

from conftest import uncompiled


def test_xfrc_fleet_of_64_on_rgg_compiled_matches_the_same_code_uncompiled(tmp_path):
    sc = scenario_for(64, "rgg", 0.3)
    (a,), b = uncompiled([sc], tmp_path), sim.run(sc)
    assert a.status == b.status == "completed"
    np.testing.assert_allclose(b.states, a.states, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.inputs[0], a.inputs[0], rtol=1e-12, atol=1e-15)  # numba's code against Python's


def test_preflight_costs_the_xfrc_route_without_actuators_or_n_squared_steps():
    site, xfrc = (preflight.estimate(scenario_for(1024, "ring", 10.0, t)) for t in ("site", "xfrc"))
    assert site.model_actuators == 4096 and xfrc.model_actuators == 0
    assert xfrc.wall_s < site.wall_s / 10


@pytest.mark.slow
def test_1024_vehicles_for_10_simulated_seconds_complete_and_record():
    sc = scenario_for(1024, "ring", 10.0)
    r = sim.run(sc)
    assert r.status == "completed", r.reason
    assert r.states.shape == (1001, 1024, 12) and np.all(np.isfinite(r.states))  # 100 Hz and the final tick
    # the leader's one receiver (agent 1) closes on it (consensus over the whole ring takes far longer)
    gap = np.linalg.norm(r.states[:, 1, :3] - r.states[:, 0, :3], axis=-1)
    assert gap[-1] < gap[0] - 1.0
