"""``mjquad bench``: speed as ratios against baselines measured in the same run (medians)."""

from __future__ import annotations

import argparse
import json

from mjquad.cli.sweep import whole_number
from mjquad.scenario.presets import PRESETS

SECTIONS = ("sim", "design", "render", "stream", "effects", "safety", "faults")  # effects: the realistic effects' per-tick cost
DEFAULT_SECTIONS = ("sim", "design", "render")  # stream takes minutes: only when asked for
SECTIONS += ("sweep", "montecarlo")  # sweep parent memory, the 256-run Monte Carlo (only when asked)
SECTIONS += ("presets",)  # every preset's loop against bare mj_step of its own model (minutes: only when asked)
SECTIONS += ("envs",)  # the vector env's fleet-tick against bare mj_step (only when asked)
SECTIONS += ("scale",)  # per-vehicle cost at 4 ... 1024 vehicles, ring and rgg (minutes: only when asked)
SECTIONS += ("fleets",)  # B runs on threads, CPU per fleet-tick against bare mj_step (a minute or two: only when asked)


def cmd_bench(a: argparse.Namespace) -> int:
    out = {}
    only = a.only or DEFAULT_SECTIONS
    if "sim" in only:
        from mjquad.bench import sim as bench_sim

        out["sim"] = bench_sim.bench(repeats=a.repeats)
    if "presets" in only:
        from mjquad.bench import sim as bench_sim

        out["presets"] = bench_sim.presets(repeats=a.repeats)
    if "design" in only:
        from mjquad.bench import design as bench_design

        out["design"] = bench_design.bench(repeats=a.repeats, theta_scan=a.theta_scan)
    if "render" in only:
        from mjquad.bench import render as bench_render

        out["render"] = bench_render.bench()
    if "effects" in only:
        from mjquad.bench import effects as bench_effects

        out["effects"] = bench_effects.bench(repeats=a.repeats)
    if "envs" in only:
        from mjquad.bench import envs as bench_envs

        out["envs"] = bench_envs.bench(repeats=a.repeats)
    if "fleets" in only:
        from mjquad.bench import sim as bench_sim

        out["fleets"] = bench_sim.fleets(a.fleets_base, a.fleets, a.fleets_threads, repeats=a.repeats)
    if "scale" in only:
        from mjquad.bench import scale as bench_scale

        out["scale"] = bench_scale.bench(repeats=a.repeats)
    if "stream" in only:
        from mjquad.bench import stream as bench_stream

        out["stream"] = bench_stream.bench(duration=a.stream_duration, record_rate=a.stream_record_rate)
    if "safety" in only:  # the avoidance filter's cost, only when asked for
        from mjquad.bench import safety as bench_safety

        out["safety"] = bench_safety.bench()
    if "sweep" in only:  # the sweep's parent memory over 1,000 cheap runs (a minute or two)
        from mjquad.bench import sweep as bench_sweep

        out["sweep"] = bench_sweep.bench()
    if "montecarlo" in only:  # 256 runs of thesis-f, 120 s each, random delays (minutes)
        from mjquad.bench import sweep as bench_sweep

        out["montecarlo"] = bench_sweep.montecarlo(runs=a.montecarlo_runs, duration=a.montecarlo_duration,
                                                   base=a.montecarlo_base)
    if "faults" in only:  # the channel gate's cost: only when asked for
        from mjquad.bench import faults as bench_faults

        out["faults"] = bench_faults.bench(repeats=a.repeats)
    if a.json:
        print(json.dumps(out, indent=2, default=float))
    else:
        _print(out)
    return 0


def _print(out: dict, indent: str = "") -> None:
    for k, v in out.items():
        if isinstance(v, dict):
            print(f"{indent}{k}:")
            _print(v, indent + "  ")
        else:
            print(f"{indent}{k:32s} {v:.6g}" if isinstance(v, float) else f"{indent}{k:32s} {v}")


def _positive(text: str) -> float:
    import math

    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number > 0")
    return v


def register(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="benchmarks: the loop vs bare mj_step, tau_max solve time, render vs bare Renderer",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  mjquad bench\n  mjquad bench --only sim --json\n"
        "  mjquad bench --only stream                 # peak memory of a streamed 3600 s x 1 kHz run (minutes)\n"
        "  mjquad bench --only stream --stream-duration 60\n"
        "  mjquad bench --only sweep                  # the sweep parent's memory over 1,000 runs\n"
        "  mjquad bench --only montecarlo             # 256 x 120 s runs of thesis-f (minutes)\n"
        "  mjquad bench --only scale                  # per-vehicle cost at 4 ... 1024 vehicles (minutes)\n"
        "  mjquad bench --only fleets --fleets 64     # 64 thesis-f-realistic runs on 2 threads vs bare mj_step",
    )
    p.add_argument("--only", nargs="+", choices=SECTIONS, help="sections to run (default sim, design, render)")
    p.add_argument("--montecarlo-base", default="thesis-f", choices=sorted(PRESETS), metavar="PRESET",
                   help="montecarlo: the preset drawn (default thesis-f, whose sweep file flies Euler)")
    p.add_argument("--montecarlo-runs", type=whole_number, default=256, metavar="N", help="montecarlo: runs (default 256)")
    p.add_argument("--montecarlo-duration", type=_positive, default=None, metavar="S",
                   help="montecarlo: seconds a run (default the preset's, 120)")
    p.add_argument("--fleets", type=whole_number, default=64, metavar="B", help="fleets: runs side by side (default 64)")
    p.add_argument("--fleets-base", default="thesis-f-realistic", choices=sorted(PRESETS), metavar="PRESET",
                   help="fleets: the preset run (default thesis-f-realistic)")
    p.add_argument("--fleets-threads", type=whole_number, default=2, metavar="N", help="fleets: threads (default 2)")
    p.add_argument("--stream-duration", type=_positive, default=3600.0, metavar="S",
                   help="simulated seconds of the stream section's run (default 3600)")
    p.add_argument("--stream-record-rate", type=_positive, default=1000.0, metavar="HZ",
                   help="recording rate of the stream section's run (default 1000)")
    p.add_argument("--repeats", type=int, default=3, help="repeats per timing (median)")
    p.add_argument("--theta-scan", action="store_true", help="also time the full six-pair theta scan (minutes)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_bench)
