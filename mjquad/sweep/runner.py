"""One sweep, start to end: refuse bad input first, skip finished runs, record rows as they come.

Order of work: the sweep file is parsed and every point resolved (:mod:`mjquad.sweep.grid`), the
output directory checked, the scheduler (if any) reached: only then does a run start. Each
finished batch becomes a Parquet part at once; the table is compacted when the sweep ends,
normally or by Ctrl-C. Running the same command again skips every scenario hash in the table.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from mjquad.core.errors import ConfigError
from mjquad.core.progress import Progress
from mjquad.core.result import check_output_dir
from mjquad.sweep import executors as ex
from mjquad.sweep.grid import Sweep, column_value
from mjquad.sweep.table import SweepTable, is_sweep_dir

KEEP = "runs"  # DIR/runs/<hash16>/: each run's result directory with --keep-trajectories
CHECKPOINTS = ".checkpoints"  # DIR/.checkpoints/: the long runs' streaming folders, until their rows are in
CHECKPOINT_S = 60.0  # s: a run expected to take longer checkpoints this often, and resumes after a kill


@dataclasses.dataclass(frozen=True)
class Outcome:
    """What a sweep did: rows written now, skipped (finished earlier), and the table's path."""

    table: Path
    ran: int
    skipped: int
    statuses: dict  # status -> count over the rows written now


def _check_out(out: Path) -> None:
    # an empty folder, or an earlier sweep's (resumed there); never a folder of the user's own files
    check_output_dir(out, force=True, accept=is_sweep_dir, kind="an mjquad sweep")


def run(sweep: Sweep, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
        keep_trajectories: bool = False, progress: bool = False, client=None,
        checkpoint: float = CHECKPOINT_S, plugins=()) -> Outcome:
    """Run every point of ``sweep`` not yet in ``out``'s table, on local processes (``workers``,
    default every core) or the Dask scheduler at ``scheduler`` (or a ready ``client``).
    ``checkpoint``: a run whose
    pre-flight estimate is over this many seconds of wall time streams into ``out/.checkpoints``
    and checkpoints that often; a killed sweep's next start resumes it there (0: none).
    ``plugins``: modules (names or ``.py`` files, :mod:`mjquad.core.plugins`) every worker imports
    before its first run, so that the names they register resolve there (on a cluster, each must be
    importable, or the file present, on the workers' machines)."""
    out = Path(out)
    plugins = tuple(plugins or ())
    if isinstance(checkpoint, bool) or not isinstance(checkpoint, (int, float)) or not 0 <= checkpoint <= 86400:
        raise ConfigError(f"--checkpoint {checkpoint!r}: expected seconds of wall time in [0, 86400] (0: none)")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"--workers = {workers!r}: expected an integer >= 1")
    if scheduler is not None and workers is not None:
        raise ConfigError("--workers and --scheduler: give one (the cluster's workers are its own)")
    _check_out(out)
    own_client = client is None and scheduler is not None
    if own_client:
        client = ex.connect(scheduler)  # unreachable: a ConfigError here, before anything is written
    try:
        return _run(sweep, out, workers or ex.default_workers(), client, keep_trajectories, progress,
                    float(checkpoint), plugins)
    finally:
        if own_client:
            client.close()


def _long(scenario, checkpoint: float) -> bool:
    """Whether the pre-flight's wall-time estimate of a run is over ``checkpoint`` seconds."""
    from mjquad.sim import preflight  # pure: no physics in the parent

    return checkpoint > 0 and preflight.estimate(scenario).wall_s > checkpoint


def _run(sweep: Sweep, out: Path, workers: int, client, keep: bool, progress: bool,
         checkpoint: float, plugins: tuple = ()) -> Outcome:
    kinds = sweep.column_kinds()
    table = SweepTable(out, kinds)
    table.prepare(sweep.base_label)
    done = table.done_hashes()
    keep_dir = str((out / KEEP).resolve()) if keep else None
    ck_dir = str((out / CHECKPOINTS).resolve())
    tasks = [ex.RunTask(p.index, p.hash, p.scenario, keep_dir, ck_dir if _long(p.scenario, checkpoint) else None,
                        checkpoint) for p in sweep.points if p.hash not in done]
    keys = {p.index: {k: column_value(kinds[k], v) for k, v in p.values} for p in sweep.points}
    statuses: dict[str, int] = {}
    with Progress(len(tasks), "sweep", " runs", force=progress, rate=True) as bar:
        def on_done(batch, rows):
            # a run stopped by a signal is not a finished run: it stays to do on the next resume
            kept = [{"index": t.index, **keys[t.index], **r} for t, r in zip(batch, rows) if r["status"] != "interrupted"]
            if kept:
                table.append(kept)
            for r in kept:
                statuses[r["status"]] = statuses.get(r["status"], 0) + 1
            bar.update(bar.done + len(batch))

        work = ex.batches(tasks, workers if client is None else _cluster_threads(client))
        try:
            if client is None:
                ex.run_local(work, workers, on_done, plugins)
            else:
                ex.run_dask(client, work, on_done, plugins=plugins)
        finally:
            path = table.compact()  # interrupted or not: what finished is in runs.parquet
    return Outcome(path, sum(statuses.values()), len(sweep.points) - len(tasks), statuses)


def _cluster_threads(client) -> int:
    try:
        return max(1, sum(client.nthreads().values()))
    except Exception:  # a scheduler without workers yet: batches as for one
        return 1
