"""Where a sweep's runs execute: local processes (the default) or a Dask cluster.

The unit of work is a *batch*: a few runs sent to a worker together (cheap runs are batched so
the cost of a round trip is paid once per batch; a long run travels alone, so a finished run is
on disk within seconds of its end). :func:`run_batch` runs on the worker and returns one row of
measurements per run; a run that raises gives a row with status ``error`` and the exception's
one-line text, and the batch goes on. A worker runs its batch's runs one after another, each
``mjquad.run``'s own (the compiled tick: one core per worker process).

Local: a :class:`concurrent.futures.ProcessPoolExecutor` on spawned processes (a forked child
inherits the parent's solver state: DESIGN.md); the workers ignore SIGINT, so Ctrl-C reaches the
parent only, which terminates them and keeps what finished. A worker that dies (killed, out of
memory) breaks the pool: its unfinished batches go to a fresh pool, up to :data:`POOL_ATTEMPTS`.

Dask: ``distributed.Client(address)`` to a scheduler the user started (``dask scheduler``,
``dask worker ADDRESS``). Every batch is submitted with a unique key and ``pure=False`` (Dask
deduplicates identical pure calls) and ``retries``; the scheduler reruns the tasks of a worker
that dies on another worker. The workers need this mjquad and its dependencies installed, and
for ``--keep-trajectories`` a file system shared with the parent.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
import multiprocessing as mp
import os
import signal
import time
import uuid
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Callable

from mjquad.core.errors import ConfigError
from mjquad.scenario.config import Scenario, to_toml

POOL_ATTEMPTS = 3  # fresh local pools tried after a worker died, before its batches are recorded as errors
DASK_RETRIES = 3  # Dask reruns of a batch whose task raised (a dead worker's tasks are rerun by the scheduler)
CONNECT_TIMEOUT = 5.0  # s: an unreachable scheduler is reported within this (the command, started, within 10 s)
BATCH_STEPS = 20_000  # physics steps per batch (about a second of wall time): cheap runs travel together
MAX_BATCH = 32  # runs a batch, one at a time
_SUMMARY_KEYS = ("t_c", "l2_norm", "final_error", "max_tilt_deg", "min_separation", "status_time", "sim_time")


@dataclasses.dataclass(frozen=True)
class RunTask:
    """One run as sent to a worker (picklable)."""

    index: int
    hash: str
    scenario: Scenario
    keep_dir: str | None = None  # save the run's result directory under here (named by its hash)
    checkpoint_dir: str | None = None  # a long run streams here, checkpointed, and resumes after a kill
    checkpoint: float = 60.0  # s of wall time between its checkpoints


def batches(tasks: list[RunTask], workers: int) -> list[list[RunTask]]:
    """Tasks in grid order, grouped into the batches sent to the workers: about
    :data:`BATCH_STEPS` physics steps a batch (a long run travels alone) and a few batches per worker."""
    if not tasks:
        return []
    alone = [[t] for t in tasks if t.checkpoint_dir is not None]  # a long, checkpointed run travels alone
    tasks = [t for t in tasks if t.checkpoint_dir is None]
    if not tasks:
        return alone
    steps = max(1.0, max(t.scenario.duration * t.scenario.physics_rate for t in tasks))
    size = max(1, min(MAX_BATCH, int(BATCH_STEPS // steps), math.ceil(len(tasks) / (4 * max(1, workers)))))
    return alone + [tasks[i:i + size] for i in range(0, len(tasks), size)]


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def _row(task: RunTask, result, wall_time: float) -> dict:
    """The measurements of one finished run (a row without its swept keys)."""
    s = result.summary()
    row = {k: s.get(k) for k in _SUMMARY_KEYS}
    row.update(status=result.status, seed=task.scenario.seed, scenario_hash=task.hash, error=None, wall_time=wall_time)
    if task.keep_dir is not None:
        result.meta["_files"] = {"scenario.toml": to_toml(task.scenario)}
        result.save(Path(task.keep_dir) / task.hash[:16], force=True)
    return row


def _run_one(task: RunTask) -> dict:
    """One run alone; a run that raises is a row with status ``error`` and the exception's text."""
    from mjquad.sim import loop

    t0 = time.perf_counter()
    try:
        if task.checkpoint_dir is None:
            return _row(task, loop.run(task.scenario), time.perf_counter() - t0)
        return _checkpointed(task, t0)
    except Exception as exc:  # the run's failure is its row's; the sweep goes on
        return {**error_rows([task], _one_line(exc))[0], "wall_time": time.perf_counter() - t0}


