"""Crash-safe runs: SIGKILL at any moment of `mjquad run` (streamed, or not: the CLI streams every run
into a hidden sibling and packs those not asked to stream) leaves a folder that `mjquad result
check` reads, holding a prefix of the uninterrupted run's samples bit for bit, that `result
recover` saves as a result (plots and renders work on it) and `result clean` removes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mjquad.core.result import PARTIAL, STREAM_DIR, Result

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
RUN = ["thesis-f", "--duration", "120", "-q"]  # 12001 samples at 100 Hz: about 4 s of ticks here, so a kill
# at the first flush (a second in, recorder.FLUSH_SECONDS) lands mid-run


def _mjquad(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "mjquad", *args], capture_output=True, text=True, timeout=timeout,
                          env=ENV)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "full"
    p = _mjquad("run", *RUN, "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert (out / "trajectory.npz").is_file() and not (out / STREAM_DIR).exists()  # packed as ever
    assert list(out.parent.glob(".full.*")) == []
    return Result.load(out)


def _rows(folder: Path) -> int:
    f = folder / STREAM_DIR / "times.npy"
    try:
        return np.load(f, mmap_mode="r").shape[0]
    except (OSError, ValueError):
        return -1


def _kill_at(out: Path, rows: int | None, stream: bool = True) -> None:
    """Start the run, SIGKILL it once its folder holds ``rows`` samples (None: once partial.json exists)."""
    flags = ["--stream"] if stream else []
    proc = subprocess.Popen([sys.executable, "-m", "mjquad", "run", *RUN, *flags, "--out", str(out)], env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            left = list(out.parent.glob(f".{out.name}.*.tmp"))
            if left and (left[0] / PARTIAL).is_file() and (rows is None or _rows(left[0]) >= rows):
                break
            time.sleep(0.005)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=60)


def _check_prefix(out: Path, reference: Result) -> int:
    """`result check` and `Result.load` on what the kill left; the samples equal the reference's."""
    finished = (out / "summary.json").is_file()
    p = _mjquad("result", "check", str(out))
    assert p.returncode == (0 if finished else 1), (p.returncode, p.stdout, p.stderr)
    if finished:  # the kill came after the rename: the run is whole
        r = Result.load(out)
        assert r.status == "completed" and np.array_equal(r.states, reference.states)
        return len(r.times)
    assert "killed" in p.stdout and "samples up to" in p.stdout, p.stdout
    left = [d for d in out.parent.glob(f".{out.name}.*.tmp") if (d / PARTIAL).is_file()]
    assert len(left) == 1, left
    left = left[0]
    r = Result.load(left)
    n = len(r.times)
    assert r.status == "interrupted" and (n == 0 or r.status_time == float(r.times[-1]))
    assert np.array_equal(r.times, reference.times[:n]) and np.array_equal(r.states, reference.states[:n])
    assert np.array_equal(r.actuators, reference.actuators[:n])
    return n


@pytest.mark.parametrize("rows, stream", [pytest.param(None, True, marks=pytest.mark.slow), (1500, True),
                                         (1500, False)])
def test_a_kill_leaves_a_readable_prefix_that_recovers_into_a_result(tmp_path, reference, rows, stream):
    out = tmp_path / "run"
    _kill_at(out, rows, stream)
    finished = (out / "summary.json").is_file()
    n = _check_prefix(out, reference)
    assert rows is None or n >= rows
    p = _mjquad("result", "recover", str(out))
    if finished:  # the kill came after the rename (a fast run's last flush is its close): nothing to recover
        assert p.returncode == 2 and "already a saved result" in p.stderr, (p.returncode, p.stderr)
        assert len(p.stderr.strip().splitlines()) == 1 and Result.load(out).status == "completed"
        assert _mjquad("result", "clean", str(out)).returncode == 0
        assert list(tmp_path.glob(".run.*.tmp")) == []
        return
    assert p.returncode == 0, p.stderr
    r = Result.load(out)
    assert r.status == "interrupted" and len(r.times) == n and not (out / PARTIAL).exists()
    if n >= 2:
        p = _mjquad("plot", str(out))
        assert p.returncode == 0 and (out / "plots" / "consensus_error.png").is_file(), p.stderr
    assert list(tmp_path.glob(".run.*.tmp")) == []  # the folder became the result


