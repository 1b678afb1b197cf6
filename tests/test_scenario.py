"""Scenario files: exact TOML round trips, bit-for-bit reruns, interrupted runs, --help examples."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from mjquad.cli import app as cli
from mjquad.core.errors import ConfigError
from mjquad.scenario import config as S

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def _roundtrip(sc, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(S.to_toml(sc))
    return S.load_toml(path)


@pytest.mark.parametrize("name", list(S.PRESETS))
def test_preset_roundtrip_is_exact(name, tmp_path):
    assert _roundtrip(S.PRESETS[name], tmp_path) == S.PRESETS[name]


def test_custom_roundtrip_is_exact(tmp_path):
    graph = S.GraphConfig.from_edges(4, [[1, 0], [2, 1], [3, 2, 0.5], [1, 2]], name="chain")
    sc = S.Scenario(
        name="custom-1", topology=graph,
        gains=S.GainsConfig(k2=(0.1 / 3, 0.3), k4=(0.7, 1.4, 0.6, 0.1), l4=(0.0, -6.0, -11.0, -6.5)),
        network=S.NetworkConfig(S.DelayConfig(model="sine", tau=0.2, bound=0.05, frequencies=(0.3, 0.4, 0.5, 0.6)),
                                S.LossConfig.bursty(0.1, 4.0), semantics="packet", message_rate=100.0,
                                initial_history="zero"),
        fleet=S.FleetConfig(torque_map="thesis", derivative_source="current"),
        initial=S.InitialConfig(preset=None, positions=((0, 0, 0), (1, 2, 3), (4, 5, 6.25), (7, 8, 9)),
                                euler_deg=((0, 0, 0), (1, 2, 3), (0, 0, 90), (0, 0, -45.5))),
        duration=1e-1 * 3, control_rate=500.0, record_rate=50.0, gravity=9.81, seed=12345,
    )
    back = _roundtrip(sc, tmp_path)
    assert back == sc
    assert back.gains.l4 == (0.0, -6.0, -11.0, -6.5) and back.network.loss.p_gb == sc.network.loss.p_gb


def test_designed_gains_table_roundtrip(tmp_path):
    sc = dataclasses.replace(S.preset("thesis-tv-sine"), gains=S.GainsConfig(designed=True, theorem=2, tau=0.1,
                                                                              gamma=0.01, s=0.18))
    assert _roundtrip(sc, tmp_path) == sc
    plain = dataclasses.replace(sc, gains="designed")
    assert _roundtrip(plain, tmp_path).gains == "designed"


def test_short_file_overrides_a_base(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text('base = "thesis-ring6"\nduration = 5\n[network.delay]\ntau = 0.25\n[initial]\n'
                    "positions = [[0,0,0],[1,0,1],[2,0,1],[3,0,1],[4,0,1],[5,0,1]]\n")
    sc = S.load_toml(path)
    ref = S.preset("thesis-ring6")
    assert sc.duration == 5.0 and isinstance(sc.duration, float)
    assert sc.network.delay.tau == 0.25 and sc.initial.preset is None
    assert dataclasses.replace(sc, duration=ref.duration, network=ref.network, initial=ref.initial) == ref


def _arrays(d):
    with np.load(d / "trajectory.npz") as z:
        return {k: z[k] for k in z.files}


def _assert_same_run(a, b):
    x, y = _arrays(a), _arrays(b)
    assert x.keys() == y.keys()
    for k in x:
        assert np.array_equal(x[k], y[k], equal_nan=True), k  # NaN where a stage has no value (a stack's u)


def _run(*args):
    assert cli.main(["run", *args, "-q"]) == 0


@pytest.mark.parametrize("name", list(S.PRESETS))
def test_show_then_run_reproduces_the_preset_bit_for_bit(name, tmp_path, capsys):
    """`scenario show P > s.toml && run s.toml` == `run P`; and the saved scenario.toml reruns it."""
    assert cli.main(["scenario", "show", name]) == 0
    (tmp_path / "s.toml").write_text(capsys.readouterr().out)
    dur = ["--duration", "1.5"]
    if S.PRESETS[name].faults:  # faults beyond 1.5 s are refused: one that fits, set together with the duration
        dur = ["--set", "duration=1.5", "--set", 'faults=[{time = 0.5, kind = "link-down", until = 1.0, links = [[3, 1]]}]']
    _run(name, *dur, "--out", str(tmp_path / "preset"))
    _run(str(tmp_path / "s.toml"), *dur, "--out", str(tmp_path / "file"))
    _run(str(tmp_path / "preset" / "scenario.toml"), "--out", str(tmp_path / "saved"))  # override recorded
    _assert_same_run(tmp_path / "preset", tmp_path / "file")
    _assert_same_run(tmp_path / "preset", tmp_path / "saved")
    assert (tmp_path / "saved" / "scenario.toml").read_text() == (tmp_path / "preset" / "scenario.toml").read_text()
    assert np.array_equal(_arrays(tmp_path / "preset")["times"][[0, -1]], [0.0, 1.5])


def test_inline_graph_designed_gains_run_and_rerun(tmp_path):
    path = tmp_path / "g.toml"
    path.write_text('base = "thesis-f"\nduration = 1.0\nseed = 7\n[topology]\nname = "star"\nagents = 4\n'
                    'edges = [[1, 0], [2, 0], [3, 0]]\n[gains]\ndesigned = true\ntau = 0.5\n')
    _run(str(path), "--out", str(tmp_path / "a"))
    _run(str(tmp_path / "a" / "scenario.toml"), "--out", str(tmp_path / "b"))
    _assert_same_run(tmp_path / "a", tmp_path / "b")
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert s["topology"] == "star" and s["gains"]["name"] == "designed" and s["seed"] == 7
    assert set(s["versions"]) >= {"mjquad", "mujoco", "numpy"} and s["wall_time"] > 0


def test_refuses_to_overwrite_without_force(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert cli.main(["run", "thesis-f", "--duration", "0.5", "--out", str(out), "-q"]) == 2
    assert "--force" in capsys.readouterr().err and (out / "keep.txt").read_text() == "mine"
    # --force replaces only an earlier result, never a folder of other files
    assert cli.main(["run", "thesis-f", "--duration", "0.5", "--out", str(out), "-q", "--force"]) == 2
    assert (out / "keep.txt").read_text() == "mine"
    res = tmp_path / "res"
    _run("thesis-f", "--duration", "0.5", "--out", str(res))
    _run("thesis-f", "--duration", "0.25", "--out", str(res), "--force")
    assert S.load_toml(res / "scenario.toml").duration == 0.25


def test_sigint_leaves_an_interrupted_result(tmp_path):
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "mjquad", "run", "thesis-f", "--duration", "120", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        first = p.stderr.readline()  # the first progress line (10 %): the loop is running
        assert "thesis-f" in first, first
        time.sleep(1.0)
        p.send_signal(signal.SIGINT)
        stdout, _ = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130, stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and 0 < s["status_time"] < 120
    arr = _arrays(out)
    assert arr["states"].shape[0] == arr["times"].shape[0] > 100 and np.all(np.isfinite(arr["states"]))
    assert S.load_toml(out / "scenario.toml").duration == 120.0


COMMANDS = ["run", "demo", "design", "taumax", "margin", "scan", "render", "plot", "reproduce", "bench", "model",
            "scenario"]


@pytest.mark.parametrize("command", COMMANDS + ["scenario show", "scenario check", "scenario list", "scenario keys"])
def test_every_command_help_shows_an_example(command, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([*command.split(), "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "example" in text and f"mjquad {command}" in text.split("example", 1)[1], text


def test_example_file_is_valid():
    sc = S.load_toml(os.path.join(os.path.dirname(__file__), "..", "scripts", "scenario-example.toml"))
    assert isinstance(sc.topology, S.GraphConfig) and sc.gains.designed and sc.initial.positions[1] == (10.0, 0.0, 10.0)


def test_scenario_keys_lists_every_key_with_its_value(capsys):
    assert cli.main(["scenario", "keys", "thesis-tv-sine"]) == 0
    out = capsys.readouterr().out
    keys = {line.split()[0]: line.split()[1] for line in out.splitlines()}
    assert keys["network.delay.model"] == '"sine"' and keys["network.delay.bound"] == "0.01"
    assert keys["fleet.vehicle"] == '"hummingbird"' and keys["controller"] == '"thesis"'
    assert "one of hold, zero" in out and "a number in [1, 100000] Hz" in out
    for key in keys:  # every listed key is one --set accepts
        S.key_spec(S.preset("thesis-tv-sine"), key)


def test_attitudes_over_a_preset_are_refused_not_dropped():
    """initial.euler_deg alone over a preset's poses would be ignored (the preset sets its own): refused."""
    with pytest.raises(ConfigError, match="initial.euler_deg: given with initial.preset = 'table-5.1'"):
        S.override(S.preset("formation-v"), {"initial.euler_deg": [[0.0, 0.0, 40.0]] + [[0.0, 0.0, 0.0]] * 3})
    poses = S.override(S.preset("formation-v"), {"initial.positions": [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0],
                                                                       [0.0, -1.0, 1.0]],
                                                 "initial.euler_deg": [[0.0, 0.0, 40.0]] + [[0.0, 0.0, 0.0]] * 3})
    assert poses.initial.preset is None and poses.initial.arrays(4)[1][0, 2] == pytest.approx(np.radians(40.0))