def _checkpointed(task: RunTask, t0: float) -> dict:
    """A long run streamed into ``checkpoint_dir/<hash16>``'s hidden sibling and checkpointed:
    the newest folder a killed worker left for this run is resumed from its checkpoint (the same
    result as uninterrupted), the others removed; the folder goes once the row is made."""
    import shutil

    from mjquad.core.result import PARTIAL
    from mjquad.sim import loop

    target = Path(task.checkpoint_dir) / task.hash[:16]
    left = sorted((p for p in target.parent.glob(f".{target.name}.*.tmp") if (p / PARTIAL).is_file()
                   and not _writing(p / PARTIAL)), key=lambda p: p.stat().st_mtime)
    for old in left[:-1]:
        shutil.rmtree(old, ignore_errors=True)
    result = None
    try:
        if left:
            try:
                result = loop.run(task.scenario, resume=left[-1], checkpoint=task.checkpoint)
            except ConfigError:  # a checkpoint this mjquad cannot restore: the run starts over
                shutil.rmtree(left[-1], ignore_errors=True)
        if result is None:
            result = loop.run(task.scenario, stream=target, checkpoint=task.checkpoint)
    except Exception:  # an error row is final: nothing of this run is resumed later
        for p in left:
            shutil.rmtree(p, ignore_errors=True)
        raise
    try:
        return _row(task, result, time.perf_counter() - t0)
    finally:
        shutil.rmtree(result.storage, ignore_errors=True)


def _writing(partial: Path) -> bool:
    """Whether a live process (or one this host cannot see) may still write ``partial``'s folder."""
    import json

    from mjquad.core.result import writer_alive

    try:
        return writer_alive(json.loads(partial.read_text())) is not False
    except (OSError, ValueError, AttributeError):
        return True


def run_batch(tasks: list[RunTask]) -> list[dict]:
    """Run a batch on this worker, one run at a time; one row per task, in order."""
    from mjquad.viz.render import choose_gl_backend

    choose_gl_backend()  # a worker is an entry point: headless before mujoco is imported
    return [_run_one(t) for t in tasks]


def error_rows(tasks: list[RunTask], why: str) -> list[dict]:
    """Rows for runs that raised or never returned (their worker kept dying)."""
    return [{"status": "error", "seed": t.scenario.seed, "scenario_hash": t.hash, "error": why} for t in tasks]


Done = Callable[[list[RunTask], list[dict]], None]


# --------------------------------------------------------------------------- local processes
def _worker_start(plugins: tuple = ()) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    from mjquad.core import plugins as plug

    plug.load_all(plugins)  # before any task is unpickled: its scenario may hold a plug-in's classes


def _terminate(pool: cf.ProcessPoolExecutor) -> None:
    """Stop a pool now: cancel what is queued, terminate the workers (their runs are dropped)."""
    procs = list(getattr(pool, "_processes", {}).values())  # no public way before Python 3.14
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:
        p.join(5)


def run_local(work: list[list[RunTask]], workers: int, on_done: Done, plugins: tuple = ()) -> None:
    """Run the batches on ``workers`` spawned processes, each importing ``plugins`` first;
    ``on_done(batch, rows)`` as each ends."""
    pending = dict(enumerate(work))
    ctx = mp.get_context("spawn")
    for _ in range(POOL_ATTEMPTS):
        if not pending:
            return
        pool = cf.ProcessPoolExecutor(max(1, min(workers, len(pending))), mp_context=ctx, initializer=_worker_start,
                                      initargs=(tuple(plugins),))
        try:
            futures = {pool.submit(run_batch, b): i for i, b in pending.items()}
            try:
                for fut in cf.as_completed(futures):
                    on_done(pending.pop(futures[fut]), fut.result())
            except BrokenProcessPool:  # a worker died: keep what returned, retry the rest on a fresh pool
                for fut, i in futures.items():
                    if i in pending and fut.done() and not fut.cancelled() and fut.exception() is None:
                        on_done(pending.pop(i), fut.result())
            pool.shutdown(wait=True)
        except BaseException:
            _terminate(pool)
            raise
    for i in sorted(pending):
        on_done(pending[i], error_rows(pending[i], f"a worker process died {POOL_ATTEMPTS} times running this batch"))


