"""mjquad sweep on local processes: sweep files, the Parquet table, errors before runs, resume.

Runs are tiny (thesis-f for a fraction of a second); the Dask tests are in test_sweep_dask.py.
"""

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from mjquad.core.errors import ConfigError
from mjquad.sweep import executors, grid, runner, table

ROOT = Path(__file__).resolve().parents[1]
MJQUAD = [sys.executable, "-m", "mjquad"]


def _sweep(data: dict, **kw) -> grid.Sweep:
    return grid.from_dict({"base": "thesis-f", **data}, **kw)


def _mjquad(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*MJQUAD, *map(str, args)], capture_output=True, text=True, cwd=ROOT, timeout=240, **kw)


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


SMALL = """
base = "thesis-f"
[set]
duration = 1.0
"network.delay.model" = "random"
"network.delay.bound" = 0.05
[grid]
"network.delay.tau" = [0.3, 0.6]
seed = { range = [0, 3] }
"""


# --------------------------------------------------------------------------- the sweep file
def test_grid_crosses_axes_in_order_and_draws_one_value_per_run():
    s = _sweep({"set": {"duration": 0.2}, "grid": {"network.delay.tau": [0.3, 0.6], "seed": {"range": [0, 3]}},
                "draws": {"cutoff": {"uniform": [0.05, 0.2]}}})
    assert len(s.points) == 6 and s.keys == ("network.delay.tau", "seed", "cutoff")
    got = [(dict(p.values)["network.delay.tau"], dict(p.values)["seed"]) for p in s.points]
    assert got == [(0.3, 0), (0.3, 1), (0.3, 2), (0.6, 0), (0.6, 1), (0.6, 2)]
    cut = [dict(p.values)["cutoff"] for p in s.points]
    assert len(set(cut)) == 6 and all(0.05 <= c < 0.2 for c in cut)
    for p in s.points:  # each value reaches the resolved scenario
        v = dict(p.values)
        assert (p.scenario.network.delay.tau, p.scenario.seed, p.scenario.cutoff) == (v["network.delay.tau"], v["seed"], v["cutoff"])
        assert p.scenario.duration == 0.2
    assert s.column_kinds() == {"network.delay.tau": "float", "seed": "int", "cutoff": "float"}


def test_axis_forms_and_draws_are_reproducible_and_independent_per_key():
    assert grid.axis_values("seed", {"range": [2, 10, 3]}) == [2, 5, 8]
    assert grid.axis_values("x", {"linspace": [0.0, 1.0, 5]}) == [0.0, 0.25, 0.5, 0.75, 1.0]
    a = grid.axis_values("cutoff", {"uniform": [0.0, 1.0], "count": 4}, draw_seed=7)
    assert a == grid.axis_values("cutoff", {"uniform": [0.0, 1.0], "count": 4}, draw_seed=7)
    assert a != grid.axis_values("cutoff", {"uniform": [0.0, 1.0], "count": 4}, draw_seed=8)
    # another key's draws do not move this key's (one child stream per key)
    one = _sweep({"grid": {"seed": [0, 1]}, "draws": {"cutoff": {"uniform": [0.05, 0.2]}}})
    two = _sweep({"grid": {"seed": [0, 1]}, "draws": {"cutoff": {"uniform": [0.05, 0.2]}, "gravity": {"uniform": [9.7, 9.9]}}})
    assert [dict(p.values)["cutoff"] for p in one.points] == [dict(p.values)["cutoff"] for p in two.points]


def test_scenario_hash_is_of_the_resolved_scenario():
    a = _sweep({"grid": {"network.delay.tau": [0.5, 0.7]}})
    b = _sweep({"grid": {"network.delay.tau": [0.7]}})
    assert a.points[1].hash == b.points[0].hash  # same resolved scenario, same hash, wherever it sits in a grid
    assert a.points[0].hash != a.points[1].hash and len(a.points[0].hash) == 64
    assert a.points[0].hash == grid.scenario_hash(grid.S.preset("thesis-f"))  # tau = 0.5 is the preset itself


