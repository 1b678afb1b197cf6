"""Inputs at the edge: each either runs within bounded memory or exits 2 with one line naming the
cost and the knob, within seconds, with no traceback and nothing left behind; and the pre-flight
estimate (mjquad/sim/preflight.py) that decides it."""

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjquad.cli import app as cli
from mjquad.core.errors import ConfigError
from mjquad.network.delays import ConstantDelay, SinusoidalDelay
from mjquad.network.layer import Network
from mjquad.scenario import config as S
from mjquad.sim import preflight

START_UP = 5  # s of interpreter and import start-up allowed on top of the 10 s answer


def mjquad(*args, cwd, env=None, timeout=10 + START_UP):
    """``mjquad ARGS`` as a user runs it; a hang fails through the subprocess timeout."""
    full_env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), **(env or {})}
    return subprocess.run([sys.executable, "-m", "mjquad", *args], capture_output=True, text=True, cwd=cwd,
                          env=full_env, timeout=timeout)


def refused(p, out, *needles):
    """Exit 2, one stderr line holding every needle, no traceback, no result directory left."""
    assert p.returncode == 2, p.stdout[-2000:] + p.stderr[-2000:]
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert "Traceback" not in p.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    if out is not None:
        assert not out.exists()
        assert not list(out.parent.glob(f".{out.name}.*"))  # no temporary (streamed) sibling either
    return lines[0]


# --------------------------------------------------------------------------- the commands of the issue
def test_duration_1e7_is_refused_with_the_cost_and_the_knob(tmp_path):
    out = tmp_path / "out"
    p = mjquad("run", "thesis-f", "--duration", "1e7", "--out", str(out), cwd=tmp_path)
    # The CLI would stream a recording this large on its own; the disk cannot hold it either.
    line = refused(p, out, "duration 1e7 s at record_rate 100 Hz", "GiB of samples", "lower record_rate")


def test_duration_1e7_through_the_python_api_says_stream():
    from mjquad.sim import loop

    sc = dataclasses.replace(S.preset("thesis-f"), duration=1e7)
    with pytest.raises(ConfigError, match=r"duration 1e7 s at record_rate 100 Hz needs .* GiB of samples.*"
                                          r"stream with --stream"):
        loop.run(sc)


def test_duration_1e300_is_one_line(tmp_path):
    out = tmp_path / "out"
    p = mjquad("run", "thesis-f", "--duration", "1e300", "--out", str(out), cwd=tmp_path)
    refused(p, out, "duration = 1e+300", "(0, 1e+09] s")


def test_physics_rate_1e12_is_refused_at_once(tmp_path):
    out = tmp_path / "out"
    p = mjquad("run", "thesis-f", "--physics-rate", "1e12", "--out", str(out), cwd=tmp_path)
    refused(p, out, "physics_rate = 1000000000000.0", "expected a number in [1, 100000] Hz")


def test_control_rate_has_the_same_bound(tmp_path):
    out = tmp_path / "out"
    p = mjquad("run", "thesis-f", "--control-rate", "1e6", "--out", str(out), cwd=tmp_path)
    refused(p, out, "control_rate = 1000000.0", "[1, 100000] Hz")


