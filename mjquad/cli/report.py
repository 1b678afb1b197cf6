"""``mjquad report DIR``: one self-contained HTML page of a run, a sweep or a map (``DIR/report.html``).

A run's page embeds its video (``DIR/video.mp4`` when ``mjquad render`` wrote one, else rendered
for the page), its figures, summary, events timeline, channels and scenario file; a sweep's or a
map's embeds its maps and figures, the table of runs and its description files."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from mjquad.core.errors import ConfigError
from mjquad.core.result import is_result_dir

_EPILOG = """examples:
  mjquad report mjquad-out/thesis-f            # -> mjquad-out/thesis-f/report.html
  mjquad report runs/f --no-video --out f.html
  mjquad report maps/delay-loss-f              # a map: its heat maps and the runs table
The page needs nothing beside it: open it offline, attach it, publish it as a CI artifact."""


def _video_options(a: argparse.Namespace) -> dict:
    """The video options given, validated (RenderOptions' one-line errors) before any work."""
    from mjquad.viz import render

    opts = {k: v for k, v in (("width", a.width), ("height", a.height), ("speed", a.speed)) if v is not None}
    render.RenderOptions(**opts)
    return opts


def _run_page(d: Path, a: argparse.Namespace) -> str:
    from mjquad.viz import render, report

    mp4 = None
    if not a.no_video:
        existing = d / "video.mp4"
        opts = _video_options(a)
        if existing.is_file() and not opts:
            mp4 = existing.read_bytes()
        else:
            mp4 = render.video(d, **opts).data
    return report.run_page(d, video=mp4, video_width=a.width or 640)


def _sweep_page(d: Path) -> str:
    from mjquad.sweep import maps, table
    from mjquad.viz import report

    meta = json.loads((d / table.META).read_text())
    t = table.SweepTable(d, meta.get("columns") or {}).read()  # the compacted table and any parts (a sweep going on)
    columns = t.column_names
    rows = list(zip(*(t.column(c).to_pylist() for c in columns)))
    status = dict.fromkeys(("completed", "diverged", "collided", "failed", "interrupted"), 0)
    if "status" in columns:
        for s in (r[columns.index("status")] for r in rows):
            status[s] = status.get(s, 0) + 1
    kind = "map" if (d / maps.JSON_FILE).is_file() else "sweep"
    facts = {"folder": str(d.resolve()), "kind": kind, "runs": str(len(rows)),
             "base": str(meta.get("base", "")), "swept keys": ", ".join(meta.get("columns") or {}),
             **{f"status {k}": str(v) for k, v in status.items() if v}}
    figures = [(p.read_bytes(), p.stem) for p in sorted(d.glob("*.png"))]
    files = {p.name: p.read_text() for p in (d / table.META, d / maps.JSON_FILE) if p.is_file()}
    return report.sweep_page(f"{kind} {d.name}", facts, columns, rows, figures, files)


def cmd_report(a: argparse.Namespace) -> int:
    from mjquad.sweep import table
    from mjquad.viz import report

    d = Path(a.dir)
    _video_options(a)
    out = Path(a.out) if a.out else d / "report.html"
    if out.suffix.lower() not in (".html", ".htm") or out.is_dir():
        raise ConfigError(f"--out {str(out)!r}: expected an .html file name")
    if is_result_dir(d):
        text = _run_page(d, a)
    elif table.is_sweep_dir(d):
        text = _sweep_page(d)
    else:
        raise ConfigError(f"{str(d)!r}: not a result, sweep or map directory (expected summary.json or sweep.json in it)")
    print(report.write(text, out))
    return 0


def register(sub) -> None:
    p = sub.add_parser("report", help="one self-contained HTML page of a run, sweep or map (video, figures, events, table)",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=_EPILOG)
    p.add_argument("dir", metavar="DIR", help="a result, sweep or map directory")
    p.add_argument("--out", "-o", metavar="PATH", help="the page (default DIR/report.html)")
    p.add_argument("--no-video", action="store_true", help="a run's page without its video")
    p.add_argument("--width", type=int, metavar="PX", help="video width [px], even (default 640; rendered for the page)")
    p.add_argument("--height", type=int, metavar="PX", help="video height [px], even (default 360)")
    p.add_argument("--speed", type=float, metavar="X", help="simulated seconds per video second (default 8)")
    p.set_defaults(func=cmd_report)
