"""The realism ladder: the effects table, the ladder's machinery on a cheap
scenario (a few seconds of flight at 500 Hz, in-process), and ``mjquad ablate``."""

from __future__ import annotations

import dataclasses
import json

import pytest

import mjquad
from mjquad.cli.app import main
from mjquad.core.errors import ConfigError
from mjquad.scenario import config as C
from mjquad.scenario import realism
from mjquad.thesis import ablate

NEAR = ((0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (0.0, 1.0, 1.5), (0.0, -1.0, 1.0))  # followers 1 m from the leader


def _cheap() -> C.Scenario:
    """Case e with Table 6.1's gains (linear margin 0.301 s), 10 s from 1 m: settles in about 7 s."""
    sc = dataclasses.replace(C.preset("thesis-tv-random"), name="cheap",
                             initial=C.InitialConfig(preset=None, positions=NEAR))
    return C.override(sc, {"network.delay.model": "constant", "network.delay.bound": 0.0, "network.delay.tau": 0.1,
                           "physics_rate": 500.0, "control_rate": 500.0, "record_rate": 50.0, "duration": 10.0})


def _get(sc, key):
    obj = sc
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


@pytest.mark.parametrize("name", list(realism.EFFECTS))
def test_every_effect_sets_its_keys(name):
    sc = C.preset("thesis-f")
    out = realism.effect(sc, name)
    for key, value in realism.EFFECTS[name].items():
        got = _get(out, key)
        assert (tuple(got) if isinstance(got, (list, tuple)) else got) == value, key
    assert out != sc


def test_effects_agree_on_shared_keys_and_realistic_has_them_all():
    seen = {}
    for name, changes in realism.EFFECTS.items():
        for key, value in changes.items():
            assert seen.setdefault(key, value) == value, (name, key)
    sc = realism.realistic(C.preset("thesis-f"))
    for key, value in seen.items():
        got = _get(sc, key)
        assert (tuple(got) if isinstance(got, (list, tuple)) else got) == value, key


def test_unknown_effect_or_key_fails_loudly():
    with pytest.raises(ConfigError, match="effect 'nope': unknown; expected one of"):
        realism.effect(C.preset("thesis-f"), "nope")
    with pytest.raises(ConfigError, match="unknown key"):  # what an entry with a missing key would hit
        C.override(C.preset("thesis-f"), {"aero.no_such_key": True})


def test_rungs_are_ideal_each_effect_and_all():
    sc = C.preset("thesis-f")
    r = ablate.rungs(sc)
    assert list(r) == ["ideal", *realism.EFFECTS, "all"] and r["ideal"] is sc
    assert list(ablate.rungs(sc, ["mismatch"])) == ["ideal", "mismatch"]


@pytest.fixture(scope="module")
def cheap_ladder():
    sc = _cheap()
    return sc, ablate.ladder(sc, ablate.Settings(effects=("mismatch",), steps=1, workers=1))


def test_ladder_table_has_the_columns_and_a_row_per_rung(cheap_ladder):
    _, res = cheap_ladder
    rows = ablate.table_rows(res)
    assert [r[0] for r in rows] == ["ideal", "mismatch"]
    assert all(len(r) == len(ablate.COLUMNS) and all(c for c in r) for r in rows)
    md = ablate.markdown(res)
    assert "| " + " | ".join(ablate.COLUMNS) + " |" in md
    for r in res["rungs"]:
        assert set(ablate.METRICS) <= set(r) and r["linear_margin"] == pytest.approx(0.3009, abs=1e-3)
    assert res["rungs"][1]["overrides"]["mismatch.mass"] == 0.05


def test_ideal_rung_equals_a_plain_run(cheap_ladder):
    sc, res = cheap_ladder
    plain = mjquad.run(sc).summary()
    ideal = res["rungs"][0]
    for key in ablate.METRICS:
        assert ideal[key] == plain.get(key), key
    assert ideal["status"] == plain["status"] == "completed" and ideal["t_c"] is not None


def test_bisected_delay_brackets_a_converged_and_a_failed_run(cheap_ladder):
    sc, res = cheap_ladder
    lost = res["rungs"][0]["convergence_lost"]
    lo, hi = lost["bracket"]
    lo0, hi0 = 0.1, ablate.HI_FACTOR * res["rungs"][0]["linear_margin"]  # the default bracket
    assert hi - lo == pytest.approx((hi0 - lo0) / 2, rel=1e-9)  # one halving
    assert lo < res["rungs"][0]["linear_margin"] * 1.1 and hi > res["rungs"][0]["linear_margin"] * 0.9
    by_tau = {p["tau"]: p["converged"] for p in lost["probes"]}
    assert by_tau[lo] is True and by_tau[hi] is False and len(by_tau) == 3
    assert ablate.probe(sc.with_delay(lo))["converged"]  # rerun both ends: real runs, same verdicts
    assert not ablate.probe(sc.with_delay(hi))["converged"]


def test_ladder_files(cheap_ladder, tmp_path):
    _, res = cheap_ladder
    paths = ablate.write(res, tmp_path)
    assert [p.name for p in paths] == list(ablate.FILES)
    data = json.loads((tmp_path / "ablate.json").read_text())
    assert [r["rung"] for r in data["rungs"]] == ["ideal", "mismatch"]
    assert (tmp_path / "ablate.png").stat().st_size > 5000
    assert (tmp_path / "ablate.md").read_text() == ablate.markdown(res)


def test_settings_refuse_bad_values():
    for kw, match in (({"steps": -1}, "steps"), ({"bracket": (2.0, 1.0)}, "bracket"),
                      ({"effects": ("nope",)}, "effect 'nope'")):
        with pytest.raises(ConfigError, match=match):
            ablate.Settings(**kw)


def test_cli_ablate_writes_the_table(tmp_path, capsys):
    toml = tmp_path / "cheap.toml"
    toml.write_text(C.to_toml(_cheap()))
    out = tmp_path / "ladder"
    code = main(["ablate", str(toml), "--out", str(out), "--effects", "mismatch", "--no-bisect", "--workers", "1",
                 "--duration", "4", "-q"])
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(ablate.FILES)
    data = json.loads((out / "ablate.json").read_text())
    assert data["duration"] == 4.0 and "convergence_lost" not in data["rungs"][0]
    assert "not searched" in (out / "ablate.md").read_text()
    # an earlier ladder's folder is rewritten
    assert main(["ablate", str(toml), "--out", str(out), "--effects", "mismatch", "--no-bisect", "--workers", "1",
                 "--duration", "2", "-q"]) == 0
    assert json.loads((out / "ablate.json").read_text())["duration"] == 2.0


@pytest.mark.parametrize("args,needle", [
    (["--effects", "nope"], "effect 'nope'"),
    (["--bracket", "2,1"], "bracket"),
    (["--bracket", "x"], "--bracket"),
    (["--steps", "-1"], "steps"),
    (["--workers", "0"], "--workers"),
    (["--set", "wind.sigma=-1"], "wind.sigma"),
    (["--controller", "thesis-f-realistic-pi", "--controller", "thesis-f-realistic-pi"], "a second controller labelled"),
])
def test_cli_ablate_bad_input_is_one_line_exit_2(tmp_path, capsys, args, needle):
    out = tmp_path / "x"
    assert main(["ablate", "thesis-f", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and "Traceback" not in err
    assert not out.exists()


def test_cli_ablate_refuses_a_folder_of_other_files(tmp_path, capsys):
    (tmp_path / "mine.txt").write_text("keep")
    assert main(["ablate", "thesis-f", "--out", str(tmp_path), "--no-bisect"]) == 2
    assert (tmp_path / "mine.txt").read_text() == "keep"


def _without_wall_time(x):
    if isinstance(x, dict):
        return {k: _without_wall_time(v) for k, v in x.items() if k != "wall_time"}
    if isinstance(x, list):
        return [_without_wall_time(v) for v in x]
    return x


def test_two_workers_give_the_same_ladder(cheap_ladder):
    sc, res = cheap_ladder  # one worker, in this process
    pooled = ablate.ladder(sc, ablate.Settings(effects=("mismatch",), steps=1, workers=2))
    assert _without_wall_time(pooled) == _without_wall_time(res)


def test_cli_ablate_flies_the_ladder_again_per_controller(tmp_path, capsys):
    toml, pi = tmp_path / "cheap.toml", tmp_path / "pi.toml"
    toml.write_text(C.to_toml(_cheap()))
    pi.write_text('base = "thesis-f"\n[controller]\nstation_pole = 1.0\ndisturbance_bandwidth = [2.0, 6.0]\n')
    out = tmp_path / "ladder"
    assert main(["ablate", str(toml), "--out", str(out), "--effects", "mismatch", "--no-bisect", "--workers", "1",
                 "--duration", "2", "-q", "--controller", str(pi)]) == 0
    rows = {r["rung"]: r for r in json.loads((out / "ablate.json").read_text())["rungs"]}
    own = [n for n in rows if "(" not in n]
    assert own and sorted(rows) == sorted(own + [f"{n} (pi)" for n in own])
    for n in own:
        assert rows[n]["controller_options"] == {}
        assert rows[f"{n} (pi)"]["controller_options"] == {"station_pole": 1.0, "disturbance_bandwidth": [2.0, 6.0]}
        assert rows[f"{n} (pi)"]["final_error"] != rows[n]["final_error"]  # another law flew it
    assert "ideal (pi)" in (out / "ablate.md").read_text()
    assert main(["ablate", str(toml), "--out", str(tmp_path / "y"), "--controller", "nope.toml"]) == 2
    err = capsys.readouterr().err.strip()
    assert "nope.toml" in err and "\n" not in err and not (tmp_path / "y").exists()


def test_cli_ablate_flies_the_ladder_again_over_a_flight_stack(tmp_path):
    toml = tmp_path / "cheap.toml"
    toml.write_text(C.to_toml(_cheap()))
    out = tmp_path / "ladder"
    assert main(["ablate", str(toml), "--out", str(out), "--effects", "mismatch", "--no-bisect", "--workers", "1",
                 "--duration", "2", "-q", "--flight-stack", "se3"]) == 0
    rows = {r["rung"]: r for r in json.loads((out / "ablate.json").read_text())["rungs"]}
    own = [n for n in rows if "(" not in n]
    assert own and sorted(rows) == sorted(own + [f"{n} (flight_stack=se3)" for n in own])
    for n in own:
        assert rows[n]["flight_stack"] == "none" and rows[f"{n} (flight_stack=se3)"]["flight_stack"] == "se3"
        assert rows[f"{n} (flight_stack=se3)"]["final_error"] != rows[n]["final_error"]  # the stack flew it


def test_a_stack_rung_s_linear_margin_is_the_outer_loop_s_with_an_ideal_stack():
    from mjquad.design import margin
    from mjquad.scenario.config import build_gains, build_topology

    sc = C.override(C.preset("thesis-f"), {"flight_stack.kind": "se3"})
    topo = build_topology(sc.topology)
    g = build_gains(sc, topo)
    z = margin.subsystem_margin("z", g.l2, g.k2, margin.loop_eigenvalues(topo)).margin
    assert ablate.linear_margin(sc) == z and z == margin.delay_margin(topo, g).z.margin
    assert ablate.linear_margin(C.preset("thesis-f")) == margin.delay_margin(topo, g).margin
