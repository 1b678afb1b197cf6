"""Checkpoints and resume: a run checkpointed at a tick, built afresh and restored there, ends
with the uninterrupted run's result bit for bit (every recorded array, channel counter, status
and meta but the wall time), on every preset (the compiled chunks, a Python controller stage, rotors,
sensing, wind, faults, radio, formations, the safety filter, a virtual leader) and on features no
preset has; `mjquad run --resume` finishes a SIGKILLed run from its folder."""

from __future__ import annotations

import collections
import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mjquad.core.result import CHECKPOINT, PARTIAL, STREAM_DIR, Result
from mjquad.scenario.overrides import override
from mjquad.scenario.presets import PRESETS, preset
from mjquad.sim import checkpoint as ckpt
from mjquad.sim import loop as sim

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def _mjquad(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "mjquad", *args], capture_output=True, text=True, timeout=timeout,
                          env=ENV)


def _short(sc, seconds: float = 4.0):
    """The scenario cut to ``seconds`` (past its last fault, so that every fault happens)."""
    last = max((f.time for f in sc.faults), default=0.0)
    return dataclasses.replace(sc, duration=min(sc.duration, max(seconds, last + 3.0)))


def _differences(a: Result, b: Result) -> list[str]:
    bad = [k for k in ("times", "states", "inputs", "actuators")
           if not np.array_equal(np.asarray(getattr(a, k)), np.asarray(getattr(b, k)), equal_nan=True)]
    bad += [f"extra.{k}" for k in a.extra | b.extra
            if k not in a.extra or k not in b.extra
            or not np.array_equal(np.asarray(a.extra[k]), np.asarray(b.extra[k]), equal_nan=True)]
    bad += [f"channels.{k}" for k in a.channels if not np.array_equal(np.asarray(a.channels[k]), np.asarray(b.channels[k]))]
    ma, mb = ({k: repr(v) for k, v in r.meta.items() if k not in ("wall_time", "started")} for r in (a, b))
    bad += [f"meta.{k}" for k in ma.keys() | mb.keys() if ma.get(k) != mb.get(k)]
    bad += [] if (a.status, a.status_time, a.reason) == (b.status, b.status_time, b.reason) else ["status"]
    return bad


def _resumed(sc, tmp_path: Path, at: float) -> tuple[Result, Result, int]:
    """(the uninterrupted run, the run checkpointed at the first record tick past ``at`` s and
    resumed from there in a fresh loop, the checkpoint's tick)."""
    ref = sim.run(sc, stream=tmp_path / "ref")
    first, k = _checkpointed(sc, tmp_path, at)
    return ref, sim.run(sc, resume=Path(first.storage)), k


def _checkpointed(sc, tmp_path: Path, at: float) -> tuple[Result, int]:
    """(the run streamed into ``tmp_path / "a"``, checkpointed once at the first record tick
    past ``at`` s; that tick)."""
    taken = []

    class Once(ckpt.Checkpointer):
        def __call__(self, k):
            if not taken and k / sc.control_rate >= at:
                self.save(k)
                taken.append(k)

    real, ckpt.Checkpointer = ckpt.Checkpointer, Once
    try:
        first = sim.run(sc, stream=tmp_path / "a", checkpoint=3600.0)
    finally:
        ckpt.Checkpointer = real
    assert taken, "no checkpoint was taken"
    assert (Path(first.storage) / CHECKPOINT).is_file()
    return first, taken[0]


