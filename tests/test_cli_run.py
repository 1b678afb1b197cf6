"""`mjquad run` / `mjquad demo` from a user's seat: exit codes, one-line errors, result files."""

import json
import os
import subprocess
import sys

import pytest

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def mjquad(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mjquad", *args], capture_output=True, text=True, env=ENV, cwd=cwd, timeout=600)


def assert_bad_input(proc, *needles):
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def test_run_writes_summary(tmp_path):
    out = tmp_path / "f"
    p = mjquad("run", "thesis-f", "--duration", "3", "--out", str(out), "-q")
    assert p.returncode == 0, p.stderr
    s = json.loads((out / "summary.json").read_text())
    for key in ("status", "t_c", "cutoff", "l2_norm", "final_error", "max_tilt_deg", "sim_time", "wall_time", "plant"):
        assert key in s
    assert s["status"] == "completed" and s["plant"] == "mujoco" and s["sim_time"] == pytest.approx(3.0)
    assert s["schema"] == "mjquad.result/1"
    assert (out / "trajectory.npz").is_file()
    assert "t_c" in p.stdout


def test_diverging_run_exit_codes(tmp_path):
    p = mjquad("run", "thesis-f", "--delay", "3", "--duration", "60", "--out", str(tmp_path / "d"), "-q")
    assert p.returncode == 0, p.stderr  # it ran; the status says how
    assert "Traceback" not in p.stderr
    s = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert s["status"] == "diverged" and s["status_time"] > 0 and s["reason"]
    p = mjquad("run", "thesis-f", "--delay", "3", "--duration", "60", "--out", str(tmp_path / "d2"), "-q", "--strict")
    assert p.returncode == 1


@pytest.mark.parametrize(
    "args,needles",
    [
        (["run", "thesis-x"], ["thesis-x", "thesis-f"]),
        (["run", "thesis-f", "--delay", "-0.5"], ["-0.5", "in [0, 60] s"]),
        (["run", "thesis-f", "--control-rate", "300"], ["control_rate", "300", "physics_rate"]),
        (["run", "thesis-f", "--record-rate", "0"], ["record_rate", "in [0.001, 100000] Hz"]),
        (["run", "thesis-f", "--gains", "k2=1;k4=1,2,3,4"], ["k2", "2 finite numbers"]),
        (["run", "thesis-f", "--topology", "ring:2"], ["ring:2"]),
        (["run", "thesis-f", "--delay", "abc"], ["--delay", "abc"]),
        (["run", "thesis-f", "--trace", "t.csv"], ["--trace", "applies only to --delay-model trace"]),
        (["run", "thesis-f", "--message-rate", "100"], ["--message-rate", "--semantics packet"]),
        (["run", "thesis-f", "--loss-model", "gilbert"], ["--loss-model", "--loss P"]),
        (["run", "thesis-f", "--loss", "0.9", "--loss-model", "gilbert", "--burst", "1"], ["burst", "at least 9"]),
        (["run", "thesis-f", "--bound", "0.1"], ["--bound", "sine or random"]),
    ],
)
def test_bad_input_one_line_exit_2(tmp_path, args, needles):
    out = tmp_path / "out"
    proc = mjquad(*args, "--out", str(out))
    assert_bad_input(proc, *needles)
    assert not out.exists()


def test_leader_missing_a_follower_names_it(tmp_path):
    adj = tmp_path / "adj.txt"
    adj.write_text("0 0 0 0\n1 0 1 0\n0 1 0 0\n0 0 0 0\n")  # agent 4 hears nobody
    proc = mjquad("run", "thesis-f", "--topology", str(adj), "--out", str(tmp_path / "o"))
    assert_bad_input(proc, "agent(s) 4")
    assert not (tmp_path / "o").exists()


def test_refuses_to_overwrite_without_force(tmp_path):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert_bad_input(mjquad("run", "thesis-f", "--duration", "1", "--out", str(out)), "--force")
    assert (out / "notes.txt").read_text() == "keep me"


def test_saved_scenario_with_relative_trace_reruns_from_elsewhere(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    (work / "tr.csv").write_text("time,delay\n0,0.05\n5,0.07\n10,0.06\n")
    p = mjquad("run", "thesis-f", "--delay-model", "trace", "--trace", "tr.csv", "--duration", "2", "--out", "r", "-q", cwd=work)
    assert p.returncode == 0, p.stderr
    check = mjquad("scenario", "check", str(work / "r" / "scenario.toml"), cwd=tmp_path)
    assert check.returncode == 0, check.stderr


VOLATILE = ("wall_time", "versions", "started")


def _summary(d):
    s = json.loads((d / "summary.json").read_text())
    return {k: v for k, v in s.items() if k not in VOLATILE}


def test_result_directory_is_self_contained_and_reruns_after_a_move(tmp_path, monkeypatch):
    import shutil

    import numpy as np

    from mjquad.cli import app as cli

    src = tmp_path / "src"
    src.mkdir()
    (src / "adj.txt").write_text("0 0 0 0\n1 0 1 0\n0 1 0 1\n0 0 1 0\n")
    (src / "tr.csv").write_text("time,delay\n0,0.05\n1,0.09\n2,0.06\n3,0.08\n")
    monkeypatch.chdir(src)
    args = ["--topology", "adj.txt", "--delay-model", "trace", "--trace", "tr.csv", "--set", "network.delay.spread=0.5",
            "--duration", "2", "-q"]
    assert cli.main(["run", "thesis-f", *args, "--out", str(tmp_path / "a")]) == 0
    a = tmp_path / "a"
    assert (a / "inputs" / "adj.txt").read_text() == (src / "adj.txt").read_text()
    assert (a / "inputs" / "tr.csv").read_text() == (src / "tr.csv").read_text()
    text = (a / "scenario.toml").read_text()
    assert 'topology = "inputs/adj.txt"' in text and 'trace = "inputs/tr.csv"' in text
    moved = tmp_path / "elsewhere" / "moved"
    moved.parent.mkdir()
    shutil.move(str(a), str(moved))
    shutil.rmtree(src)
    monkeypatch.chdir(tmp_path / "elsewhere")
    assert cli.main(["run", str(moved / "scenario.toml"), "--out", str(tmp_path / "b"), "-q"]) == 0
    b = tmp_path / "b"
    assert _summary(b) == _summary(moved) and _summary(b)["topology"] == "adj.txt"
    with np.load(moved / "trajectory.npz") as x, np.load(b / "trajectory.npz") as y:
        assert x.files == y.files
        for k in x.files:
            assert np.array_equal(x[k], y[k]), k
    assert (b / "scenario.toml").read_text() == (moved / "scenario.toml").read_text()


def test_set_overrides_any_key_like_the_flags(tmp_path):
    from mjquad.cli import app as cli
    from mjquad.cli import run as run_mod
    from mjquad.scenario import config as S

    def scenario(*argv):
        return run_mod.apply_overrides(S.preset("thesis-f"), cli.build_parser().parse_args(["run", "thesis-f", *argv]))

    assert scenario("--set", "network.delay.tau=0.7") == scenario("--delay", "0.7")
    assert scenario("--set", "fleet.torque_map=thesis", "--set", "seed=4") == scenario("--torque-map", "thesis", "--seed", "4")
    sc = scenario("--set", "initial.positions=[[0,0,0],[1,0,1],[0,1,1],[0,-1,1]]", "--set", "duration=5",
                  "--delay", "0.2", "--set", "network.delay.tau=0.3")
    assert sc.initial.preset is None and sc.initial.positions[1] == (1.0, 0.0, 1.0)
    assert sc.duration == 5.0 and sc.network.delay.tau == 0.3  # --set comes after the flags
    out = tmp_path / "s"
    p = mjquad("run", "thesis-f", "--set", "duration=0.5", "--set", "network.delay.tau=0.7", "--out", str(out), "-q")
    assert p.returncode == 0, p.stderr
    saved = S.load_toml(out / "scenario.toml")
    assert saved.duration == 0.5 and saved.network.delay.tau == 0.7


def test_set_unknown_key_lists_the_table(tmp_path):
    proc = mjquad("run", "thesis-f", "--set", "network.loss.q=0.1", "--out", str(tmp_path / "o"))
    assert_bad_input(proc, "network.loss.q: unknown key", "model, p, p_gb")
    assert not (tmp_path / "o").exists()
