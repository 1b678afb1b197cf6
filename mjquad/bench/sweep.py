"""Sweep benchmarks: the parent's memory over many cheap runs, and the 256-run Monte Carlo of thesis-f.

``memory``: a sweep of ``runs`` short thesis-f runs on local processes while a thread samples the
parent's resident memory (psutil) every 0.1 s; the goal is growth under 200 MB over 1,000 runs.
``montecarlo``: the sweep of ``scripts/sweep-montecarlo-f.toml`` (256 runs of 120 s, random delays)
timed end to end, with bare ``mj_step`` of the thesis-f fleet on this machine as its baseline
(wall seconds per simulated second, one core), measured in the same call, before and after the sweep.
"""

from __future__ import annotations

import statistics
import tempfile
import threading
import time
from pathlib import Path

MB = 1 << 20
# The runs of scripts/sweep-montecarlo-f.toml (tests/test_sweep.py checks that they are the same).
MONTE_CARLO = {
    "base": "thesis-f", "draw_seed": 0,
    "set": {"network.delay.model": "random", "network.delay.bound": 0.1, "integrator": "Euler"},
    "grid": {"seed": {"range": [0, 256]}},
    "draws": {"network.delay.tau": {"uniform": [0.3, 0.7]}},
}


class _RssSampler:
    """The process's resident memory every ``period`` seconds in a thread, as (time, bytes)."""

    def __init__(self, period: float = 0.1):
        import psutil  # installed with distributed

        self.proc = psutil.Process()
        self.period = period
        self.samples: list[tuple[float, int]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            self.samples.append((time.perf_counter(), self.proc.memory_info().rss))
            self._stop.wait(self.period)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.samples.append((time.perf_counter(), self.proc.memory_info().rss))
        return False


def memory(runs: int = 1000, duration: float = 0.1, workers: int | None = None) -> dict:
    """Resident memory of the sweep's parent process over ``runs`` thesis-f runs of ``duration`` s."""
    from mjquad.sweep import grid, runner

    s = grid.from_dict({"base": "thesis-f", "set": {"duration": duration}, "grid": {"seed": {"range": [0, runs]}}})
    with tempfile.TemporaryDirectory(prefix="mjquad-bench-sweep-") as tmp:
        t0 = time.perf_counter()
        with _RssSampler() as rss:
            out = runner.run(s, Path(tmp) / "sweep", workers=workers)
        wall = time.perf_counter() - t0
    t = [a for a, _ in rss.samples]
    b = [v for _, v in rss.samples]

    def at(frac: float) -> float:  # the RSS sampled at this fraction of the sweep's wall time [MB]
        return b[next(i for i, ti in enumerate(t) if ti >= t[0] + frac * (t[-1] - t[0]))] / MB

    return {
        "base": "thesis-f", "runs": runs, "run_duration_s": duration, "statuses": out.statuses, "wall_s": wall, "runs_per_s": runs / wall,
        "parent_rss_start_mb": b[0] / MB, "parent_rss_peak_mb": max(b) / MB, "parent_rss_end_mb": b[-1] / MB,
        "parent_rss_growth_mb": (max(b) - b[0]) / MB,
        # flat means: no growth from a quarter of the way (pyarrow's writer loaded) to the end
        "parent_rss_mb_at": {f"{q:.0%}": at(q) for q in (0.1, 0.25, 0.5, 0.75, 1.0)},
        "parent_rss_growth_after_first_25pct_mb": (max(b) / MB - at(0.25)),
        "goal_growth_mb": 200.0,
    }


def bare_mj_step_per_sim_s(repeats: int = 3, sim_seconds: float = 5.0, integrator: str = "RK4",
                           base: str = "thesis-f") -> tuple[float, float]:
    """(wall, CPU) seconds of bare ``mj_step`` per simulated second of the preset ``base``'s fleet
    (its compiled model: rotors, lag, contacts; holding hover from its keyframe), medians."""
    from mjquad.bench.sim import hover_steps
    from mjquad.scenario import config as S

    sc = S.override(S.preset(base), {"duration": sim_seconds, "integrator": integrator})
    bare = hover_steps(sc, int(round(sim_seconds * sc.physics_rate)))
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        bare()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall) / sim_seconds, statistics.median(cpu) / sim_seconds


