"""mjquad map: map files, per-cell aggregation (residuals against the rows), the margin line, the
CLI (errors, a tiny real map, resume), and the claim verdicts on synthetic rows."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from mjquad.cli.app import main
from mjquad.core.errors import ConfigError
from mjquad.design.margin import delay_margin
from mjquad.scenario import config as S
from mjquad.sweep import claims, maps

GRID = {"network.delay.tau": [0.5, 1.0], "network.loss.p": [0.0, 0.5]}
LOSSY = {"network.semantics": "packet", "network.message_rate": 10.0, "network.loss.model": "bernoulli"}


def _spec(grid=None, m=None, **data) -> maps.MapSpec:
    return maps.from_dict({"base": "thesis-f", "set": dict(LOSSY), "grid": GRID if grid is None else grid,
                           "map": {"x": "network.delay.tau", "y": "network.loss.p", "repeats": 2} if m is None else m, **data})


# --------------------------------------------------------------------------- map files
def test_repeats_add_a_seed_axis_and_a_grid_seed_axis_is_the_repeats():
    s = _spec()
    assert s.repeats == 2 and len(s.sweep.points) == 8 and s.sweep.keys == ("network.delay.tau", "network.loss.p", "seed")
    assert sorted({p.scenario.seed for p in s.sweep.points}) == [0, 1]
    t = _spec(grid={**GRID, "seed": [3, 5, 7]}, m={"x": "network.loss.p", "y": "network.delay.tau"})
    assert t.repeats == 3 and len(t.sweep.points) == 12 and t.axis_values("network.delay.tau") == (0.5, 1.0)


BAD = [
    ({"m": {"x": "network.delay.tau", "y": "network.loss.p", "color": 1}}, ["map.color: unknown", "x, y, repeats"]),
    ({"m": {"x": "duration", "y": "network.loss.p"}}, ["map.x = 'duration': not a [grid] axis", "'network.delay.tau'"]),
    ({"m": {"x": "network.loss.p", "y": "network.loss.p"}}, ["map.x = map.y = 'network.loss.p'"]),
    ({"m": {"x": "network.delay.tau", "y": "network.loss.p", "repeats": 0}}, ["map.repeats = 0", "integer >= 1"]),
    ({"m": {"x": "network.delay.tau", "y": "network.loss.p", "repeats": 1.5}}, ["map.repeats = 1.5", "integer >= 1"]),
    ({"m": {"x": "network.delay.tau", "y": "network.loss.p", "repeats": True}}, ["map.repeats = True"]),
    ({"grid": {**GRID, "cutoff": [0.1, 0.2]}}, ["grid.cutoff: a third axis", "exactly two"]),
    ({"grid": {**GRID, "seed": [0, 1]}}, ["map.repeats: given while [grid] sweeps seed"]),
    ({"m": {"x": "network.delay.tau", "y": "seed"}, "grid": {**GRID, "seed": [0, 1]}}, ["map.y = 'seed': not a [grid] axis"]),
    ({"m": "x"}, ["map = 'x'", "[map]"]),
    ({"plot": {"x": "network.delay.tau"}}, ["plot: not in a map file"]),
    ({"claim": {"kind": "fastest"}}, ["claim.kind = 'fastest'", "most-delay"]),
    ({"claim": {"kind": "most-delay"}}, ["claim.row: missing"]),
    ({"claim": {"kind": "insensitive", "tolerance": 0}}, ["claim.tolerance = 0"]),
    ({"grid": {"network.delay.tau": [0.5, -1.0], "network.loss.p": [0.0]}}, ["network.delay.tau = -1.0", "in [0, 60] s"]),
]


@pytest.mark.parametrize("kw, words", BAD)
def test_bad_map_files_are_one_line_config_errors(kw, words):
    with pytest.raises(ConfigError) as e:
        _spec(**kw)
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def _toml_value(v) -> str:
    return json.dumps(v) if not isinstance(v, dict) else "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"


def _map_text(grid, m, set_=None, extra="") -> str:
    lines = ['base = "thesis-f"', "[set]", *[f'"{k}" = {_toml_value(v)}' for k, v in (set_ or LOSSY).items()], "[grid]",
             *[f'"{k}" = {_toml_value(v)}' for k, v in grid.items()], "[map]", *[f"{k} = {_toml_value(v)}" for k, v in m.items()]]
    return "\n".join(lines) + "\n" + extra


@pytest.mark.parametrize("kw, words", [BAD[0], BAD[2], BAD[3], BAD[6]])
def test_the_cli_refuses_a_bad_map_in_one_line_with_exit_2_and_writes_nothing(tmp_path, capsys, kw, words):
    m = kw.get("m", {"x": "network.delay.tau", "y": "network.loss.p", "repeats": 2})
    f = tmp_path / "bad.toml"
    f.write_text(_map_text(kw.get("grid", GRID), m))
    out = tmp_path / "out"
    assert main(["map", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mjquad map: error: ") and "\n" not in err and all(w in err for w in words), err
    assert not out.exists()


# --------------------------------------------------------------------------- the margin line
def test_margin_line_is_the_exact_margin_on_a_delay_axis_and_the_lagged_margin_per_motor_lag():
    line = maps.margin_line(_spec())
    topo = S.build_topology("f")
    exact = delay_margin(topo, S.build_gains(S.preset("thesis-f"), topo)).margin
    assert line.kind == "constant" and line.delay_axis == "x" and line.values == (exact, exact)
    assert 1.45 < exact < 1.55  # thesis-f's gains: the 1.49 s the acceptance map brackets
    lags = [0.0, 0.05, 0.1]
    spec = maps.from_dict({"base": "thesis-f", "set": {"fleet.actuation": "rotors"},
                           "grid": {"fleet.motor_tau": lags, "network.delay.tau": [0.5, 1.0]},
                           "map": {"x": "fleet.motor_tau", "y": "network.delay.tau"}})
    lagged = maps.margin_line(spec)
    want = tuple(delay_margin(topo, S.build_gains(S.preset("thesis-f"), topo), s).margin for s in lags)
    assert lagged.delay_axis == "y" and lagged.kind == "per-row" and lagged.values == want and lagged.motor_tau == tuple(lags)
    assert want[0] == exact and want[0] > want[1] > want[2]  # a lag eats into the margin


def test_margin_line_per_topology_row_and_none_without_a_delay_axis():
    spec = maps.from_dict({"base": "thesis-f", "grid": {"topology": ["d", "f"], "network.delay.tau": [0.5, 1.0]},
                           "map": {"x": "network.delay.tau", "y": "topology"}})
    line = maps.margin_line(spec)
    gains = S.build_gains(S.preset("thesis-f"))
    assert line.kind == "per-row" and line.values == tuple(delay_margin(S.build_topology(t), gains).margin for t in "df")
    none = maps.margin_line(maps.from_dict({"base": "thesis-f", "set": LOSSY, "grid": {"network.loss.p": [0.0, 0.5], "cutoff": [0.1, 0.2]},
                                            "map": {"x": "network.loss.p", "y": "cutoff"}}))
    assert none.kind == "none" and none.values == ()


# --------------------------------------------------------------------------- aggregation
def _independent_cells(rows, x, y, xv, yv):
    """The cells recomputed with pandas, separately from maps.aggregate."""
    import pandas as pd

    df = pd.DataFrame(rows)
    df["ok"] = (df["status"] == "completed") & df["t_c"].notna() & np.isfinite(df["t_c"].astype(float))
    out = {k: np.full((len(yv), len(xv)), np.nan) for k in ("n", "converged", "diverged", "median_tc", "median_tilt")}
    for (a, b), g in df.groupby([x, y]):
        i, j = yv.index(b), xv.index(a)
        out["n"][i, j] = len(g)
        out["converged"][i, j] = g["ok"].mean()
        out["diverged"][i, j] = (g["status"] == "diverged").mean()
        out["median_tc"][i, j] = g.loc[g["ok"], "t_c"].median() if g["ok"].any() else np.nan
        out["median_tilt"][i, j] = g["max_tilt_deg"].median()
    return out


def test_aggregation_matches_an_independent_computation_on_synthetic_rows():
    rng = np.random.default_rng(3)
    xv, yv = (0.5, 1.0, 1.5), ("d", "f")
    rows = []
    for a in xv:
        for b in yv:
            for s in range(5):
                status = rng.choice(["completed", "completed", "diverged"])
                tc = float(rng.uniform(20, 80)) if status == "completed" and rng.random() < 0.7 else None
                rows.append({"tau": a, "top": b, "seed": s, "status": status, "t_c": tc, "max_tilt_deg": float(rng.uniform(5, 40))})
    cells = maps.aggregate(rows, "tau", "top", xv, yv)
    want = _independent_cells(rows, "tau", "top", list(xv), list(yv))
    for k, v in want.items():
        np.testing.assert_allclose(getattr(cells, k), v, rtol=0, atol=1e-12, equal_nan=True, err_msg=k)
    assert cells.n.dtype.kind == "i" and (cells.n == 5).all()


# --------------------------------------------------------------------------- a real map, through the CLI
TINY_SET = {"plant": "reference", "physics_rate": 50.0, "control_rate": 50.0, "record_rate": 10.0, "duration": 25.0,
            "cutoff": 1.0, **LOSSY}
TINY_GRID = {"network.delay.tau": [0.5, 2.5], "network.loss.p": [0.0, 0.6]}
TINY_MAP = {"x": "network.delay.tau", "y": "network.loss.p", "repeats": 1}


def test_a_tiny_map_writes_rows_json_and_png_and_a_rerun_skips_every_run(tmp_path, capsys):
    import matplotlib.image as mpimg

    f = tmp_path / "tiny.toml"
    f.write_text(_map_text(TINY_GRID, TINY_MAP, TINY_SET, '[claim]\nkind = "most-delay"\nrow = 0.0\n'))
    out = tmp_path / "m"
    assert main(["map", str(f), "--out", str(out), "--workers", "1"]) == 0
    said = capsys.readouterr().out
    assert "ran 4" in said and "4 cells (2 x 2), 4 runs" in said
    rows = pq.read_table(out / "runs.parquet").to_pylist()
    assert len(rows) == 4 and {(r["network.delay.tau"], r["network.loss.p"]) for r in rows} == {(a, b) for a in (0.5, 2.5) for b in (0.0, 0.6)}
    meta = json.loads((out / "map.json").read_text())
    want = _independent_cells(rows, "network.delay.tau", "network.loss.p", [0.5, 2.5], [0.0, 0.6])
    for k, v in want.items():
        got = np.array([[np.nan if c is None else c for c in row] for row in meta["cells"][k]], float)
        np.testing.assert_allclose(got, v, atol=1e-12, equal_nan=True, err_msg=k)
    assert meta["cells"]["converged"][0][0] == 1.0  # tau 0.5 s, no loss: settles within the 1 m cutoff in 25 s
    assert meta["cells"]["converged"][0][1] == 0.0  # tau 2.5 s, far beyond the 1.49 s margin
    topo = S.build_topology("f")
    exact = delay_margin(topo, S.build_gains(S.preset("thesis-f"), topo)).margin
    assert meta["margin"]["kind"] == "constant" and meta["margin"]["values"] == [exact, exact]
    img = mpimg.imread(out / "map.png")
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 900
    stamp = (out / "runs.parquet").stat().st_mtime_ns
    assert main(["map", str(f), "--out", str(out), "--workers", "1"]) == 0
    assert "ran 0 (none); skipped 4 finished earlier" in capsys.readouterr().out
    assert (out / "runs.parquet").stat().st_mtime_ns == stamp  # nothing ran, nothing rewritten
    report = tmp_path / "report.md"
    assert main(["map", "--report", str(out), "--out", str(report)]) == 0
    text = report.read_text()
    assert "row 0.0 tolerates the most delay" in text and "Verdict: holds" in text  # the one row tolerates 0.5 s


# --------------------------------------------------------------------------- claim verdicts
def _rows(converged, labels, delays=(0.5, 1.0, 1.5), margins=None, **extra) -> claims.Rows:
    grid = {"converged": np.asarray(converged, float), **{k: np.asarray(v, float) for k, v in extra.items()}}
    return claims.Rows(tuple(labels), tuple(delays), grid, tuple(margins or [None] * len(labels)))


def test_tolerated_delay_stops_at_the_first_failure():
    r = _rows([[1, 1, 0], [1, 0, 1], [0, 1, 1], [1, 1, 1]], "abcd")
    assert claims.tolerated(r, 0.5) == [1.0, 0.5, None, 1.5]


def test_most_delay_holds_and_does_not_hold():
    r = _rows([[1, 1, 0], [1, 1, 1], [1, 0, 0]], "cdk")
    assert claims.most_delay(r, "d", 0.5).holds
    v = claims.most_delay(r, "k", 0.5)
    assert not v.holds and "does not hold" in v.markdown() and "d (1.5 s)" in v.why
    assert claims.most_delay(_rows([[1, 1, 1], [1, 1, 1]], "cd"), "d", 0.5).holds  # a tie: d tolerates no less
    assert "lies below" in claims.most_delay(_rows(r.grid["converged"], "cdk", margins=[1.2, 2.0, 0.8]), "d", 0.5).why
    assert "above the exact margin: d (1.5 > 1.4 s)" in claims.most_delay(_rows(r.grid["converged"], "cdk", margins=[1.2, 1.4, 0.8]), "d", 0.5).why
    with pytest.raises(ConfigError, match="claim.row = 'z'"):
        claims.most_delay(r, "z", 0.5)


def test_decreasing_delay_holds_only_when_non_increasing_and_lower_at_the_end():
    down = _rows([[1, 1, 1], [1, 1, 0], [1, 1, 0], [1, 0, 0]], ["ring:4", "ring:5", "ring:6", "ring:7"])
    assert claims.decreasing_delay(down, 0.5).holds
    rise = _rows([[1, 1, 0], [1, 1, 1], [1, 0, 0]], ["ring:4", "ring:5", "ring:6"])
    v = claims.decreasing_delay(rise, 0.5)
    assert not v.holds and "ring:4 -> ring:5" in v.why
    flat = claims.decreasing_delay(_rows([[1, 1, 0], [1, 1, 0]], ["ring:4", "ring:5"]), 0.5)
    assert not flat.holds and "no lower at ring:5" in flat.why


def test_insensitive_uses_the_relative_spread_per_delay_column():
    conv = [[1, 1, 0], [1, 1, 0]]
    ok = _rows(conv, ["0", "0.05"], median_tc=[[40, 50, np.nan], [41, 52, np.nan]])
    v = claims.insensitive(ok, 0.5, ["median_tc"], 0.1)
    assert v.holds and "2 delay columns" in v.why
    bad = _rows(conv, ["0", "0.05"], median_tc=[[40, 50, np.nan], [40, 60, np.nan]])
    assert not claims.insensitive(bad, 0.5, ["median_tc"], 0.1).holds  # 20 / 50 = 40 % at 1.0 s
    assert not claims.insensitive(_rows([[0, 0, 0], [1, 1, 1]], "ab", median_tc=np.ones((2, 3))), 0.5, ["median_tc"], 0.1).holds


def test_gains_designed_at_each_delay_have_no_single_margin_per_row():
    spec = maps.from_dict({"base": "thesis-f", "set": {**LOSSY, "gains": "designed"},
                           "grid": {"network.delay.tau": [0.3, 0.5], "network.loss.p": [0.0, 0.5]},
                           "map": {"x": "network.delay.tau", "y": "network.loss.p"}})
    line = maps.margin_line(spec)
    assert line.kind == "per-row" and line.values == (None, None)  # each delay its own design: no line to draw
