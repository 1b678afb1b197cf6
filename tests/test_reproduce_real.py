"""The report's "Beyond the thesis: real vehicles" section: the margin-vs-lag table and the ladder
table (here on a cheap scenario; ``reproduce --quick`` runs thesis-f's, see test_reproduce.py)."""

from __future__ import annotations

import dataclasses

from mjquad.control.gains import PRESETS
from mjquad.design import margin
from mjquad.network import topology
from mjquad.scenario import config as C
from mjquad.scenario.presets import REALISTIC_PI_OPTIONS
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


def test_the_report_flies_the_ladder_per_law(tmp_path):
    """The report's ladder again for each law of real_vehicles_controllers: the rungs named by law,
    the laws in the notes; the se3 stack at the fastest rate up to 500 Hz that divides the control rate."""
    near = ((0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (0.0, 1.0, 1.5), (0.0, -1.0, 1.0))
    sc = dataclasses.replace(C.preset("thesis-f"), name="cheap", initial=C.InitialConfig(preset=None, positions=near))
    sc = C.override(sc, {"network.delay.tau": 0.1, "physics_rate": 200.0, "control_rate": 200.0, "record_rate": 50.0,
                         "duration": 6.0})
    laws = R.real_vehicles_controllers(sc)
    assert laws["flight_stack=se3"].flight_stack.rate == 200.0
    assert R.real_vehicles_controllers(C.override(sc, {"control_rate": 750.0, "physics_rate": 750.0,
                                                       "record_rate": 50.0}))["flight_stack=se3"].flight_stack.rate == 250.0
    t = R.table_real_vehicles(R.Settings(quick=True), tmp_path, sc, ablate.Settings(effects=("rotors",), bisect=False,
                                                                                    workers=1), laws)
    assert t.title == f"{R.REAL_TITLE}: the realism ladder of cheap per law (mjquad ablate)"
    assert [r[0] for r in t.rows] == ["ideal", "rotors", "ideal (options)", "rotors (options)",
                                      "ideal (flight_stack=se3)", "rotors (flight_stack=se3)",
                                      "ideal (thesis-f-realistic-pi)", "rotors (thesis-f-realistic-pi)"]
    assert all(r[1] == "completed" for r in t.rows)
    assert "over the se3 stack at 200 Hz, the law at 50 Hz;" in t.notes[-1] and "station_pole = 1.5" in t.notes[-1]
    assert "over the se3 stack at 200 Hz, K_i 2, 2, 4, the law at 50 Hz, flying an onboard reference" in t.notes[-1]


def test_the_full_report_passes_every_law_to_the_ladder_and_quick_mode_none(tmp_path, monkeypatch):
    """The wiring of table_real_vehicles without a scenario: full mode hands ablate.ladder thesis-f at
    the presets' rates and real_vehicles_controllers of it (the se3 stack at 500 Hz), with the delay
    search on; quick mode hands it no laws. The ladder itself is stubbed: its runs are tested above."""
    seen = []

    def ladder(sc, settings, controllers):
        seen.append((sc, settings, controllers))
        raise RuntimeError("stop")  # what the table does with a result is tested above

    monkeypatch.setattr(ablate, "ladder", ladder)
    for quick in (False, True):
        try:
            R.table_real_vehicles(R.Settings(quick=quick), tmp_path)
        except RuntimeError as e:
            assert str(e) == "stop"
    (full_sc, full_set, laws), (quick_sc, quick_set, none) = seen
    assert full_sc.control_rate == C.preset("thesis-f").control_rate and full_set.bisect
    assert list(laws) == ["options", "flight_stack=se3", "thesis-f-realistic-pi"]
    assert laws["options"] == dataclasses.replace(full_sc, controller_options=REALISTIC_PI_OPTIONS)
    assert laws["thesis-f-realistic-pi"] == C.preset("thesis-f-realistic-pi")  # its stack at 500 Hz already
    assert laws["flight_stack=se3"].flight_stack.rate == 500.0 and laws["flight_stack=se3"].flight_stack.outer_rate == 50.0
    assert dataclasses.replace(laws["flight_stack=se3"], flight_stack=full_sc.flight_stack) == full_sc
    assert none is None and quick_sc.control_rate == 200.0 and not quick_set.bisect
