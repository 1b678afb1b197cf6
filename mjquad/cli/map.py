"""``mjquad map MAP.toml --out DIR``: a 2-D robustness map (heat maps, exact margin) on the sweep runner.

The map file (see :mod:`mjquad.sweep.maps`) is read and every point validated before any run
starts; the runs go to ``DIR/runs.parquet`` through :func:`mjquad.sweep.runner.run` (resumable:
the same command again skips the finished runs and only redraws), then ``DIR/map.json`` and
``DIR/map.png`` are written. ``mjquad map --report DIR [DIR ...] --out REPORT.md`` tests each
map's ``[claim]`` on its rows (:mod:`mjquad.sweep.claims`). Exit codes: 0 done, 2 bad input,
130 interrupted (the finished runs are kept).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


def _summary(res) -> str:
    c = res.cells
    n = int(c.n.sum())
    conv = float((c.converged * c.n)[c.n > 0].sum() / n) if n else math.nan
    m = res.margin
    if m.kind == "constant":
        margin = f"exact margin {m.values[0]:.4g} s"
    elif m.kind == "per-row":
        margin = "exact margin per " + m.other + ": " + ", ".join("-" if v is None else f"{v:.3g}" for v in m.values) + " s"
    else:
        margin = m.note
    return (f"{c.n.size} cells ({len(res.x_values)} x {len(res.y_values)}), {res.runs} runs, "
            f"{conv:.0%} converged; {margin}")


def _report(a: argparse.Namespace) -> int:
    from mjquad.core.errors import ConfigError
    from mjquad.sweep import maps

    if a.map is not None:
        raise ConfigError("--report: takes map directories, not a map file; mjquad map --report DIR [DIR ...] --out REPORT.md")
    text = maps.report(a.report)
    out = Path(a.out)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(text)
    tmp.replace(out)
    print(f"report {out}")
    return 0


def cmd_map(a: argparse.Namespace) -> int:
    from mjquad.core.errors import ConfigError
    from mjquad.scenario.overrides import parse_assignment

    if a.report:
        return _report(a)
    if a.map is None:
        raise ConfigError("MAP.toml: missing; mjquad map MAP.toml --out DIR (or --report DIR ... --out REPORT.md)")
    from mjquad.cli.run import checkpoint_seconds
    from mjquad.sweep import mapplot, maps, runner

    checkpoint = checkpoint_seconds(a.checkpoint)  # refused before anything is printed or run
    extra = dict(parse_assignment(text) for text in a.set)
    spec = maps.load(a.map, extra_set=extra)
    sweep = spec.sweep
    if not a.replot:
        print(f"mjquad map: {len(sweep.points)} runs of {sweep.base_label}: {spec.y} x {spec.x}, {spec.repeats} a cell",
              file=sys.stderr)
        outcome = runner.run(sweep, a.out, workers=a.workers, scheduler=a.scheduler,
                             keep_trajectories=a.keep_trajectories, progress=True,
                             checkpoint=checkpoint, plugins=a.plugin)
        counts = ", ".join(f"{n} {s}" for s, n in sorted(outcome.statuses.items())) or "none"
        print(f"ran {outcome.ran} ({counts}); skipped {outcome.skipped} finished earlier; table {outcome.table}")
    elif not (Path(a.out) / "runs.parquet").exists():
        raise ConfigError(f"--replot: {str(a.out)!r} has no runs.parquet; run the map first (without --replot)")
    res = maps.summarise(spec, a.out)
    js, png = mapplot.write(res, a.out)
    print(_summary(res))
    print(f"map {js}, {png}")
    return 0


def register(sub) -> None:
    from mjquad.cli.sweep import add_run_options

    p = sub.add_parser(
        "map",
        help="a 2-D robustness map (fraction converged, median t_c, peak tilt; exact margin drawn) into DIR",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  mjquad map scripts/map-delay-loss-f.toml --out maps/dl\n"
        "  mjquad map --report maps/topology maps/ring maps/bound --out report.md\n"
        "map file: a sweep file (base, [set], [grid] of two axes) with [map] x = \"network.delay.tau\", "
        "y = \"network.loss.p\", repeats = 4;\n  optional [claim] kind = most-delay | decreasing-delay | insensitive",
    )
    p.add_argument("map", nargs="?", metavar="MAP.toml", help="the map file")
    p.add_argument("--out", required=True, metavar="DIR", help="the map's directory (an earlier one resumes); with --report: the markdown file")
    add_run_options(p)
    p.add_argument("--replot", action="store_true", help="only redraw map.json and map.png from DIR/runs.parquet")
    p.add_argument("--report", nargs="+", metavar="DIR", help="test each map directory's [claim]; write markdown to --out")
    p.set_defaults(func=cmd_map)
