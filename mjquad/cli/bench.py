"""``mjquad bench``: speed as ratios against baselines measured in the same run (medians)."""

from __future__ import annotations

import argparse
import json

SECTIONS = ("sim", "design", "render")


def cmd_bench(a: argparse.Namespace) -> int:
    out = {}
    only = a.only or SECTIONS
    if "sim" in only:
        from mjquad.bench import sim as bench_sim

        out["sim"] = bench_sim.bench(repeats=a.repeats)
    if "design" in only:
        from mjquad.bench import design as bench_design

        out["design"] = bench_design.bench(repeats=a.repeats, theta_scan=a.theta_scan)
    if "render" in only:
        from mjquad.bench import render as bench_render

        out["render"] = bench_render.bench()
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


def register(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="benchmarks: the loop vs bare mj_step, tau_max solve time, render vs bare Renderer",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  mjquad bench\n  mjquad bench --only sim --json",
    )
    p.add_argument("--only", nargs="+", choices=SECTIONS, help="sections to run (default all)")
    p.add_argument("--repeats", type=int, default=3, help="repeats per timing (median)")
    p.add_argument("--theta-scan", action="store_true", help="also time the full six-pair theta scan (minutes)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_bench)
