"""Streamed results (``--stream``): chunks on disk as the run goes, memory-mapped loading, the
same summary bit for bit as an in-memory run, an interrupted run keeps its chunks, and plots and
stills from a streamed result."""

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mjquad.core import metrics
from mjquad.core import result as result_mod
from mjquad.core.errors import ConfigError
from mjquad.core.result import Result
from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim
from mjquad.sim import recorder

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """thesis-f for 20 s: in memory, and streamed in chunks of a few rows (many chunks), saved."""
    sc = dataclasses.replace(scenario.preset("thesis-f"), duration=20.0)
    ordinary = sim.run(sc)
    old = recorder.CHUNK_BYTES
    recorder.CHUNK_BYTES = 37 * recorder.estimate_bytes(1, 4, 8)  # a chunk of ~37 rows: uneven against 2001
    try:
        out = tmp_path_factory.mktemp("stream") / "f"
        streamed = sim.run(sc, stream=out)
    finally:
        recorder.CHUNK_BYTES = old
    streamed.save(out)
    return ordinary, streamed, out


def test_streamed_summary_and_arrays_equal_the_in_memory_run(pair):
    ordinary, streamed, out = pair
    assert streamed.mapped and not ordinary.mapped
    for a, b in ((ordinary, streamed), (ordinary, Result.load(out))):
        sa, sb = a.summary(), b.summary()
        for k in ("wall_time",):
            sa.pop(k), sb.pop(k)
        assert sa == sb  # every metric bit for bit (floats compared exactly)
        for name in ("times", "states", "inputs", "actuators"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        for name in ("delays", "lost"):
            np.testing.assert_array_equal(a.extra[name], b.extra[name])
        assert a.channels.keys() == b.channels.keys()
        for name in a.channels:
            np.testing.assert_array_equal(a.channels[name], b.channels[name])


def test_streamed_result_is_a_folder_of_npy_loaded_memory_mapped(pair):
    _, _, out = pair
    names = {p.name for p in (out / "trajectory").iterdir()}
    assert {"times.npy", "states.npy", "inputs.npy", "actuators.npy", "extra_delays.npy", "extra_lost.npy"} <= names
    assert not (out / "trajectory.npz").exists()
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # the temporary sibling was renamed
    r = Result.load(out)
    assert isinstance(r.states, np.memmap) and isinstance(r.times, np.memmap) and r.mapped
    assert r.states.shape == (2001, 4, 12) and not r.states.flags.writeable
    assert r.summary()["status"] == json.loads((out / "summary.json").read_text())["status"] == "completed"


def test_block_summary_equals_metrics_summarize_for_any_block_size(pair):
    ordinary, _, _ = pair
    want = metrics.summarize(ordinary.times, ordinary.states, ordinary.actuators, ordinary.cutoff)
    for block in (1, 384 * 7, 10**9):
        assert result_mod.summarize_blocks(ordinary.times, ordinary.states, ordinary.actuators, ordinary.cutoff,
                                           block_bytes=block) == want
    np.testing.assert_array_equal(Result.load(pair[2]).consensus_error, ordinary.consensus_error)


def test_block_summary_of_a_diverged_run_equals_metrics_summarize():
    sc = dataclasses.replace(scenario.preset("thesis-f"), duration=60.0, network=dataclasses.replace(
        scenario.preset("thesis-f").network, delay=dataclasses.replace(scenario.preset("thesis-f").network.delay, tau=3.0)))
    r = sim.run(sc)
    assert r.status == "diverged"
    want = metrics.summarize(r.times, r.states, r.actuators, r.cutoff)
    got = result_mod.summarize_blocks(r.times, r.states, r.actuators, r.cutoff, block_bytes=384 * 11)
    assert json.dumps(result_mod._clean(got)) == json.dumps(result_mod._clean(want))


def test_block_summary_with_nan_samples_equals_metrics_summarize():
    """Non-finite samples (a run ending in NaN), many agents (small min_separation chunks), blocks
    of a few rows: still the same numbers."""
    rng = np.random.default_rng(1)
    times = np.arange(300) * 0.01
    states = rng.normal(size=(300, 200, 12))
    states[250:] = np.nan
    states[100, 3, :] = np.inf
    controls = rng.normal(size=(300, 200, 4))
    controls[290:] = np.nan
    with np.errstate(invalid="ignore"):
        want = metrics.summarize(times, states, controls, 0.5)
    for block in (1, 200 * 96 * 5, 10**9):
        got = result_mod.summarize_blocks(times, states, controls, 0.5, block_bytes=block)
        assert json.dumps(result_mod._clean(got)) == json.dumps(result_mod._clean(want))


def test_decimation_keeps_ends_and_bounds_points():
    assert np.array_equal(result_mod.decimation(10, 20), np.arange(10))
    idx = result_mod.decimation(3_600_001, 20_000)
    assert idx[0] == 0 and idx[-1] == 3_600_000 and len(idx) <= 20_001 and np.all(np.diff(idx) > 0)


def test_interrupted_streamed_run_keeps_its_chunks_and_a_valid_summary(tmp_path, monkeypatch):
    """Ctrl-C part way (simulated as the inputs of the ticks after 3500 of a 60 s run are drawn):
    status interrupted at 3.5 s, every sample up to it on disk, summary.json valid; the CLI would
    exit 130."""
    from mjquad.sim import kernel

    sc = dataclasses.replace(scenario.preset("thesis-f"), duration=60.0)
    fill = kernel.FusedTick._fill

    def interrupting(self, ka, kb):
        if ka == 3501:
            raise KeyboardInterrupt
        return fill(self, ka, kb)

    monkeypatch.setattr(kernel.FusedTick, "_fill", interrupting)
    monkeypatch.setattr(recorder, "CHUNK_BYTES", 100 * recorder.estimate_bytes(1, 4, 8))
    out = tmp_path / "cut"
    r = sim.run(sc, stream=out)
    r.save(out)
    assert r.status == "interrupted" and r.status_time == pytest.approx(3.5)
    back = Result.load(out)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["schema"] == "mjquad.result/1"
    rows = 3500 // sc.controls_per_record + 1  # ticks 0, 10, ..., 3500 were recorded
    assert back.states.shape[0] == rows and back.times[-1] == pytest.approx(3.5)
    assert np.isfinite(back.states).all() and np.any(back.states[-1] != 0)


def test_ctrl_c_on_a_streamed_cli_run_exits_130_with_its_samples(tmp_path):
    """A real SIGINT to ``mjquad run --stream``: exit 130, status interrupted in summary.json, every
    sample up to the interrupt in trajectory/, nothing left beside the result."""
    import signal
    import time

    out = tmp_path / "c"
    proc = subprocess.Popen([sys.executable, "-m", "mjquad", "run", "thesis-f", "--stream", "--duration", "600",
                             "--out", str(out), "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(tmp_path.glob(".c.*.tmp/trajectory/times.npy")):
        time.sleep(0.2)
    time.sleep(1.0)  # some ticks into the run
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["status_time"] > 0
    r = Result.load(out)
    k = int(round(s["status_time"] * 1000))  # the control tick it stopped at
    assert r.mapped and r.states.shape[0] in (-(-k // 10), k // 10 + 1)  # record ticks 0, 10, ... up to it
    assert r.times[-1] <= s["status_time"] and r.times[-1] > s["status_time"] - 0.011
    assert np.isfinite(r.states).all()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c"]


def test_cli_stream_flag_and_a_failed_streamed_run_leaves_nothing(tmp_path):
    out = tmp_path / "s"
    p = subprocess.run([sys.executable, "-m", "mjquad", "run", "thesis-f", "--stream", "--duration", "2", "--out", str(out),
                        "-q"], capture_output=True, text=True, env=ENV, timeout=600)
    assert p.returncode == 0, p.stderr
    assert (out / "trajectory" / "states.npy").is_file() and (out / "scenario.toml").is_file()
    assert "trajectory/" in p.stdout
    assert Result.load(out).states.shape[0] == 201


def test_a_run_that_raises_removes_what_it_streamed(tmp_path, monkeypatch):
    from mjquad.sim import kernel

    def broken(self, ka, kb):  # the first chunk's inputs
        raise RuntimeError("boom")

    monkeypatch.setattr(kernel.FusedTick, "_fill", broken)
    with pytest.raises(RuntimeError):
        sim.run(dataclasses.replace(scenario.preset("thesis-f"), duration=1.0), stream=tmp_path / "x")
    assert list(tmp_path.iterdir()) == []


def test_bad_stream_value_is_a_config_error():
    with pytest.raises(ConfigError, match="stream = 3"):
        sim.run(scenario.preset("thesis-f"), stream=3)


def test_auto_stream_past_the_threshold_says_so(tmp_path, monkeypatch, capsys):
    from mjquad.cli import app

    monkeypatch.setattr(recorder, "AUTO_STREAM_BYTES", 1000)
    assert app.main(["run", "thesis-f", "--duration", "1", "--out", str(tmp_path / "a"), "-q"]) == 0
    err = capsys.readouterr().err
    assert "streaming it to disk" in err and "GiB" in err
    assert (tmp_path / "a" / "trajectory" / "times.npy").is_file()


def test_plot_and_still_from_a_streamed_result(pair, tmp_path):
    from mjquad.viz import plots, render

    _, _, out = pair
    r = Result.load(out)
    paths = plots.plot_all(r, tmp_path / "plots")
    assert len(paths) >= 4 and all(p.stat().st_size > 10_000 for p in paths)
    still = render.render_still(r, 10.0, tmp_path / "f.png", width=160, height=96)
    assert still.stat().st_size > 1000


def test_plot_decimates_a_long_result(tmp_path, monkeypatch):
    """A plot draws at most MAX_POINTS samples per line (made small here), ends included."""
    from mjquad.viz import plots

    sc = dataclasses.replace(scenario.preset("thesis-f"), duration=5.0)
    r = sim.run(sc, stream=tmp_path / "d")
    r.save(tmp_path / "d")
    monkeypatch.setattr(plots, "MAX_POINTS", 50)
    times, states = plots._finite(Result.load(tmp_path / "d"))
    assert len(times) <= 51 and times[0] == 0.0 and times[-1] == pytest.approx(5.0) and states.shape[1:] == (4, 12)
    assert plots.consensus_error(Result.load(tmp_path / "d"), tmp_path / "e.png").is_file()


def test_a_loaded_streamed_result_saves_elsewhere_as_a_copy(pair, tmp_path):
    _, _, out = pair
    r = Result.load(out)
    again = r.save(tmp_path / "copy")
    back = Result.load(again)
    assert back.mapped and (out / "trajectory" / "states.npy").is_file()  # the original is left where it was
    np.testing.assert_array_equal(back.states, r.states)
    assert back.summary() == r.summary()


def test_stream_true_uses_a_temporary_folder_removed_with_the_result(tmp_path):
    import gc

    r = sim.run(dataclasses.replace(scenario.preset("thesis-f"), duration=1.0), stream=True)
    d = r.storage
    assert r.mapped and (d / "trajectory" / "states.npy").is_file()
    r.save(tmp_path / "kept")  # copied: the folder is not a sibling of the output
    del r
    gc.collect()
    assert not d.exists() and Result.load(tmp_path / "kept").states.shape[0] == 101