QUICK = ("thesis-f", "thesis-f-realistic")  # the ideal vehicle; rotors, sensing, wind, aero
EXTRA = {  # features no preset combines: packets with loss, the observer, beacons, switching graphs
    "packets-loss": ("thesis-tv-random", {"network.semantics": "packet", "network.message_rate": 50.0,
                                          "network.loss.model": "bernoulli", "network.loss.p": 0.2}),
    "observer": ("thesis-f-realistic", {"observer.state_source": "observer"}),
    "switching": ("thesis-ring6", {"network.switching.mode": "markov", "network.switching.dwell": 0.5,
                                   "network.switching.graphs": ["ring:6"]}),
    # state made during the run: the frozen sensor's held tuple, the mixer built on first use
    "sensor-freeze": ("thesis-f", {"faults": [{"time": 0.5, "kind": "sensor-freeze", "agent": 2}]}),
    "aero-wrench": ("thesis-f", {"aero.rotor_drag": True}),
    # compiled: the sensors' ring in the workspace, their noise drawn a chunk ahead
    "sensing": ("thesis-f", {"sensing.position_noise": 0.005, "sensing.rate": 100.0, "sensing.latency": 0.01}),
    "vehicle-contacts": ("formation-v", {"formation.spacing": 0.6}),
    # a stack's integrals, last rates (NaN before the first update), held setpoints and wrench
    "mellinger": ("crazyflie-f", {"flight_stack.kind": "mellinger"}),
    # the pid stack's PIDs (integrals, last measurements), its update count and held demands
    "pid": ("crazyflie-f", {"flight_stack.kind": "pid"}),
}


@pytest.mark.parametrize("name", QUICK)
def test_a_resumed_run_equals_the_uninterrupted_one_bit_for_bit(tmp_path, name):
    sc = _short(preset(name), 3.0)
    ref, resumed, k = _resumed(sc, tmp_path, 0.4 * sc.duration)
    assert 0 < k < round(sc.duration * sc.control_rate)
    assert _differences(ref, resumed) == []
    assert resumed.status == "completed" and len(resumed.times) == len(ref.times)


@pytest.mark.slow
@pytest.mark.parametrize("name", [p for p in PRESETS if p not in QUICK] + list(EXTRA))
def test_every_path_resumes_bit_for_bit(tmp_path, name):
    base, changes = EXTRA.get(name, (name, {}))
    sc = _short(override(preset(base), changes) if changes else preset(base))
    ref, resumed, k = _resumed(sc, tmp_path, 0.45 * sc.duration)
    assert _differences(ref, resumed) == [], name


class _Part:
    def __init__(self):
        self.a = np.zeros(3)


@dataclasses.dataclass(frozen=True)
class _Config:
    gain: float = 1.0


class _Loop:
    """A stand-in loop whose state changes shape during its run, as stages may."""

    def __init__(self):
        self.queue = collections.deque([np.zeros(2)])
        self.table = {"x": np.zeros(2), "gone": np.ones(2)}
        self.one, self.two = _Part(), _Part()
        self.cfg = _Config()
        self.lazy = None
        self.pair = (np.zeros(1), 0)
        self.rng = np.random.default_rng(1)

    def run(self):
        self.queue.append(np.full(2, 7.0))
        del self.table["gone"]
        self.two = self.one  # shared from now on
        self.one.a[:] = 5.0
        self.cfg = _Config(gain=2.0)
        self.lazy = _Part()
        self.lazy.a[:] = 3.0
        self.pair = (self.pair[0] + 1.0, 4)
        self.rng.random(5)


def test_the_walk_restores_state_that_changed_shape_during_the_run():
    """A grown queue, a removed key, an object shared from some tick on, a frozen configuration
    rebound, an object made on first use, a rebuilt tuple, a random stream: all as they were."""
    ran, fresh = _Loop(), _Loop()
    ran.run()
    ckpt.restore(fresh, ckpt.capture(ran))
    assert len(fresh.queue) == 2 and np.array_equal(fresh.queue[1], [7.0, 7.0])
    assert list(fresh.table) == ["x"]
    assert fresh.two is fresh.one and np.array_equal(fresh.one.a, [5.0] * 3)
    assert fresh.cfg == _Config(2.0)
    assert isinstance(fresh.lazy, _Part) and np.array_equal(fresh.lazy.a, [3.0] * 3)
    assert isinstance(fresh.pair, tuple) and fresh.pair[1] == 4 and fresh.pair[0][0] == 1.0
    assert fresh.rng.random() == ran.rng.random()


def test_a_generator_in_the_loop_is_refused_by_name():
    loop = _Loop()
    loop.stream = iter(range(3))
    with pytest.raises(Exception, match="stream is a range_iterator"):
        ckpt.capture(loop)


