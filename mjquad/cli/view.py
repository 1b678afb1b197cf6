"""``mjquad view SCENARIO|DIR``: a window on a run as it flies, or on a saved result (mujoco.viewer).

The window needs a display (X11 or Wayland through GLFW); over SSH or in CI run it under Xvfb
(``xvfb-run mjquad view thesis-f``). See :mod:`mjquad.viz.viewer` for the keys."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from mjquad.core.errors import ConfigError
from mjquad.core.result import is_result_dir

_EPILOG = """examples:
  mjquad view thesis-f                      # fly it in real time
  mjquad view thesis-f-realistic --speed 4  # four simulated seconds per second
  mjquad view mjquad-out/thesis-f --follow 0 # replay a saved result, the camera on the leader
  mjquad view thesis-f --out runs/f         # fly it, then save the result as mjquad run would
keys: SPACE pause, - and = half / twice the speed, L follow the fleet / each vehicle / free camera."""


def _display() -> None:
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ConfigError("no display: DISPLAY and WAYLAND_DISPLAY are unset; run it under Xvfb "
                          "(xvfb-run mjquad view ...) or on a desktop; `mjquad render` makes a video headless")


def _fly(sc, a: argparse.Namespace):
    """Run ``sc`` with a window that shows each record tick at the pace of the wall clock."""
    from mjquad.sim import loop
    from mjquad.viz import render, viewer

    held = {}

    def watch(v) -> None:
        if "win" not in held:
            pairs, _ = render.link_pairs(v.receivers, v.senders)
            decor = viewer.decorations(render.fleet_colors(v.states.shape[1]), pairs, v.radius, float(v.model.vis.global_.fovy))
            held["win"] = viewer.Window(v.model, v.data, decor, a.speed, a.follow)
        if len(v.events) != len(held["win"].decor.hits[0]):  # a new contact: its flash, as in the videos
            held["win"].decor.hits = render.collision_marks(v.events)
        if not held["win"].show(v.t, v.times, v.states, v.n - 1, v.n):
            raise KeyboardInterrupt  # the window was closed: the run stops there, its samples kept

    try:
        result = loop.run(sc, watch=watch)
        win = held.get("win")
        n = result.finite_rows()
        if win is not None and win.open and not a.close and n:
            win.hold(result.times, result.states, n - 1, n)
    finally:
        if "win" in held:
            held["win"].close()
    return result


def cmd_view(a: argparse.Namespace) -> int:
    from mjquad.cli.run import apply_overrides, load_scenario
    from mjquad.viz import viewer

    viewer.check_speed(a.speed)
    if a.follow is not None and a.follow < 0:
        raise ConfigError(f"--follow {a.follow}: expected a vehicle index >= 0 (0 = the leader)")
    follow = -1 if a.follow is None else a.follow
    if is_result_dir(a.target):
        if a.out or a.set:
            raise ConfigError("--out and --set apply to a scenario flown live; a result directory is replayed as it is")
        _display()
        viewer.replay(a.target, speed=a.speed, follow=follow, close=a.close)
        return 0
    sc = apply_overrides(load_scenario(a.target), a)
    if a.out:
        from mjquad.core.result import check_output_dir

        check_output_dir(Path(a.out), a.force)
    _display()
    a.follow = follow
    result = _fly(sc, a)
    print(f"{sc.name}: {result.status} at {float(result.times[-1]) if result.times.size else 0.0:.2f} s")
    if a.out:
        print(result.save(a.out, force=a.force))
    return 0


def register(sub) -> None:
    from mjquad.cli.run import add_scenario_overrides

    p = sub.add_parser("view", help="a window on a scenario as it flies, or on a saved result (mujoco.viewer)",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=_EPILOG)
    p.add_argument("target", metavar="SCENARIO|DIR", help="a preset, a scenario .toml, or a result directory to replay")
    p.add_argument("--speed", type=float, default=1.0, metavar="X", help="simulated seconds per wall second (default 1)")
    p.add_argument("--follow", type=int, metavar="AGENT", help="the camera follows this vehicle (0 = the leader; default the fleet)")
    p.add_argument("--close", action="store_true", help="close the window at the end (default: keep the last frame)")
    p.add_argument("--out", "-o", metavar="DIR", help="save the flown run's result here")
    p.add_argument("--force", action="store_true", help="with --out, replace an earlier result there")
    add_scenario_overrides(p)
    p.set_defaults(func=cmd_view)