def _cpu_seconds() -> float:
    """CPU seconds of this process and of its finished children (the sweep's worker processes)."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def montecarlo(workers: int | None = None, runs: int = 256,
               duration: float | None = None, base: str = "thesis-f") -> dict:
    """The Monte Carlo of thesis-f (``runs`` of 120 s; 256: the sweep file's), end to end;
    ``duration`` [s]: shorter runs (a sample whose CPU seconds per simulated second scale up);
    ``base``: another preset drawn the same way, with its own integrator (thesis-f's file flies Euler).

    Besides the wall time, the CPU seconds of every process of the sweep: on a shared machine the
    wall time measures the other users too, and CPU / workers is the wall time the same work takes
    on that many idle cores (perfect sharing assumed: an estimate, labelled as one)."""
    from mjquad.sweep import executors, grid, runner

    spec = dict(MONTE_CARLO, base=base, grid={"seed": {"range": [0, runs]}})
    if base != MONTE_CARLO["base"]:
        spec["set"] = {k: v for k, v in spec["set"].items() if k != "integrator"}
    if duration is not None:
        spec["set"] = {**spec["set"], "duration": duration}
    s = grid.from_dict(spec)
    integrator = s.points[0].scenario.integrator
    # the baseline sampled before and after the sweep (one sample cannot tell a busy machine from a
    # slow loop): the mean of the two medians, each side's reported
    before = bare_mj_step_per_sim_s(integrator=integrator, base=base)
    rk4_wall, _ = bare_mj_step_per_sim_s(base=base) if integrator != "RK4" else before
    workers = workers or executors.default_workers()
    with tempfile.TemporaryDirectory(prefix="mjquad-bench-mc-") as tmp:
        t0, c0 = time.perf_counter(), _cpu_seconds()
        out = runner.run(s, Path(tmp) / "sweep", workers=workers)
        wall, cpu = time.perf_counter() - t0, _cpu_seconds() - c0
    after = bare_mj_step_per_sim_s(integrator=integrator, base=base)
    bare_wall, bare_cpu = (0.5 * (a + b) for a, b in zip(before, after))
    sim_s = runs * s.points[0].scenario.duration
    return {
        "runs": runs, "run_duration_s": s.points[0].scenario.duration, "statuses": out.statuses,
        "workers": workers,
        "wall_s": wall, "goal_wall_s_for_256": 300.0, "wall_per_run_s": wall / runs,
        "cpu_s": cpu, "cpu_per_run_s": cpu / runs, "idle_wall_estimate_s": cpu / workers,
        "idle_wall_estimate_for_256_runs_of_120_s": cpu / workers * (256 * 120.0) / sim_s,
        "integrator": integrator, "bare_mj_step_wall_per_sim_s": bare_wall, "bare_mj_step_cpu_per_sim_s": bare_cpu,
        "bare_rk4_mj_step_wall_per_sim_s": rk4_wall,
        "bare_mj_step_wall_per_sim_s_before_after": [before[0], after[0]],
        "wall_over_bare_wall_before_after": [wall * workers / sim_s / before[0], wall * workers / sim_s / after[0]],
        "wall_per_sim_s_over_bare_wall": wall * workers / sim_s / bare_wall,
        "cpu_per_sim_s_over_bare_cpu": cpu / sim_s / bare_cpu,
    }


def bench(runs: int = 1000, duration: float = 0.1) -> dict:
    """``mjquad bench --only sweep``: the parent's memory over ``runs`` cheap runs."""
    return {"memory": memory(runs, duration)}