def test_a_checkpoint_is_refused_where_it_was_not_written_by_this_run(tmp_path):
    sc = _short(preset("thesis-f"), 1.0)
    first = sim.run(sc, stream=tmp_path / "a", checkpoint=1e-9)  # one at every record tick
    folder = Path(first.storage)
    (folder / CHECKPOINT).write_bytes(b"not a pickle")
    with pytest.raises(Exception, match="unreadable checkpoint"):
        sim.run(sc, resume=folder)
    assert (folder / PARTIAL).is_file() and (folder / STREAM_DIR / "times.npy").is_file()  # kept as it was


# --- `mjquad run --resume` after SIGKILL -------------------------------------------------------

RUN = ["thesis-f-realistic", "--duration", "8", "-q", "--checkpoint", "0.5"]  # 801 samples, ~4 s on 2 cores


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "full"
    p = _mjquad("run", *RUN, "--out", str(out))
    assert p.returncode == 0, p.stderr
    return Result.load(out)


def _rows(folder: Path) -> int:
    try:
        return np.load(folder / STREAM_DIR / "times.npy", mmap_mode="r").shape[0]
    except (OSError, ValueError):
        return -1


def _kill_at(out: Path, rows: int, stream: bool) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "mjquad", "run", *RUN, *(["--stream"] if stream else []),
                             "--out", str(out)], env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            left = list(out.parent.glob(f".{out.name}.*.tmp"))
            if left and (left[0] / PARTIAL).is_file() and _rows(left[0]) >= rows:
                break
            time.sleep(0.005)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=60)


def _kill_and_resume(tmp_path: Path, reference: Result, rows: int, stream: bool) -> None:
    out = tmp_path / "run"
    _kill_at(out, rows, stream)
    if (out / "summary.json").is_file():  # killed after the save: whole already, and --resume says so
        p = _mjquad("run", "--resume", str(out))
        assert p.returncode == 2 and "already a finished result" in p.stderr, p.stderr
    else:
        p = _mjquad("result", "check", str(out))
        assert p.returncode == 1 and "killed" in p.stdout, p.stdout
        p = _mjquad("run", "--resume", str(out), "-q")
        assert p.returncode == 0, p.stderr
    r = Result.load(out)
    assert _differences(reference, r) == []
    assert (out / STREAM_DIR).is_dir() == stream and not (out / CHECKPOINT).exists() and not (out / PARTIAL).exists()
    assert [p for p in tmp_path.glob(".run.*.tmp") if (p / PARTIAL).is_file()] == []


def test_run_resume_finishes_a_killed_run_to_the_uninterrupted_bits(tmp_path, reference):
    _kill_and_resume(tmp_path, reference, 500, stream=False)


@pytest.mark.slow
@pytest.mark.parametrize("stream", [True, False])
@pytest.mark.parametrize("rows", [0, 1, 50, 150, 300, 450, 600, 700, 780, 801])
def test_kills_at_ten_points_each_resume_to_the_uninterrupted_bits(tmp_path, reference, rows, stream):
    """From before the first sample and checkpoint to the last sample (801: during the final write)."""
    _kill_and_resume(tmp_path, reference, rows, stream)


_CUT_SAVE = """
import os, signal, sys
from pathlib import Path
from mjquad.cli import run as run_cli
from mjquad.scenario.presets import preset
real = Path.write_text
def cut(path, text, *args, **kwargs):
    if path.name in ("scenario.toml", ".scenario.toml.part"):  # the save's write (the run's is .scenario.toml.tmp)
        real(path, text[: len(text) // 2], *args, **kwargs)
        os.kill(os.getpid(), signal.SIGKILL)
    return real(path, text, *args, **kwargs)
Path.write_text = cut
run_cli.execute(preset("thesis-f"), Path(sys.argv[1]), force=False, progress=False, stream=True)
"""


def test_a_save_killed_while_writing_the_scenario_leaves_a_folder_that_resumes(tmp_path):
    """A streamed run saves into the folder it streamed into, rewriting the scenario.toml that a
    resume reads; a SIGKILL half way through that write must leave the whole file there."""
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-c", _CUT_SAVE, str(out)], env=ENV, capture_output=True, text=True, timeout=300)
    assert p.returncode == -signal.SIGKILL, p.stderr
    left = list(tmp_path.glob(".run.*.tmp"))
    assert len(left) == 1 and (left[0] / PARTIAL).is_file() and not out.exists()
    p = _mjquad("run", "--resume", str(out), "-q")
    assert p.returncode == 0, p.stderr
    assert Result.load(out).summary()["status"] == "completed"


