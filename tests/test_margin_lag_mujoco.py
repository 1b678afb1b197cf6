"""The lag's cost is predicted and seen: with a 0.1 s motor lag the exact margin of the
lagged linear model brackets what MuJoCo does, at a delay where the same run without lag converges.

Case e with Table 6.1's gains: lag-free margin 0.301 s, lagged (0.1 s) margin 0.213 s (the z loop
at the largest eigenvalue of L, 2 + sqrt 3), so 1.1x the lagged margin (0.234 s) is well inside the
lag-free one. Rotor mode, one first-order lag per rotor (a linear mixer: the same lag on [T, tau]).
Followers start 1 m from the leader, one 0.5 m higher: the critical z mode is excited.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mjquad
from mjquad.control.gains import PRESETS
from mjquad.design import margin
from mjquad.network import topology
from mjquad.scenario import config as C

LAG = 0.1  # s
NEAR = ((0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (0.0, 1.0, 1.5), (0.0, -1.0, 1.0))


def _lagged_margin() -> float:
    return margin.delay_margin(topology.case("e"), PRESETS["thesis-tv-e"], LAG).margin


def _run(frac: float, lag: float):
    sc = dataclasses.replace(C.preset("thesis-tv-random"), name="lag", initial=C.InitialConfig(preset=None, positions=NEAR))
    sc = C.override(sc, {"network.delay.model": "constant", "network.delay.bound": 0.0, "fleet.actuation": "rotors",
                         "fleet.motor_tau": lag, "network.delay.tau": frac * _lagged_margin(), "duration": 20.0,
                         "control_rate": 500.0, "record_rate": 50.0})
    r = mjquad.run(sc)
    e, t = r.consensus_error, r.times
    envelope = [float(e[(t >= a) & (t < a + 5)].max()) for a in (5, 10, 15)]
    return r, envelope


def test_the_case_is_one_where_the_lag_costs_more_than_ten_percent():
    ideal = margin.delay_margin(topology.case("e"), PRESETS["thesis-tv-e"]).margin
    assert _lagged_margin() == pytest.approx(0.2127, abs=5e-4) and ideal == pytest.approx(0.3009, abs=5e-4)
    assert ideal > 1.25 * _lagged_margin()


@pytest.mark.slow
def test_lagged_margin_is_bracketed_on_mujoco_and_the_lag_free_run_converges_there():
    below, env_below = _run(0.9, LAG)
    assert below.status == "completed" and below.summary()["t_c"] is not None
    assert all(b < 0.5 * a for a, b in zip(env_below, env_below[1:])), env_below  # decays, about 3x per 5 s
    above, env_above = _run(1.1, LAG)
    assert above.summary()["t_c"] is None
    assert env_above[2] > 1.5 * env_above[1] > env_above[0], env_above  # grows about 2x per 5 s once the rest decayed
    ideal, env_ideal = _run(1.1, 0.0)
    assert ideal.status == "completed" and ideal.summary()["t_c"] is not None
    assert all(b < 0.5 * a for a, b in zip(env_ideal, env_ideal[1:])), env_ideal
    # the recorded rotor thrusts did lag: the lagged run's first command step is not followed at once
    f_cmd, f = above.extra["rotor_commands"], above.extra["rotor_thrusts"]
    assert np.abs(f - f_cmd).max() > 1e-3