def test_a_new_run_reports_what_a_killed_one_left_and_clean_removes_it(tmp_path):
    out = tmp_path / "run"
    _kill_at(out, 200)
    p = _mjquad("run", "thesis-f", "--duration", "0.5", "-q", "--out", str(out))
    assert p.returncode == 0 and "killed" in p.stderr and "mjquad result check" in p.stderr, p.stderr
    p = _mjquad("result", "clean", str(out))
    assert p.returncode == 0 and "removed" in p.stdout and "MB freed" in p.stdout, p.stdout
    assert list(tmp_path.glob(".run.*.tmp")) == [] and Result.load(out).status == "completed"


def test_recover_refuses_a_saved_result(tmp_path, reference):
    """A run killed after its rename is whole: `recover` refuses it, one line, exit 2, the result kept."""
    out = tmp_path / "run"
    reference.save(out)
    p = _mjquad("result", "recover", str(out))
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "already a saved result" in p.stderr and str(out) in p.stderr, p.stderr
    assert Result.load(out).status == "completed" and len(Result.load(out).times) == len(reference.times)


def test_result_commands_refuse_what_is_not_there(tmp_path):
    for action in ("check", "recover"):
        p = _mjquad("result", action, str(tmp_path / "none"))
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "none" in p.stderr, p.stderr


@pytest.mark.slow
@pytest.mark.parametrize("stream", [True, False])
@pytest.mark.parametrize("rows", [0, 1, 1000, 3000, 5000, 7000, 9000, 11000, 11995, 12001])
def test_kills_at_ten_points_each_leave_a_bit_exact_prefix(tmp_path, reference, rows, stream):
    """From before the first sample to the last (12001: during the final write, packing and rename)."""
    out = tmp_path / "run"
    _kill_at(out, rows, stream)
    n = _check_prefix(out, reference)
    assert n >= rows


def test_a_killed_writer_not_yet_reaped_is_not_alive():
    """A zombie (killed, not yet reaped by its parent or init) writes nothing: its folder may be
    resumed or cleaned; a live process is alive; another host's cannot be told."""
    import socket

    from mjquad.core.result import writer_alive

    host = socket.gethostname()
    pid = os.fork()
    if pid == 0:
        os._exit(0)
    try:
        deadline = time.monotonic() + 10
        while writer_alive({"host": host, "pid": pid}) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert writer_alive({"host": host, "pid": pid}) is False  # exited, unreaped: a zombie
    finally:
        os.waitpid(pid, 0)
    assert writer_alive({"host": host, "pid": os.getpid()}) is True
    assert writer_alive({"host": "elsewhere", "pid": os.getpid()}) is None


def test_a_kill_between_the_headers_of_one_flush_loads_the_rows_every_file_holds(tmp_path):
    """A flush writes every file's rows, then rewrites each header in turn: a kill between two
    headers leaves times.npy a chunk longer than states.npy. The folder loads (and `result check`
    reports) the rows all files hold, a prefix of the run."""
    import dataclasses
    import json
    import shutil

    from mjquad.scenario.config import preset
    from mjquad.sim import loop
    from mjquad.sim.recorder import npy_header

    full = loop.run(dataclasses.replace(preset("thesis-f"), duration=0.5), stream=True)
    out = tmp_path / ".run.x.tmp"
    shutil.copytree(Path(full.storage) / STREAM_DIR, out / STREAM_DIR)
    (out / PARTIAL).write_text(json.dumps({"scenario": "thesis-f", "duration": 0.5, "pid": 0, "host": "elsewhere"}))
    states = out / STREAM_DIR / "states.npy"
    with open(states, "r+b") as f:  # the states header one flush behind: 20 rows, the data past them written
        f.write(npy_header(np.dtype(float), (20, *full.states.shape[1:])))
    r = Result.load(out)
    assert len(r.times) == len(r.states) == len(r.inputs) == len(r.actuators) == 20
    assert all(len(v) == 20 for v in r.extra.values())
    assert np.array_equal(r.times, full.times[:20]) and np.array_equal(r.states, full.states[:20])
    assert r.status == "interrupted" and r.status_time == float(full.times[19])
    p = _mjquad("result", "check", str(tmp_path / "run"))  # the run's --out: its hidden sibling is what a kill left
    assert "20 samples up to" in p.stdout, p.stdout
