"""``mjquad render`` (video or still of a saved result) and ``mjquad plot`` (its figures).

A streamed result (``mjquad run --stream``) is memory-mapped, never loaded whole: a video reads
the samples of its frames and trails, a plot at most ``plots.MAX_POINTS`` samples per line."""

from __future__ import annotations

import argparse
from pathlib import Path

from mjquad.core.errors import ConfigError
from mjquad.core.result import Result

_RENDER_EPILOG = """examples:
  mjquad render mjquad-out/thesis-f                      # -> mjquad-out/thesis-f/video.mp4
  mjquad render runs/f --out f.mp4 --width 1280 --height 720 --speed 4
  mjquad render runs/f --frame 20 --out f-20s.png        # one still at t = 20 s
cameras: fleet (tracks the whole fleet, default), workspace (fixed), track (centre of mass).
The GL backend is EGL on the CPU unless MUJOCO_GL is set (e.g. MUJOCO_GL=osmesa)."""


def _options(a: argparse.Namespace) -> dict:
    """RenderOptions fields given on the command line (the rest keep their defaults)."""
    keys = ("width", "height", "fps", "speed", "camera", "trail", "start", "end", "chase")
    opts = {k: getattr(a, k) for k in keys if getattr(a, k) is not None}
    if a.no_overlay:
        opts["overlay"] = False
    if a.no_links:
        opts["links"] = False
    return opts


def _check_out(out: Path, suffix: str, what: str) -> None:
    """--out names a file of the kind written (``.mp4`` / ``.png``): an existing one of that kind is
    replaced, never a directory or a file of another kind (a typo must not overwrite a document)."""
    if out.suffix.lower() != suffix:
        raise ConfigError(f"--out {str(out)!r}: expected a {suffix} file name for {what}")
    if out.is_dir():
        raise ConfigError(f"--out {str(out)!r}: is a directory; expected a {suffix} file name for {what}")


def cmd_render(a: argparse.Namespace) -> int:
    from mjquad.viz import render

    result = Result.load(a.result)
    opts = _options(a)
    if a.frame is not None:
        out = Path(a.out) if a.out else Path(a.result) / f"frame_{a.frame:g}s.png"
        _check_out(out, ".png", "a PNG still")
        path = render.render_still(result, a.frame, out, **opts)
    else:
        out = Path(a.out) if a.out else Path(a.result) / "video.mp4"
        _check_out(out, ".mp4", "an H.264 video")
        path = render.render_video(result, out, progress=not a.quiet, **opts)
    print(path)
    return 0


def cmd_plot(a: argparse.Namespace) -> int:
    from mjquad.viz import plots

    result = Result.load(a.result)
    out = Path(a.out) if a.out else Path(a.result) / "plots"
    for path in plots.plot_all(result, out):
        print(path)
    return 0


def register(sub) -> None:
    p = sub.add_parser("render", help="replay a saved result into an H.264 video (or a PNG still with --frame)",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=_RENDER_EPILOG)
    p.add_argument("result", metavar="RESULT_DIR", help="a result directory (summary.json + trajectory.npz, or trajectory/ of a streamed run)")
    p.add_argument("--out", "-o", metavar="PATH", help="video .mp4 (default RESULT_DIR/video.mp4) or, with --frame, .png")
    p.add_argument("--frame", type=float, metavar="T", help="write one still at simulated time T [s] instead of a video")
    p.add_argument("--width", type=int, metavar="PX", help="frame width [px], even (default 640)")
    p.add_argument("--height", type=int, metavar="PX", help="frame height [px], even (default 360)")
    p.add_argument("--fps", type=float, help="video frames per second (default 30)")
    p.add_argument("--speed", type=float, metavar="X", help="simulated seconds per video second (default 8)")
    p.add_argument("--camera", metavar="NAME", help="fleet (default), workspace or track")
    p.add_argument("--trail", type=float, metavar="S", help="trail length [s of simulated time] (default 8; 0: off)")
    p.add_argument("--start", type=float, metavar="S", help="first simulated instant to replay [s]")
    p.add_argument("--end", type=float, metavar="S", help="last simulated instant to replay [s]")
    p.add_argument("--chase", type=int, metavar="AGENT", help="an inset chase view of this agent (0 = leader): the vehicle itself")
    p.add_argument("--no-overlay", action="store_true", help="no time / error / delay text")
    p.add_argument("--no-links", action="store_true", help="do not draw the communication links")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_render)

    q = sub.add_parser("plot", help="write the thesis figures of a saved result as PNGs",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example:\n  mjquad plot mjquad-out/thesis-f            # -> mjquad-out/thesis-f/plots/*.png")
    q.add_argument("result", metavar="RESULT_DIR", help="a result directory (summary.json + trajectory.npz, or trajectory/ of a streamed run)")
    q.add_argument("--out", "-o", metavar="DIR", help="output directory (default RESULT_DIR/plots)")
    q.set_defaults(func=cmd_plot)