# --------------------------------------------------------------------------- Dask
def connect(address: str, timeout: float = CONNECT_TIMEOUT):
    """A ``distributed.Client`` of the scheduler at ``address``; ConfigError (one line) within
    ``timeout`` seconds when none answers.

    Two probes first, within the same deadline: a plain TCP connect (a closed port is refused at
    once; Dask's client would retry until its timeout), then Dask's ``identity`` call under
    ``asyncio.wait_for`` (a listener that never answers hangs ``Client()`` past its timeout:
    distributed 2026.11, seen here)."""
    if not isinstance(address, str) or "://" not in address and ":" not in address:
        raise ConfigError(f"--scheduler {address!r}: expected a scheduler address such as tcp://HOST:PORT")
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - a main dependency
        raise ConfigError("--scheduler: needs the 'distributed' package (pip install distributed)") from None
    deadline = time.monotonic() + timeout
    try:
        _probe_tcp(address, timeout)
        _probe_identity(address, max(0.5, deadline - time.monotonic()))
        return Client(address, timeout=f"{max(1.0, deadline - time.monotonic()):.3f}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise ConfigError(f"--scheduler {address!r}: no Dask scheduler answered within {timeout:g} s "
                          f"({_one_line(exc)[:200]}); start one with 'dask scheduler' and 'dask worker ADDRESS'") from None


def _probe_tcp(address: str, timeout: float) -> None:
    """A plain TCP connect to a ``tcp://HOST:PORT`` address (other transports: left to Dask)."""
    import socket

    scheme, _, rest = address.rpartition("://")
    host, _, port = rest.rpartition(":")
    if scheme not in ("", "tcp") or not host or not port.isdigit():
        return
    socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()


def _probe_identity(address: str, timeout: float) -> None:
    """Dask's ``identity`` call to the scheduler, given up after ``timeout`` seconds (TimeoutError).
    In a thread of its own, so a caller inside a running event loop (a notebook) can use it."""
    import asyncio
    import threading

    from distributed.core import rpc

    async def ask():
        r = rpc(address, timeout=timeout)
        try:
            return await r.identity()
        finally:
            await r.close_rpc()

    out: dict = {}

    def probe():
        try:
            out["identity"] = asyncio.run(asyncio.wait_for(ask(), timeout))
        except BaseException as exc:  # handed to the caller's thread
            out["error"] = exc

    t = threading.Thread(target=probe, daemon=True)
    t.start()
    t.join(timeout + 0.2)  # not waiting on the abandoned connection's clean-up (a daemon thread)
    if "identity" in out:
        return
    exc = out.get("error")
    if exc is None or isinstance(exc, asyncio.TimeoutError):
        raise TimeoutError(f"no answer to Dask's identity call in {timeout:.3g} s")
    if isinstance(exc, (OSError, TimeoutError, ValueError, TypeError)):
        raise exc
    raise OSError(_one_line(exc))


def run_dask(client, work: list[list[RunTask]], on_done: Done, retries: int = DASK_RETRIES,
             plugins: tuple = ()) -> None:
    """Run the batches on the cluster behind ``client`` (every worker importing ``plugins`` first);
    ``on_done(batch, rows)`` as each ends."""
    from distributed import as_completed

    if plugins:
        from mjquad.sweep.dask_plugins import PluginsOnWorkers

        client.register_plugin(PluginsOnWorkers(plugins))

    futures = {}
    for i, b in enumerate(work):
        key = f"mjquad-sweep-{b[0].hash[:12]}-{uuid.uuid4().hex}"  # unique: seeded runs are never deduplicated
        futures[client.submit(run_batch, b, key=key, pure=False, retries=retries)] = i
    try:
        for fut in as_completed(list(futures), loop=client.loop):
            i = futures.pop(fut)
            try:
                rows = fut.result()
            except Exception as exc:  # KilledWorker: the batch took down workers too often
                rows = error_rows(work[i], f"on the cluster: {_one_line(exc)}"[:500])
            fut.release()
            on_done(work[i], rows)
    except BaseException:
        client.cancel(list(futures))
        raise


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)
