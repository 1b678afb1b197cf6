"""``mjquad reproduce``: regenerate the thesis's evidence into ``DIR/report.md`` (see reproduce.py)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from mjquad.core.errors import ConfigError
from mjquad.core.result import check_output_dir

EXAMPLES = """examples:
  mjquad reproduce --out report-quick --quick          # a few minutes on 2 cores
  mjquad reproduce --out report --workers 2            # the full report (MuJoCo, 1 kHz; under an hour)
exit codes: 0 written, 2 bad input (nothing written)."""


def is_report_dir(path: str | Path) -> bool:
    """True when ``path`` holds an earlier report (its ``report.json`` has the settings and tables)."""
    try:
        data = json.loads((Path(path) / "report.json").read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(data, dict) and {"settings", "tables"} <= set(data)


def cmd_reproduce(a: argparse.Namespace) -> int:
    from mjquad.thesis import reproduce

    if a.workers is not None and a.workers < 1:
        raise ConfigError(f"--workers = {a.workers}: expected an integer >= 1")
    # --force writes over an earlier report only: never into a directory of the user's own files.
    check_output_dir(a.out, a.force, accept=is_report_dir, kind="an mjquad report (report.json)")
    plant = a.plant or ("reference" if a.quick else "mujoco")
    settings = reproduce.Settings(quick=a.quick, plant=plant, workers=a.workers, progress=not a.quiet)
    t0 = time.perf_counter()
    path = reproduce.reproduce(a.out, settings)
    print(f"wrote {path} in {time.perf_counter() - t0:.0f} s ({settings.describe()})")
    return 0


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="regenerate the thesis's tables and figures into DIR/report.md",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXAMPLES)
    p.add_argument("--out", "-o", required=True, metavar="DIR", help="report directory (report.md, PNGs, report.json)")
    p.add_argument("--quick", action="store_true",
                   help="minutes, not an hour: reference plant at 100 Hz for chapter 5, coarse grids, short runs")
    p.add_argument("--plant", choices=("mujoco", "reference"), default=None,
                   help="plant of the chapter 5-6 runs (default: mujoco; reference with --quick); errata always MuJoCo")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="processes (default: all cores)")
    p.add_argument("--force", action="store_true", help="write over an earlier report in DIR (a DIR of other files is refused)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_reproduce)
