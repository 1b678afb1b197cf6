"""The report's "Beyond the thesis: real vehicles" section: the margin-vs-lag table and the ladder
table (here on a cheap scenario; ``reproduce --quick`` runs thesis-f's, see test_reproduce.py)."""

from __future__ import annotations

import dataclasses

from mjquad.control.gains import PRESETS
from mjquad.design import margin
from mjquad.network import topology
from mjquad.scenario import config as C
from mjquad.thesis import ablate
from mjquad.thesis import reproduce as R


def test_margin_vs_lag_table():
    t = R.table_margin_lag()
    assert t.title.startswith(R.REAL_TITLE) and len(t.rows) == len(R.MOTOR_LAGS) and len(t.columns) == 8
    assert [r[0] for r in t.rows] == [f"{s:g}" for s in R.MOTOR_LAGS]
    f0 = margin.delay_margin(topology.case("f"), PRESETS["thesis-f-0.5"]).margin
    assert t.rows[0][1] == f"{f0:.4f}"
    for col in range(1, 8):
        values = [float(r[col]) for r in t.rows]
        assert all(b < a for a, b in zip(values, values[1:])), (t.columns[col], values)
    md = t.markdown()
    assert md.startswith(f"## {R.REAL_TITLE}") and "--motor-tau" in md


def test_ladder_table_of_the_report(tmp_path):
    near = ((0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (0.0, 1.0, 1.5), (0.0, -1.0, 1.0))
    sc = dataclasses.replace(C.preset("thesis-tv-random"), name="cheap", initial=C.InitialConfig(preset=None, positions=near))
    sc = C.override(sc, {"network.delay.model": "constant", "network.delay.bound": 0.0, "network.delay.tau": 0.1,
                         "physics_rate": 500.0, "control_rate": 500.0, "record_rate": 50.0, "duration": 8.0})
    t = R.table_real_vehicles(R.Settings(quick=True), tmp_path, sc,
                              ablate.Settings(effects=("rotors",), bisect=False, workers=1))
    assert t.title == f"{R.REAL_TITLE}: the realism ladder of cheap (mjquad ablate)"
    assert t.columns == list(ablate.COLUMNS) and [r[0] for r in t.rows] == ["ideal", "rotors"]
    assert all(c and c != "-" for r in t.rows for c in r)
    assert t.rows[0][2] == t.rows[1][2]  # rotors without limits or lag: the ideal rung's t_c (4 significant digits)
    assert (tmp_path / t.figures[0]).stat().st_size > 5000
    quick = R.real_vehicles_settings(R.Settings(quick=True))
    assert not quick.bisect and R.real_vehicles_settings(R.Settings()).bisect