def test_a_delay_longer_than_the_run_runs_with_a_history_sized_by_the_run(tmp_path):
    """The delay (60 s, the key's upper bound) is longer than the run: nothing is delivered, which
    is said on stderr; the history holds the run's 2 s, not 60 s. 1e6 s is refused by its range."""
    out = tmp_path / "out"
    p = mjquad("run", "thesis-f", "--delay", "1e6", "--duration", "2", "-q", "--out", str(out), cwd=tmp_path)
    refused(p, out, "network.delay.tau = 1000000.0", "expected a number in [0, 60] s")
    p = mjquad("run", "thesis-f", "--delay", "60", "--duration", "2", "-q", "--out", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    assert "longer than the run" in p.stderr
    assert (out / "summary.json").is_file()


@pytest.mark.slow
def test_the_longest_delay_on_the_preset_duration_is_bounded(tmp_path):
    """The whole 120 s (about 30 s of wall time) under the longest delay the key takes (60 s, half
    the run), history sized by the delay, memory bounded."""
    import resource

    out = tmp_path / "out"
    p = mjquad("run", "thesis-f", "--delay", "60", "-q", "--out", str(out), cwd=tmp_path, timeout=300)
    assert resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss < 2 * 2**20  # KiB: under 2 GiB (358 GiB before)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr


def test_ring_20000_on_mujoco_is_refused_up_front(tmp_path):
    out = tmp_path / "out"
    p = mjquad("run", "thesis-ring6", "--topology", "ring:20000", "--duration", "0.01", "--out", str(out),
               cwd=tmp_path)
    refused(p, out, "ring:20000 on the mujoco plant", "use --plant reference or fewer agents")


def _pairwise_separation() -> bool:
    from mjquad.core import metrics

    return not hasattr(metrics, "DENSE_SEPARATION_MAX")


@pytest.mark.xfail(_pairwise_separation(), strict=True,
                   reason="core.metrics.min_separation holds every pair of vehicles at once (~16 GiB at N = 20000): "
                          "the pre-flight refuses it (use fewer agents) until the k-d tree version lands")
def test_ring_20000_on_the_reference_plant_completes(tmp_path):
    out = tmp_path / "out"
    p = mjquad("run", "thesis-ring6", "--topology", "ring:20000", "--duration", "0.01", "--plant", "reference",
               "-q", "--out", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    assert (out / "summary.json").is_file()


def test_max_memory_refuses_samples_and_names_stream(tmp_path):
    out = tmp_path / "out"
    p = mjquad("run", "thesis-f", "--duration", "1200", "--max-memory", "100M", "--out", str(out), cwd=tmp_path)
    refused(p, out, "duration 1200 s at record_rate 100 Hz needs 82.4 MiB of samples", "over the 100 MiB limit (--max-memory)",
            "stream with --stream")


@pytest.mark.parametrize("value", ["8X", "-1G", "0", "nan", "1e999G"])
def test_bad_max_memory_is_one_line(value, tmp_path):
    out = tmp_path / "out"
    p = mjquad("run", "thesis-f", f"--max-memory={value}", "--out", str(out), cwd=tmp_path)
    refused(p, out, "--max-memory", "expected a memory size such as 8G")


def test_max_memory_from_the_environment(tmp_path):
    out = tmp_path / "out"
    p = mjquad("run", "thesis-f", "--out", str(out), cwd=tmp_path, env={"MJQUAD_MAX_MEMORY": "2M"})
    refused(p, out, "limit (MJQUAD_MAX_MEMORY)")
    p = mjquad("run", "thesis-f", "--out", str(out), cwd=tmp_path, env={"MJQUAD_MAX_MEMORY": "lots"})
    refused(p, out, "MJQUAD_MAX_MEMORY 'lots'")


def test_demo_takes_max_memory_too(tmp_path):
    out = tmp_path / "demo"
    p = mjquad("demo", "--max-memory", "1K", "--out", str(out), cwd=tmp_path)
    refused(p, out, "over the 1 KiB limit (--max-memory)")


def test_a_long_run_shows_its_wall_time_before_it_starts(tmp_path):
    """1e5 s of thesis-f: the expected hours are on stderr before the first step; Ctrl-C then
    stops it with exit 130 and its partial result."""
    import signal

    out = tmp_path / "out"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    p = subprocess.Popen([sys.executable, "-m", "mjquad", "run", "thesis-f", "--duration", "1e5", "--record-rate", "1",
                          "-q", "--out", str(out)], stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env)
    try:
        import select

        ready, _, _ = select.select([p.stderr], [], [], 10 + START_UP)  # no note: fail, not hang
        assert ready, "no line on stderr before the run started"
        line = p.stderr.readline()  # the note comes before the run starts
        assert "physics steps and 1e+08 control ticks on the mujoco plant: expect ~" in line, line
        assert " h of wall time" in line or "days of wall time" in line, line
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=10 + START_UP) == 130
    finally:
        p.kill()
        p.wait()
    assert "Traceback" not in p.stderr.read()


# --------------------------------------------------------------------------- scenario check
def test_scenario_check_prints_the_estimate(tmp_path, capsys):
    assert cli.main(["scenario", "check", "thesis-f"]) == 0
    out = capsys.readouterr().out
    assert "estimate: 120 s on the mujoco plant, 4 agents" in out
    assert "120,000 physics steps at 1000 Hz, 120,000 control ticks" in out
    assert "12,002 rows at 100 Hz" in out and "held in memory" in out
    assert "model     4 vehicles: 9 bodies, 16 actuators" in out
    assert "memory    ~" in out and "limit" in out


def test_scenario_check_refuses_what_run_refuses(tmp_path, capsys):
    toml = tmp_path / "big.toml"
    toml.write_text('base = "thesis-ring6"\ntopology = "ring:5000"\nduration = 0.01\n')
    assert cli.main(["scenario", "check", str(toml)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "use --plant reference or fewer agents" in err[0], err
    long = tmp_path / "long.toml"
    long.write_text('base = "thesis-f"\nduration = 1200.0\n')
    assert cli.main(["scenario", "check", str(long), "--max-memory", "100M"]) == 2
    assert "stream with --stream" in capsys.readouterr().err
    assert cli.main(["scenario", "check", str(long), "--max-memory", "100M", "--stream"]) == 0
    assert "streamed to disk" in capsys.readouterr().out


# --------------------------------------------------------------------------- the estimate itself
def test_estimate_counts_what_the_loop_allocates():
    from mjquad.sim import recorder

    sc = S.preset("thesis-f")
    topo = S.build_topology(sc.topology)
    est = preflight.estimate(sc)
    assert (est.physics_steps, est.control_ticks, est.record_rows) == (120_000, 120_000, 12_002)
    assert est.row_bytes == 8 + 4 * 20 * 8 + topo.n_channels * 9
    assert est.sample_bytes == recorder.recording_bytes(sc, topo)
    assert est.history_slots == 502 and est.history_bytes == 502 * 4 * 12 * 8  # 0.5 s at 1 kHz, + 2
    assert est.model_bodies == 9 and est.model_actuators == 16
    streamed = preflight.estimate(sc, stream=True)
    assert streamed.held_sample_bytes < est.sample_bytes == streamed.sample_bytes
    assert preflight.estimate(sc, plant="reference").model_bytes == 0


def test_stream_chunk_is_the_recorders():
    from mjquad.sim import recorder

    assert (preflight.STREAM_CHUNK_ROWS, preflight.STREAM_CHUNK_BYTES) == (recorder.CHUNK_ROWS, recorder.CHUNK_BYTES)


def test_estimate_of_a_delay_longer_than_the_run():
    sc = dataclasses.replace(S.preset("thesis-f"), duration=2.0).with_delay(60.0)
    est = preflight.estimate(sc)
    assert est.history_slots == 2002  # the run's 2 s at 1 kHz, + 2; not 60 000
    assert any("longer than the run" in n for n in est.notes)


def test_random_delay_draws_are_counted():
    sc = S.override(S.preset("thesis-tv-random"), {"network.delay.rate": 1e5, "duration": 1e6})
    with pytest.raises(ConfigError, match=r"the random delay redrawn over 1e6 s on \d+ channels needs .*"
                                          r"lower network.delay.rate or shorten the run"):
        preflight.check(sc, stream=True)
    with pytest.raises(ConfigError, match=r"network.delay.rate = 1000000.0: expected a number in \(0, 100000\] Hz"):
        S.override(S.preset("thesis-tv-random"), {"network.delay.rate": 1e6})


def test_all_pairs_metrics_are_counted(monkeypatch):
    """Where min_separation compares every pair (a fleet under core.metrics.DENSE_SEPARATION_MAX, or
    any fleet before the k-d tree), its N^2 working memory counts against the limit."""
    from mjquad.core import metrics

    monkeypatch.setattr(metrics, "DENSE_SEPARATION_MAX", math.inf, raising=False)
    sc = dataclasses.replace(S.preset("thesis-ring6"), topology="ring:20000", duration=0.01, plant="reference")
    with pytest.raises(ConfigError, match=r"min_separation compares all 199,990,000 pairs.*use fewer agents"):
        preflight.check(sc, max_memory="8G")


@pytest.mark.parametrize("text, want", [("8G", 8 * 2**30), ("512M", 512 * 2**20), ("1.5GiB", 3 * 2**29),
                                        ("1073741824", 2**30), ("64 kb", 64 * 1024), (4096, 4096)])
def test_parse_size(text, want):
    assert preflight.parse_size(text) == want


def test_memory_limit_default_and_fallback(monkeypatch, tmp_path):
    monkeypatch.delenv(preflight.MEMORY_ENV, raising=False)
    meminfo = tmp_path / "meminfo"
    meminfo.write_text("MemTotal:       16000000 kB\nMemAvailable:    8000000 kB\n")
    assert preflight.available_memory(str(meminfo)) == 8_000_000 * 1024
    assert preflight.available_memory(str(tmp_path / "none")) is None
    monkeypatch.setattr(preflight, "available_memory", lambda: 8_000_000 * 1024)
    assert preflight.memory_limit() == (4_000_000 * 1024, "50% of available memory; set --max-memory")
    monkeypatch.setattr(preflight, "available_memory", lambda: None)
    assert preflight.memory_limit()[0] == preflight.FALLBACK_MEMORY
    assert preflight.memory_limit("2G")[0] == 2 * 2**30


def test_eta_is_shown_for_a_long_run_only():
    sc = S.preset("thesis-f")
    assert preflight.estimate(sc).eta_line() is None
    long = preflight.estimate(dataclasses.replace(sc, duration=1e6), stream=True)
    assert "expect ~" in long.eta_line() and "days" in long.eta_line()


# --------------------------------------------------------------------------- network history sizing
def _run_network(delay, duration, capped: bool, semantics="signal"):
    rng = np.random.default_rng(3)
    x0 = rng.standard_normal((3, 12))
    net = Network([1, 2], [0, 1], 3, delay, 0.01, x0, rng=np.random.default_rng(0), semantics=semantics,
                  duration=duration if capped else None)
    seen = []
    for k in range(int(round(duration / 0.01)) + 1):
        t = k * 0.01
        net.publish(t, x0 + t)
        seen.append(net.deliver(t).stacked.copy())
    return net, np.array(seen)


@pytest.mark.parametrize("delay", [ConstantDelay(1e6), ConstantDelay(0.3), SinusoidalDelay(0.75, 0.5, (0.3, 0.7)),
                                   SinusoidalDelay(5.0, 4.9, (0.5, 1.0))])
@pytest.mark.parametrize("semantics", ["signal", "packet"])
def test_history_capped_by_the_run_delivers_the_same(delay, semantics):
    capped, got = _run_network(delay, 1.0, True, semantics)
    if delay.max_delay < 1e3:
        _, want = _run_network(delay, 1.0, False, semantics)
        np.testing.assert_array_equal(got, want)
    assert capped.history.size <= int(math.ceil(1.0 / 0.01)) + 2


def test_network_refuses_a_bad_duration():
    with pytest.raises(ConfigError, match="duration"):
        Network([1], [0], 2, ConstantDelay(0.1), 0.01, np.zeros((2, 12)), duration=-1.0)


# --------------------------------------------------------------------------- the estimate against the real buffers
@settings(max_examples=200, deadline=None, derandomize=True)
@given(tau=st.sampled_from([0.0, 1e-6, 0.01, 0.5, 3.0, 1e6, 1e300]), duration=st.sampled_from([1e-3, 0.3, 2.0, 1e3]),
       rate=st.sampled_from([1.0, 50.0, 1000.0]), semantics=st.sampled_from(["signal", "packet"]),
       every=st.sampled_from([1, 2, 5]), model=st.sampled_from(["constant", "sine"]))
def test_history_estimate_is_what_the_network_allocates(tau, duration, rate, semantics, every, model):
    """The pre-flight's slots are the buffers Network really builds, for any delay and duration."""
    from mjquad.sim import loop

    delay = {"model": model, "tau": tau, "bound": tau / 2 if model == "sine" else 0.0}
    try:
        sc = S.override(S.preset("thesis-f"), {"network.delay": delay, "duration": duration, "physics_rate": rate,
                                                "control_rate": rate, "record_rate": rate, "network.semantics": semantics,
                                                **({"network.message_rate": rate / every} if semantics == "packet" else {})})
    except ConfigError:
        return
    est = preflight.estimate(sc)
    topo = S.build_topology(sc.topology)
    net = loop.make_network(sc, topo, np.zeros((topo.n_agents, 12)))
    slots = net.history.size + (net._stamp.size if semantics == "packet" else 0)
    assert est.history_slots == slots
    assert slots <= 2 * (duration * rate + 3)  # never more than the run itself


# --------------------------------------------------------------------------- graph sizes, counted before they are built
@settings(max_examples=150, deadline=None, derandomize=True)
@given(n=st.integers(3, 400), radius=st.floats(0.05, 30.0))
def test_graph_sizes_are_counted_without_building_them(n, radius):
    """ring's and rgg's channel counts from their layouts alone equal the built graphs' (rgg's but
    where a pair's distance equals the radius to rounding)."""
    from mjquad.network import topology as T

    assert T.ring(n).n_channels == T.ring_channels(n)
    pos = T.sphere_layout(n)[1:]
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    if np.min(np.abs(d[np.triu_indices(n - 1, 1)] - radius)) < 1e-9:
        return  # a tie: the k-d tree and the closed form may round it either way
    try:
        built = T.rgg(n, radius)
    except T.TopologyError as exc:  # a follower no path reaches: refused once built
        assert "does not reach" in str(exc)
        return
    assert built.n_channels == T.rgg_channels(n, radius)


@pytest.mark.parametrize("spec, words", [
    ("ring:5000000", ["5,000,000 agents, over the 1,000,000"]),
    ("rgg:200000:0.5", ["636,396,819 channels, over the 10,000,000", "lower the radius or the agents"]),
    ("rgg:100000:4", ["1,281,787,183 channels"]),
])
def test_a_graph_too_large_to_build_is_refused_before_anything_is_allocated(spec, words):
    """What took 23 s (a ring of five million) or ended in a MemoryError after 51 s (636 million
    links): one line, from the count alone, in milliseconds."""
    import time

    t0 = time.perf_counter()
    with pytest.raises(ConfigError) as exc:
        S.override(S.preset("thesis-ring6"), {"topology": spec})
    assert time.perf_counter() - t0 < 1.0
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"topology {spec!r}") and all(w in msg for w in words), msg


def test_the_estimate_counts_the_graph_s_own_arrays():
    import types

    sc = S.override(S.preset("thesis-ring6"), {"plant": "reference", "duration": 0.01})
    big = types.SimpleNamespace(n_agents=10_000, n_channels=9_500_000)  # rgg:10000:3's size
    est = preflight.estimate(sc, topology=big)
    assert est.graph_bytes == preflight.GRAPH_BYTES_PER_CHANNEL * 9_500_000 + preflight.GRAPH_BYTES_PER_AGENT * 10_000
    why = est.refusal((1 << 30, "--max-memory"))
    assert why.startswith("topology") and "10,000 agents and 9,500,000 channels" in why and "network and controller" in why
