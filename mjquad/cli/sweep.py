"""``mjquad sweep SWEEP.toml --out DIR``: a grid of runs into ``DIR/runs.parquet``, resumable.

The sweep file (see :mod:`mjquad.sweep.grid`) is read and every point validated before any run
starts; a bad key or value, an empty grid, a directory that is not a sweep's, or a scheduler that
does not answer within 10 s gives one line and exit code 2. Running the same command again after
an interruption skips the runs already in the table. Exit codes: 0 done, 2 bad input, 130
interrupted (the finished runs are kept).
"""

from __future__ import annotations

import argparse
import sys


def cmd_sweep(a: argparse.Namespace) -> int:
    from mjquad.cli.run import checkpoint_seconds
    from mjquad.scenario.overrides import parse_assignment
    from mjquad.sweep import grid, runner

    checkpoint = checkpoint_seconds(a.checkpoint)  # refused before anything is printed or run
    extra = dict(parse_assignment(text) for text in a.set)
    sweep = grid.load(a.sweep, extra_set=extra)
    if a.plot:
        from mjquad.sweep import plot  # a bad plot key is refused before the runs, too

        plot.check(sweep)
    print(f"mjquad sweep: {len(sweep.points)} runs of {sweep.base_label} over {', '.join(sweep.keys)}", file=sys.stderr)
    outcome = runner.run(sweep, a.out, workers=a.workers, scheduler=a.scheduler,
                         keep_trajectories=a.keep_trajectories, progress=True,
                         checkpoint=checkpoint, plugins=a.plugin)
    counts = ", ".join(f"{n} {s}" for s, n in sorted(outcome.statuses.items())) or "none"
    print(f"ran {outcome.ran} ({counts}); skipped {outcome.skipped} finished earlier; table {outcome.table}")
    if a.plot:
        print(f"plot {plot.plot_dir(sweep, a.out)}")
    return 0


def whole_number(text: str) -> int:
    """argparse type: an integer >= 1 (workers, runs)."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected an integer >= 1")
    return n


def add_run_options(p) -> None:
    """Where and how a sweep's runs go (``mjquad sweep`` and ``mjquad map``)."""
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=whole_number, metavar="N", help="local processes (default: every core)")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="a Dask scheduler's address (dask scheduler)")
    p.add_argument("--keep-trajectories", action="store_true", help="also write each run's result to DIR/runs/<hash>/")
    p.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                   help="import MODULE (a module name, or a .py file) first, here and in every worker: the controllers, delay and loss models, "
                   "vehicles or plants it registers are known by name (repeatable)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="set a scenario key in every run, after the file's [set] (repeatable)")
    p.add_argument("--checkpoint", default="60", metavar="SECONDS",
                   help="a run expected to take longer than SECONDS of wall time checkpoints that often into "
                   "DIR/.checkpoints, and the next start of a killed sweep resumes it from there (default 60; 0: none)")


def register(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a grid of scenarios (local processes or a Dask cluster) into DIR/runs.parquet; resumable",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  mjquad sweep scripts/sweep-5.4.2.toml --out sweeps/542 --plot\n"
        "  mjquad sweep scripts/sweep-5.4.2.toml --out sweeps/542 --set plant=reference --set control_rate=100 "
        "--set physics_rate=100\n"
        "  dask scheduler --port 8786 & dask worker tcp://127.0.0.1:8786 &\n"
        "  mjquad sweep scripts/sweep-montecarlo-f.toml --out sweeps/mc --scheduler tcp://127.0.0.1:8786\n"
        "sweep file: base = \"thesis-f\"; [set] fixed keys; [grid] \"network.delay.tau\" = [0.5, 1.0], "
        "seed = { range = [0, 16] };\n  [draws] \"network.delay.tau\" = { uniform = [0.3, 0.7] } (one per run); "
        "[plot] x = \"network.delay.tau\"",
    )
    p.add_argument("sweep", metavar="SWEEP.toml", help="the sweep file")
    p.add_argument("--out", required=True, metavar="DIR", help="the sweep's directory (an earlier one resumes)")
    add_run_options(p)
    p.add_argument("--plot", action="store_true",
                   help="write DIR/sweep.png: t_c and status against the swept delay, exact margin drawn in")
    p.set_defaults(func=cmd_sweep)
