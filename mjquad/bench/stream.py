"""Memory of a streamed long run (``mjquad bench --only stream``): ``mjquad run thesis-f --stream``
for ``duration`` simulated seconds recorded at ``record_rate`` in a child process, its peak
resident memory (the child's own ``ru_maxrss`` from ``os.wait4``: no dependency, no sampling)
against the goal, and whether ``mjquad plot`` draws the result (its peak memory too).

The default, 3600 s at 1 kHz (3.6 M control ticks and samples, ~1.7 GiB of samples on disk),
takes several minutes of wall time; ``--stream-duration`` shortens it. Not part of the tests.

Measured 2026-12-13 on the project's 2-core CPU machine, shared with three other developers'
test runs (so wall times are long; memory is what this measures), ``mjquad bench --only stream``:

==============================  ===========  ==========  ===========  ===============
run (samples)                   peak RSS     wall        on disk      ``mjquad plot``
==============================  ===========  ==========  ===========  ===============
3600 s x 1 kHz (3 600 001)      274.1 MB     566 s       2592 MB      205.0 MB
3600 s x 1 kHz, earlier code    297.0 MB     673 s       2592 MB      205.4 MB
3600 s x 1 kHz, earlier code    283.5 MB     953 s       2592 MB      1526.6 MB (*)
600 s x 1 kHz (600 001)         251.6 MB     224 s       432 MB       179.0 MB
==============================  ===========  ==========  ===========  ===============

The first row is this code. The rows below it ran before the summary gave the times array's pages
back after each block (the two differ by ~14 MB, by the machine's load alone). (*) Before
``result.take`` read strided rows in groups: fault-around had mapped most of the 1.4 GB states
file. Goal 300 MB (10^6 bytes): met, with ~26 MB to spare.

The in-memory recorder would have preallocated the same 2.59 GB for the 3600 s run. During the run
the resident memory is flat (~170 MB: Python, MuJoCo, dm_control, one 4096-row chunk); the peak
is the summary at the end, which holds the (T,) error series and the l2-norm's terms (8 bytes a
sample each) and metrics.min_separation's ~32 MB chunk, so it grows slowly with T.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GOAL_BYTES = 300 * 10**6  # peak resident memory of the streamed 3600 s x 1 kHz run


def _child(args: list[str], env: dict) -> tuple[int, int, float, str]:
    """(exit code, peak RSS [bytes], wall [s], stderr tail) of ``python -m mjquad ARGS``."""
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen([sys.executable, "-m", "mjquad", *args], stdout=subprocess.DEVNULL, stderr=err, env=env)
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage, not every child's
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        tail = err.read().decode(errors="replace")[-2000:]
    return proc.returncode, usage.ru_maxrss * 1024, time.perf_counter() - t0, tail  # ru_maxrss: KiB on Linux


def bench(duration: float = 3600.0, record_rate: float = 1000.0, keep: str | None = None) -> dict:
    """Run, measure and plot; ``keep``: write the result there (default a temporary directory, removed)."""
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    with tempfile.TemporaryDirectory(prefix="mjquad-bench-stream-") as tmp:
        out = Path(keep) if keep else Path(tmp) / "run"
        rc, rss, wall, tail = _child(["run", "thesis-f", "--stream", "--duration", f"{duration:g}", "--record-rate",
                                      f"{record_rate:g}", "--out", str(out), "--quiet", "--force"], env)
        report = {"scenario": "thesis-f", "duration_s": duration, "record_rate_hz": record_rate,
                  "run_exit_code": rc, "run_wall_s": wall, "run_peak_rss_mb": rss / 1e6, "goal_peak_rss_mb": GOAL_BYTES / 1e6,
                  "run_within_goal": rc == 0 and rss <= GOAL_BYTES}
        if rc != 0:
            report["run_stderr"] = tail.strip().splitlines()[-1:]
            return report
        summary = json.loads((out / "summary.json").read_text())
        files = sorted((out / "trajectory").glob("*.npy"))
        report.update(status=summary["status"], samples=int(round(summary["sim_time"] * record_rate)) + 1,
                      on_disk_mb=sum(f.stat().st_size for f in files) / 1e6, t_c=summary.get("t_c"))
        prc, prss, pwall, ptail = _child(["plot", str(out), "--out", str(Path(tmp) / "plots")], env)
        report.update(plot_exit_code=prc, plot_wall_s=pwall, plot_peak_rss_mb=prss / 1e6,
                      plots=len(list((Path(tmp) / "plots").glob("*.png"))) if prc == 0 else 0)
        if prc != 0:
            report["plot_stderr"] = ptail.strip().splitlines()[-1:]
    return report
