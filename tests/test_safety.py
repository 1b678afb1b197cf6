"""`--force` replaces an earlier mjquad result only, atomically; anything else is refused untouched."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mjquad.core import result as result_mod
from mjquad.core.errors import ConfigError
from mjquad.core.result import Result, check_output_dir, is_result_dir

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def mjquad(*args, cwd=None, env=None):
    return subprocess.run([sys.executable, "-m", "mjquad", *args], capture_output=True, text=True,
                          env=env or ENV, cwd=cwd, timeout=600)


def assert_refused(proc, *needles):
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def tiny_result(value: float = 0.0) -> Result:
    t = np.linspace(0.0, 1.0, 5)
    states = np.full((5, 2, 12), value)
    return Result(times=t, states=states, inputs=np.zeros((5, 2, 4)), actuators=np.zeros((5, 2, 4)),
                  status="completed", status_time=None, reason="", plant="reference", cutoff=0.1,
                  channels={"receivers": np.array([1]), "senders": np.array([0])}, meta={"scenario": "tiny"})


def snapshot(d):
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def test_force_refuses_a_directory_of_other_files(tmp_path):
    out = tmp_path / "mine"
    (out / "sub").mkdir(parents=True)
    (out / "sentinel.txt").write_text("keep me")
    (out / "sub" / "notes.md").write_text("also mine")
    before = snapshot(out)
    p = mjquad("run", "thesis-f", "--duration", "1", "--out", str(out), "--force", "-q")
    assert_refused(p, str(out), "--force", "mjquad result")
    assert snapshot(out) == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["mine"]  # no temporary sibling either


def test_force_never_deletes_a_home_directory(tmp_path, monkeypatch):
    home = tmp_path / "home" / "user"
    home.mkdir(parents=True)
    (home / ".bashrc").write_text("export PS1=x\n")
    (home / "thesis.tex").write_text("\\chapter{One}\n")
    before = snapshot(home)
    env = {**ENV, "HOME": str(home)}
    # `--out ~` after the shell expanded it; run from elsewhere.
    p = mjquad("run", "thesis-f", "--duration", "1", "--out", str(home), "--force", "-q", cwd=tmp_path, env=env)
    assert_refused(p, str(home))
    assert snapshot(home) == before
    # Even a home directory that happens to look like a result is never replaced.
    (home / "summary.json").write_text(json.dumps({"schema": "mjquad.result/1"}))
    monkeypatch.setenv("HOME", str(home))
    with pytest.raises(ConfigError, match="home directory"):
        check_output_dir(home, force=True)
    assert (home / "thesis.tex").read_text() == "\\chapter{One}\n"


def test_force_replaces_a_previous_result(tmp_path):
    out = tmp_path / "r"
    p = mjquad("run", "thesis-f", "--duration", "1", "--out", str(out), "-q", "--video")
    assert p.returncode == 0, p.stderr
    assert (out / "video.mp4").is_file()
    first = json.loads((out / "summary.json").read_text())
    p = mjquad("run", "thesis-f", "--duration", "2", "--out", str(out), "--force", "-q")
    assert p.returncode == 0, p.stderr
    second = json.loads((out / "summary.json").read_text())
    assert first["sim_time"] == pytest.approx(1.0) and second["sim_time"] == pytest.approx(2.0)
    assert second["schema"] == "mjquad.result/1" and second["status"] == "completed"
    assert not (out / "video.mp4").exists()  # the old result went as a whole, not merged
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r"]  # nothing set aside is left


def test_without_force_even_a_result_is_kept(tmp_path):
    out = tiny_result(1.0).save(tmp_path / "r")
    before = snapshot(out)
    with pytest.raises(ConfigError, match="--force"):
        tiny_result(2.0).save(out)
    assert snapshot(out) == before


def test_interrupted_save_leaves_the_old_result(tmp_path, monkeypatch):
    out = tiny_result(1.0).save(tmp_path / "r")
    before = snapshot(out)

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(result_mod.np, "savez_compressed", boom)
    with pytest.raises(OSError, match="No space"):
        tiny_result(2.0).save(out, force=True)
    assert snapshot(out) == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r"]  # no .tmp or .old directory left


def test_failed_rename_into_place_puts_the_old_result_back(tmp_path, monkeypatch):
    out = tiny_result(1.0).save(tmp_path / "r")
    before = snapshot(out)
    real = os.replace
    calls = []

    def flaky(src, dst):
        calls.append((str(src), str(dst)))
        if len(calls) == 2:  # 1: old result aside, 2: new one into place
            raise OSError(5, "I/O error")
        return real(src, dst)

    monkeypatch.setattr(result_mod.os, "replace", flaky)
    with pytest.raises(OSError, match="I/O"):
        tiny_result(2.0).save(out, force=True)
    assert snapshot(out) == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r"]


def test_saved_result_round_trips_and_is_recognised(tmp_path):
    out = tiny_result(3.0).save(tmp_path / "r")
    assert is_result_dir(out)
    assert np.array_equal(Result.load(out).states, tiny_result(3.0).states)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "summary.json").write_text('{"schema": "someone-else/1"}')
    assert not is_result_dir(tmp_path / "other")
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "summary.json").write_bytes(b"\xff\xfe not json")
    assert not is_result_dir(tmp_path / "broken")
    with pytest.raises(ConfigError, match="does not hold an mjquad result"):
        check_output_dir(tmp_path / "other", force=True)


def test_force_through_a_symlink_keeps_the_link_target(tmp_path):
    real = tiny_result(1.0).save(tmp_path / "real")
    link = tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)
    tiny_result(2.0).save(link, force=True)
    assert not link.is_symlink() and Result.load(link).states[0, 0, 0] == 2.0
    assert Result.load(real).states[0, 0, 0] == 1.0  # the link is replaced, not what it pointed to


def test_force_refuses_the_working_directory(tmp_path, monkeypatch):
    out = tiny_result(1.0).save(tmp_path / "r")
    monkeypatch.chdir(out)
    with pytest.raises(ConfigError, match="working directory"):
        check_output_dir(".", force=True)


def test_out_that_is_a_file_is_refused(tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("mine")
    p = mjquad("run", "thesis-f", "--duration", "1", "--out", str(f), "--force", "-q")
    assert_refused(p, "not a directory")
    assert f.read_text() == "mine"


def test_reproduce_force_refuses_a_directory_that_is_not_a_report(tmp_path):
    (tmp_path / "report.md").write_text("my own report")
    p = mjquad("reproduce", "--out", str(tmp_path), "--quick", "--force")
    assert_refused(p, "mjquad report")
    assert (tmp_path / "report.md").read_text() == "my own report"


def test_reproduce_force_accepts_an_earlier_report(tmp_path):
    from mjquad.cli.reproduce import is_report_dir

    (tmp_path / "report.json").write_text(json.dumps({"settings": {}, "tables": []}))
    assert is_report_dir(tmp_path)
    check_output_dir(tmp_path, True, accept=is_report_dir, kind="an mjquad report (report.json)")


def test_demo_force_refuses_a_directory_of_other_files(tmp_path):
    (tmp_path / "sentinel").write_text("x")
    p = mjquad("demo", "--out", str(tmp_path), "--force", "--duration", "1", "-q", "--no-video")
    assert_refused(p, "mjquad result")
    assert (tmp_path / "sentinel").read_text() == "x" and sorted(x.name for x in tmp_path.iterdir()) == ["sentinel"]


def test_extra_files_are_part_of_the_atomic_save(tmp_path):
    r = tiny_result(1.0)
    r.meta["_files"] = {"scenario.toml": "a = 1\n", "inputs/adjacency.txt": b"0 1\n1 0\n"}
    out = r.save(tmp_path / "r")
    assert (out / "scenario.toml").read_text() == "a = 1\n" and (out / "inputs" / "adjacency.txt").read_bytes() == b"0 1\n1 0\n"
    bad = tiny_result(2.0)
    bad.meta["_files"] = {"../escape.txt": "x"}
    with pytest.raises(ValueError, match="inside the result directory"):
        bad.save(out, force=True)
    assert not (tmp_path / "escape.txt").exists() and (out / "inputs" / "adjacency.txt").is_file()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r"]


def test_out_dot_in_an_empty_working_directory_is_refused_not_renamed(tmp_path):
    work = tmp_path / "empty"
    work.mkdir()
    p = mjquad("run", "thesis-f", "--duration", "1", "--out", ".", "-q", cwd=work)
    assert_refused(p, "working directory")
    assert work.is_dir() and list(work.iterdir()) == [] and sorted(x.name for x in tmp_path.iterdir()) == ["empty"]