@pytest.mark.parametrize("data, words", [
    ({"grid": {"network.delay.tauu": [0.5]}}, ["network.delay.tauu: unknown key", "tau"]),
    ({"grid": {}}, ["grid: empty"]),
    ({}, ["grid: empty"]),
    ({"grid": {"network.delay.tau": []}}, ["grid.network.delay.tau = []: empty"]),
    ({"grid": {"seed": {"range": [3, 3]}}}, ["no values"]),
    ({"grid": {"network.delay.tau": [0.5, -1.0]}}, ["grid point 1", "network.delay.tau = -1.0", "in [0, 60] s"]),
    ({"grid": {"duration": [1, 2]}, "set": {"duration": 3}}, ["both swept and set"]),
    ({"grid": {"network.delay.tau": [0.5, 0.5]}}, ["grid points 0 and 1", "same scenario"]),
    ({"grid": {"seed": {"uniform": [0, 1]}}}, ["count: missing"]),
    ({"grid": {"seed": [0]}, "draws": {"cutoff": [0.1]}}, ["draws.cutoff", "uniform"]),
    ({"grid": {"seed": [0]}, "bogus": 1}, ["bogus: unknown sweep key"]),
    ({"grid": {"seed": [0]}, "plot": {"x": "duration"}}, ["plot.x = 'duration': not a swept key"]),
])
def test_bad_sweeps_are_one_line_config_errors(data, words):
    with pytest.raises(ConfigError) as e:
        _sweep(data)
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_a_base_scenario_file_is_read_relative_to_the_sweep_file(tmp_path):
    (tmp_path / "sc").mkdir()
    _write(tmp_path / "sc" / "mine.toml", 'base = "thesis-f"\nduration = 0.25\n')
    f = _write(tmp_path / "s.toml", 'base = "sc/mine.toml"\n[grid]\nseed = [0, 1]\n')
    s = grid.load(f)
    assert [p.scenario.duration for p in s.points] == [0.25, 0.25] and s.base_label == "sc/mine.toml"
    with pytest.raises(ConfigError, match="not a preset"):
        grid.from_dict({"base": "thesis-x", "grid": {"seed": [0]}})


# --------------------------------------------------------------------------- running
def test_local_sweep_rows_match_single_runs_and_read_in_pandas_and_polars(tmp_path):
    import pandas as pd
    import polars as pl

    from mjquad.sim import loop

    s = grid.from_dict(__import__("tomllib").loads(SMALL))
    out = runner.run(s, tmp_path / "sw", workers=2)
    assert (out.ran, out.skipped, out.statuses) == (6, 0, {"completed": 6})
    df = pd.read_parquet(out.table)
    pf = pl.read_parquet(out.table)
    assert list(df.columns) == ["index", "network.delay.tau", "seed", *[c for c in table.RESULT_COLUMNS if c != "seed"]]
    assert pf.columns == list(df.columns) and pf.height == 6
    assert df["index"].tolist() == list(range(6)) and df["scenario_hash"].is_unique
    # the row of point 4 is the run of its scenario, float for float
    p = s.points[4]
    ref = loop.run(p.scenario).summary()
    row = df.iloc[4]
    for k in ("l2_norm", "final_error", "max_tilt_deg", "min_separation", "sim_time"):
        assert row[k] == ref[k], k
    assert row["seed"] == 1 and row["network.delay.tau"] == 0.6 and row["scenario_hash"] == p.hash
    assert math.isnan(row["t_c"]) and ref["t_c"] is None  # 1 s: never settled
    # random delays: the seed matters (else the seed axis would be a test that cannot fail)
    assert df["final_error"].iloc[3] != df["final_error"].iloc[4]


def test_a_workers_batch_gives_each_run_its_own_row_as_alone(tmp_path):
    # a batch of four runs on one worker: each row that run's alone, timed alone (erratum 1's current
    # derivatives and packets too)
    s = _sweep({"set": {"duration": 0.5, "network.delay.model": "random", "network.delay.bound": 0.1,
                        "network.semantics": "packet", "fleet.derivative_source": "current"},
                "grid": {"network.delay.tau": [0.3, 0.5], "seed": [0, 1]}})
    tasks = [executors.RunTask(p.index, p.hash, p.scenario) for p in s.points]
    a = [executors._run_one(t) for t in tasks]
    b = pq.read_table(runner.run(s, tmp_path / "b", workers=1).table).to_pylist()
    assert len({r["wall_time"] for r in b}) == 4  # each run timed alone, not a share of its batch's
    assert len({r["final_error"] for r in a}) == 4  # the runs differ: the comparison can fail
    for ra, rb in zip(a, b):
        assert {k: ra[k] for k in table.DETERMINISTIC} == {k: rb[k] for k in table.DETERMINISTIC}