_KILL_AT_RENAME = """
import os, signal, sys
from pathlib import Path
from mjquad.cli import run as run_cli
from mjquad.core import result
from mjquad.scenario.presets import preset
result._swap_into_place = lambda new, out: os.kill(os.getpid(), signal.SIGKILL)
run_cli.execute(preset("thesis-f"), Path(sys.argv[1]), force=False, progress=False, stream=sys.argv[2] == "stream")
"""


@pytest.mark.parametrize("stream", [True, False])
def test_a_save_killed_just_before_its_rename_is_kept_and_moved_into_place(tmp_path, stream):
    """The rename is a save's last step: a SIGKILL just before it leaves the whole result in a
    hidden folder, which check names, clean keeps, and --resume (or recover) renames into place."""
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-c", _KILL_AT_RENAME, str(out), "stream" if stream else "pack"], env=ENV,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == -signal.SIGKILL and not out.exists(), p.stderr
    assert [q for q in tmp_path.glob(".run.*.tmp") if (q / PARTIAL).is_file()] == []  # no killed run left
    p = _mjquad("result", "check", str(out))
    assert p.returncode == 1 and "a whole saved result, its save killed before the rename" in p.stdout, p.stdout
    p = _mjquad("result", "clean", str(out))
    assert p.returncode == 0 and "kept" in p.stdout and list(tmp_path.glob(".run.*.tmp")), p.stdout
    p = _mjquad("run", "--resume", str(out), "-q")
    assert p.returncode == 0, p.stderr
    r = Result.load(out)
    assert r.status == "completed" and r.times.size == 12001 and (out / "scenario.toml").is_file()
    assert (out / STREAM_DIR).is_dir() == stream and (out / "trajectory.npz").is_file() != stream
    assert not (out / PARTIAL).exists() and not (out / CHECKPOINT).exists()
    assert [q for q in tmp_path.glob(".run.*.tmp") if (q / PARTIAL).is_file() or (q / "summary.json").is_file()] == []


def test_resume_refuses_what_it_cannot_finish(tmp_path):
    p = _mjquad("run", "--resume", str(tmp_path / "none"))
    assert p.returncode == 2 and "no killed run to resume" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    p = _mjquad("run", "thesis-f", "--resume", str(tmp_path / "none"))
    assert p.returncode == 2 and "cannot be given with it" in p.stderr, p.stderr
    p = _mjquad("run", "--resume", str(tmp_path / "none"), "--delay", "0.3")
    assert p.returncode == 2 and "--delay" in p.stderr, p.stderr
    for bad in ("-1", "nan", "1e9", "x"):
        p = _mjquad("run", "thesis-f", "--checkpoint", bad, "--out", str(tmp_path / "c"))
        assert p.returncode == 2 and f"--checkpoint {bad!r}" in p.stderr and not (tmp_path / "c").exists(), p.stderr


_RESUME_IN_A_NEW_PROCESS = """
import dataclasses, sys
from pathlib import Path
import numpy as np
from mjquad.scenario.config import preset
from mjquad.sim import loop as sim
r = sim.run(dataclasses.replace(preset("thesis-f-realistic"), duration=3.0), resume=Path(sys.argv[1]))
np.savez(sys.argv[2], states=r.states, status=np.array(r.status))
"""


def test_a_compiled_run_resumes_in_a_new_process(tmp_path):
    """A checkpoint carries no address of this process: the compiled tick's guarded mj_step is
    jitted afresh in the resuming process (a kept address there was a jump into nothing)."""
    sc = _short(preset("thesis-f-realistic"), 3.0)
    first, _ = _checkpointed(sc, tmp_path, 1.2)
    assert sim._Loop(sim.resolve(sc), None).fused is not None  # compiled
    ref = sim.run(sc)
    p = subprocess.run([sys.executable, "-c", _RESUME_IN_A_NEW_PROCESS, str(first.storage), str(tmp_path / "r.npz")],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, (p.returncode, p.stderr[-2000:])
    got = np.load(tmp_path / "r.npz")
    assert str(got["status"]) == "completed"
    np.testing.assert_array_equal(got["states"], ref.states)