def test_a_raising_run_is_a_row_and_the_sweep_goes_on(tmp_path):
    # tau = 3 s with designed gains: the LMI is infeasible, the run raises DesignError
    s = _sweep({"set": {"duration": 0.2, "gains": "designed"}, "grid": {"network.delay.tau": [0.5, 3.0]}})
    a = pq.read_table(runner.run(s, tmp_path / "a", workers=2).table).to_pylist()
    assert [r["status"] for r in a] == ["completed", "error"]
    assert a[1]["error"].startswith("DesignError: Theorem 1 LMI") and "\n" not in a[1]["error"]
    assert a[1]["t_c"] is None and a[1]["scenario_hash"] == s.points[1].hash
    assert a[0]["final_error"] > 0 and a[0]["error"] is None


def test_resume_skips_finished_hashes_and_a_crash_leftover_part_is_not_a_duplicate(tmp_path):
    s = _sweep({"set": {"duration": 0.2}, "grid": {"seed": {"range": [0, 4]}}})
    first = _sweep({"set": {"duration": 0.2}, "grid": {"seed": {"range": [0, 2]}}})
    runner.run(first, tmp_path / "sw", workers=1)
    before = {r["scenario_hash"]: r for r in pq.read_table(tmp_path / "sw" / table.TABLE).to_pylist()}
    # a crash between the compaction and the removal of its parts: a part repeating a row
    t = table.SweepTable(tmp_path / "sw", s.column_kinds())
    t.append([next(iter(before.values()))])
    out = runner.run(s, tmp_path / "sw", workers=1)
    assert (out.ran, out.skipped) == (2, 2)
    rows = pq.read_table(out.table).to_pylist()
    assert [r["seed"] for r in rows] == [0, 1, 2, 3] and len({r["scenario_hash"] for r in rows}) == 4
    for r in rows[:2]:
        assert r == before[r["scenario_hash"]]  # wall_time too: not rerun
    assert not list((tmp_path / "sw" / table.PARTS).iterdir())
    with pytest.raises(ConfigError, match="holds a sweep of keys"):  # other swept keys: refused, nothing touched
        runner.run(_sweep({"grid": {"cutoff": [0.1, 0.2]}}), tmp_path / "sw")


def test_list_and_string_keys_get_json_and_string_columns(tmp_path):
    s = _sweep({"set": {"duration": 0.1}, "grid": {
        "initial.positions": [[[0, 0, 0], [10, 0, 10], [0, 10, 10], [0, -10, 10]],
                              [[0, 0, 0], [5, 0, 10], [0, 5, 10], [0, -5, 10]]],
        "fleet.torque_map": ["exact", "thesis"]}})
    assert s.column_kinds() == {"initial.positions": "json", "fleet.torque_map": "str"}
    rows = pq.read_table(runner.run(s, tmp_path / "o", workers=1).table).to_pylist()
    assert [json.loads(r["initial.positions"])[1] for r in rows] == [[10, 0, 10], [10, 0, 10], [5, 0, 10], [5, 0, 10]]
    assert [r["fleet.torque_map"] for r in rows] == ["exact", "thesis", "exact", "thesis"]
    assert rows[0]["min_separation"] != rows[2]["min_separation"]  # the positions reached the runs


def test_out_refuses_a_directory_of_other_files(tmp_path):
    (tmp_path / "mine.txt").write_text("keep")
    with pytest.raises(ConfigError, match="does not hold an mjquad sweep"):
        runner.run(_sweep({"grid": {"seed": [0]}}), tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["mine.txt"]


def test_batches_group_cheap_runs_and_keep_long_runs_alone():
    cheap = _sweep({"set": {"duration": 0.1}, "grid": {"seed": {"range": [0, 100]}}})
    tasks = [executors.RunTask(p.index, p.hash, p.scenario) for p in cheap.points]
    b = executors.batches(tasks, 2)
    assert [t.index for bb in b for t in bb] == list(range(100)) and 1 < len(b[0]) <= executors.MAX_BATCH
    long = [executors.RunTask(p.index, p.hash, p.scenario) for p in _sweep({"grid": {"seed": [0, 1, 2]}}).points]  # 120 s
    assert [len(bb) for bb in executors.batches(long, 2)] == [1, 1, 1]


# --------------------------------------------------------------------------- the command
def test_cli_bad_sweeps_exit_2_with_one_line_before_any_run(tmp_path):
    cases = {
        "unknown key": '[grid]\n"network.delay.tauu" = [0.5]\n',
        "empty grid": "[grid]\n",
        "rejected value": '[grid]\n"network.delay.tau" = [0.5, -2.0]\n',
    }
    for name, body in cases.items():
        f = _write(tmp_path / "s.toml", 'base = "thesis-f"\n' + body)
        r = _mjquad("sweep", f, "--out", tmp_path / name.replace(" ", "_"))
        assert r.returncode == 2, (name, r.stderr)
        err = [ln for ln in r.stderr.splitlines() if "GLFW" not in ln and "warnings.warn" not in ln]
        assert len(err) == 1 and err[0].startswith("mjquad sweep: error: "), (name, r.stderr)
        assert "Traceback" not in r.stderr and not (tmp_path / name.replace(" ", "_")).exists()


def test_cli_closed_scheduler_port_is_exit_2_at_once(tmp_path):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    f = _write(tmp_path / "s.toml", SMALL)
    t0 = time.monotonic()
    r = _mjquad("sweep", f, "--out", tmp_path / "out", "--scheduler", f"tcp://127.0.0.1:{port}")
    took = time.monotonic() - t0
    assert r.returncode == 2 and "no Dask scheduler answered within" in r.stderr and "Traceback" not in r.stderr
    assert took < 20.0, took  # refused at once; the rest is the interpreter's start on a loaded machine
    assert not (tmp_path / "out").exists()


def test_a_scheduler_that_accepts_but_never_answers_is_refused_within_10_s():
    import socket

    import distributed  # noqa: F401 - imported first: the 5 s run from the connection attempt

    with socket.socket() as srv:  # the kernel completes the TCP handshake; nobody ever speaks Dask
        srv.bind(("127.0.0.1", 0))
        srv.listen(8)
        t0 = time.monotonic()
        with pytest.raises(ConfigError, match="no Dask scheduler answered within 5 s") as e:
            executors.connect(f"tcp://127.0.0.1:{srv.getsockname()[1]}")
        took = time.monotonic() - t0
    assert "\n" not in str(e.value) and 4.5 < took < 7.0, took  # 5 s: Dask's client alone hangs here


@pytest.mark.slow  # 12 runs of 30 s, twice started: about 30 s on 2 cores
def test_cli_interrupted_sweep_resumes_without_rerunning_a_finished_run(tmp_path):
    # 30 s runs (about a second each in compiled chunks): the second batch is still running when
    # the signal arrives (3 s runs all finished before it)
    f = _write(tmp_path / "s.toml", 'base = "thesis-f"\n[set]\nduration = 30.0\n[grid]\nseed = { range = [0, 12] }\n')
    out = tmp_path / "out"

    def parts():
        return list((out / table.PARTS).glob("part-*.parquet")) if (out / table.PARTS).exists() else []

    proc = subprocess.Popen([*MJQUAD, "sweep", str(f), "--out", str(out), "--workers", "1"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not parts():
            assert proc.poll() is None and time.monotonic() < deadline, "no batch finished"
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    first = pq.read_table(out / table.TABLE).to_pylist()
    assert 1 <= len(first) < 12, len(first)  # interrupted mid-sweep, the finished runs compacted
    r = _mjquad("sweep", f, "--out", out, "--workers", "2")
    assert r.returncode == 0, r.stderr
    assert f"skipped {len(first)} finished earlier" in r.stdout
    rows = pq.read_table(out / table.TABLE).to_pylist()
    assert [x["seed"] for x in rows] == list(range(12)) and len({x["scenario_hash"] for x in rows}) == 12
    again = {x["scenario_hash"]: x for x in rows}
    assert all(again[x["scenario_hash"]] == x for x in first)  # wall_time included: not rerun


@pytest.mark.slow  # 12 runs of 30 s, twice started
def test_a_sweep_whose_parent_is_sigkilled_resumes_with_every_row_exactly_once(tmp_path):
    """SIGKILL (no handler runs: what the OOM killer or a pre-emption does) once a batch is on disk;
    the same command then finishes the sweep: 12 rows, each once, the finished ones not rerun."""
    f = _write(tmp_path / "s.toml", 'base = "thesis-f"\n[set]\nduration = 30.0\n[grid]\nseed = { range = [0, 12] }\n')
    out = tmp_path / "out"

    def parts():
        return sorted((out / table.PARTS).glob("part-*.parquet")) if (out / table.PARTS).exists() else []

    proc = subprocess.Popen([*MJQUAD, "sweep", str(f), "--out", str(out), "--workers", "1"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not parts():
            assert proc.poll() is None and time.monotonic() < deadline, "no batch finished"
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        proc.kill()
    done = [row for p in parts() for row in pq.read_table(p).to_pylist()]
    assert 1 <= len(done) < 12, len(done)  # killed mid-sweep
    r = _mjquad("sweep", f, "--out", out, "--workers", "2")
    assert r.returncode == 0, r.stderr
    rows = pq.read_table(out / table.TABLE).to_pylist()
    assert sorted(x["seed"] for x in rows) == list(range(12)) and len({x["scenario_hash"] for x in rows}) == 12
    again = {x["scenario_hash"]: x for x in rows}
    assert all(again[x["scenario_hash"]] == x for x in done)  # wall_time included: not rerun
    assert f"skipped {len(done)} finished earlier" in r.stdout


@pytest.mark.slow  # two 240 s realistic runs (~9 s each, compiled), one killed at ~70 % and resumed
def test_a_long_run_killed_inside_a_sweep_resumes_from_its_checkpoint(tmp_path):
    """--checkpoint 1: a run expected to take over a second streams into DIR/.checkpoints and
    checkpoints every second. SIGKILL to the sweep and its workers (a pre-emption); the same command
    then resumes the killed run from its checkpoint: its row equals an uninterrupted sweep's (but
    the wall time, which is shorter: it did not start over), and nothing is left in .checkpoints."""
    from mjquad.core.result import CHECKPOINT, PARTIAL, STREAM_DIR

    text = 'base = "thesis-f-realistic"\n[set]\nduration = 240.0\n[grid]\nseed = [0, 1]\n'
    f = _write(tmp_path / "s.toml", text)
    ref = _mjquad("sweep", f, "--out", tmp_path / "ref", "--workers", "1", "--checkpoint", "0")
    assert ref.returncode == 0, ref.stderr
    out = tmp_path / "out"
    proc = subprocess.Popen([*MJQUAD, "sweep", str(f), "--out", str(out), "--workers", "1", "--checkpoint", "1"],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while True:
            assert proc.poll() is None and time.monotonic() < deadline, "the run ended before the kill"
            folders = list((out / ".checkpoints").glob(".*.tmp"))
            ready = [d for d in folders if (d / CHECKPOINT).is_file() and (d / PARTIAL).is_file()]
            if ready and np.load(ready[0] / STREAM_DIR / "times.npy", mmap_mode="r").shape[0] > 16800:
                break
            time.sleep(0.1)
        os.killpg(proc.pid, signal.SIGKILL)  # the parent and its workers at once
        proc.wait(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    r = _mjquad("sweep", f, "--out", out, "--workers", "1", "--checkpoint", "1")
    assert r.returncode == 0, r.stderr
    rows = sorted(pq.read_table(out / table.TABLE).to_pylist(), key=lambda x: x["seed"])
    want = sorted(pq.read_table(tmp_path / "ref" / table.TABLE).to_pylist(), key=lambda x: x["seed"])
    assert [{k: v for k, v in x.items() if k != "wall_time"} for x in rows] == \
        [{k: v for k, v in x.items() if k != "wall_time"} for x in want]
    assert rows[0]["wall_time"] < 0.75 * want[0]["wall_time"], (rows[0]["wall_time"], want[0]["wall_time"])
    assert list((out / ".checkpoints").iterdir()) == []


def test_cli_sweep_plot_and_keep_trajectories(tmp_path):
    f = _write(tmp_path / "s.toml", 'base = "thesis-f"\n[set]\nduration = 0.2\n[grid]\n"network.delay.tau" = [0.4, 0.9]\n'
               '[plot]\nx = "network.delay.tau"\n')
    r = _mjquad("sweep", f, "--out", tmp_path / "o", "--plot", "--keep-trajectories", "--workers", "2")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "o" / "sweep.png").stat().st_size > 10_000
    rows = pq.read_table(tmp_path / "o" / table.TABLE).to_pylist()
    for row in rows:
        d = tmp_path / "o" / runner.KEEP / row["scenario_hash"][:16]
        summary = json.loads((d / "summary.json").read_text())
        assert summary["final_error"] == row["final_error"] and (d / "scenario.toml").exists()
    assert "runs/s" in r.stderr  # the progress line shows the rate


def test_exact_margin_of_the_plot_is_the_design_layer_s():
    from mjquad.design import margin
    from mjquad.network import topology
    from mjquad.control.gains import PRESETS
    from mjquad.sweep import plot

    s = _sweep({"grid": {"network.delay.tau": [0.5, 1.0]}})
    m = plot.exact_margin(s)
    assert m == margin.delay_margin(topology.resolve("f"), PRESETS["thesis-f-0.5"]).margin and 0.5 < m < 5
    assert plot.exact_margin(_sweep({"grid": {"gains": ["thesis-f-0.5", "designed"]}})) is None


def test_thesis_sweep_files_are_the_runs_of_mjquad_reproduce():
    import dataclasses

    from mjquad.thesis import experiments, reproduce

    s542 = grid.load(ROOT / "scripts" / "sweep-5.4.2.toml")
    assert [dict(p.values)["network.delay.tau"] for p in s542.points][-1] == 1.5
    for p in s542.points:  # reproduce's 5.4.2 runs (thesis gains), but for the run's name
        tau = p.scenario.network.delay.tau
        assert dataclasses.replace(p.scenario, name="x") == dataclasses.replace(reproduce._case_e("thesis-e-0.5", tau, 200.0), name="x")
    s621 = grid.load(ROOT / "scripts" / "sweep-6.2.1.toml")
    base = experiments._base("thesis-tv-sine", "mujoco", 100.0, None)
    assert [p.scenario for p in s621.points] == [experiments._tv(base, tau=dict(p.values)["network.delay.tau"]) for p in s621.points]
    mc = grid.load(ROOT / "scripts" / "sweep-montecarlo-f.toml")
    taus = [p.scenario.network.delay.tau for p in mc.points]
    assert len(mc.points) == 256 and {p.scenario.seed for p in mc.points} == set(range(256))
    assert 0.3 <= min(taus) < 0.35 and 0.65 < max(taus) < 0.7 and {p.scenario.duration for p in mc.points} == {120.0}
    from mjquad.bench import sweep as bench_sweep  # the bench times these very runs

    assert [p.hash for p in grid.from_dict(bench_sweep.MONTE_CARLO).points] == [p.hash for p in mc.points]


@pytest.mark.slow
def test_the_monte_carlo_bench_takes_its_baseline_before_and_after_the_sweep():
    """Its ratio is against the mean of bare mj_step sampled on both sides (a busy moment on one
    side shows as the two sides' ratios apart), and it counts the runs' statuses."""
    from mjquad.bench import sweep as bench_sweep

    out = bench_sweep.montecarlo(workers=1, runs=2, duration=0.5)
    assert out["statuses"] == {"completed": 2}
    before, after = out["bare_mj_step_wall_per_sim_s_before_after"]
    assert before > 0 and after > 0
    sim_s = 2 * 0.5
    ratio = out["wall_s"] * 1 / sim_s / (0.5 * (before + after))
    assert out["wall_per_sim_s_over_bare_wall"] == pytest.approx(ratio, rel=1e-12)
    lo, hi = sorted(out["wall_over_bare_wall_before_after"])
    assert lo <= out["wall_per_sim_s_over_bare_wall"] <= hi
