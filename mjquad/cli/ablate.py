"""``mjquad ablate SCENARIO --out DIR``: the realism ladder (see :mod:`mjquad.thesis.ablate`)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
import time

from mjquad.core.errors import ConfigError
from mjquad.scenario.schema import FLIGHT_STACKS

EXAMPLES = """examples:
  mjquad ablate thesis-f --out ablate/f                       # every effect; under 10 minutes on 2 cores
  mjquad ablate thesis-f --out ablate/f-lag --effects motor_lag --steps 4
  mjquad ablate my.toml --out ablate/my --bracket 0.5,2.0 --duration 60
  mjquad ablate thesis-f --out ablate/pi --no-bisect --controller thesis-f-realistic-pi   # a ladder per controller
  mjquad ablate crazyflie-f --out ablate/se3 --no-bisect --flight-stack se3   # the law over an onboard stack
exit codes: 0 written, 2 bad input (nothing written)."""


def _holds_only_ablate(path) -> bool:
    from mjquad.thesis.ablate import FILES

    return all(p.name in FILES for p in path.iterdir())


def _bracket(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        lo, hi = (float(x) for x in text.split(","))
    except ValueError:
        raise ConfigError(f"--bracket {text!r}: expected LO,HI, two delays in seconds with 0 <= LO < HI") from None
    return lo, hi


def _effects(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    return tuple(x.strip() for x in text.split(",") if x.strip())


def cmd_ablate(a: argparse.Namespace) -> int:
    from mjquad.cli.run import apply_overrides, load_scenario
    from mjquad.core.result import check_output_dir
    from mjquad.thesis import ablate

    if a.workers is not None and a.workers < 1:
        raise ConfigError(f"--workers = {a.workers}: expected an integer >= 1")
    settings = ablate.Settings(effects=_effects(a.effects), steps=a.steps, bracket=_bracket(a.bracket),
                               bisect=not a.no_bisect, workers=a.workers, progress=not a.quiet)
    sc = apply_overrides(load_scenario(a.scenario), a)
    # their [controller] tables, each labelled by the preset's name or the file's stem
    controllers = {}
    for text in a.controller:
        label = Path(text).stem if text.endswith(".toml") else text
        if label in controllers:
            raise ConfigError(f"--controller {text!r}: a second controller labelled {label!r}; expected distinct "
                              "presets or file names")
        controllers[label] = load_scenario(text)
    for kind in a.flight_stack:  # the scenario's own law over each vehicle's onboard stack
        label = f"flight_stack={kind}"
        if label in controllers:
            raise ConfigError(f"--flight-stack {kind!r}: given twice; expected distinct kinds")
        controllers[label] = dataclasses.replace(sc, flight_stack=dataclasses.replace(sc.flight_stack, kind=kind))
    for text, other in controllers.items():
        ablate.rungs(ablate.with_controller(sc, other), settings.effects)  # checked before a run starts
    ablate.rungs(sc, settings.effects)  # every rung's overrides checked before a run starts
    # an empty folder, or one holding only an earlier ladder's files; never a folder of the user's own
    check_output_dir(a.out, force=True, accept=_holds_only_ablate, kind="an mjquad ablate")
    t0 = time.perf_counter()
    result = ablate.ladder(sc, settings, controllers)
    for path in ablate.write(result, a.out):
        print(path)
    if not a.quiet:
        print(f"ablate: {len(result['rungs'])} rungs in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    return 0


def register(sub) -> None:
    from mjquad.cli.run import add_scenario_overrides

    p = sub.add_parser("ablate", help="the realism ladder: the ideal run, each effect alone, all together (MuJoCo)",
                       description="the realism ladder: the ideal run, each effect alone, all together (MuJoCo); "
                                   "per rung t_c, l2-norm, final error, peak tilt, rotor saturation, minimum "
                                   "separation and the delay at which convergence is lost (bisection)",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXAMPLES)
    p.add_argument("scenario", help="a preset or a scenario .toml file (the ideal rung)")
    p.add_argument("--out", "-o", required=True, metavar="DIR", help="directory for ablate.md, ablate.json, ablate.png")
    p.add_argument("--effects", metavar="A,B", help="comma-separated effects (default: all of mjquad.scenario.realism.EFFECTS)")
    p.add_argument("--steps", type=int, default=3, metavar="N", help="bisection steps after the bracket's ends (default 3)")
    p.add_argument("--bracket", metavar="LO,HI", help="delay bracket [s] (default: the scenario's delay, 1.25 x linear margin)")
    p.add_argument("--no-bisect", action="store_true", help="no delay search: only each rung at the scenario's delay")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="processes (default: all cores)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress lines")
    p.add_argument("--controller", action="append", default=[], metavar="SCENARIO",
                   help="also fly the ladder with this preset's or .toml file's controller and its [controller] "
                        "options (repeatable; its rungs are named 'rung (NAME)', NAME the preset or the file's stem)")
    p.add_argument("--flight-stack", action="append", default=[], metavar="KIND", choices=FLIGHT_STACKS[1:],
                   help="also fly the ladder with the scenario's law over this onboard stack (repeatable; its rungs "
                        "are named 'rung (flight_stack=KIND)')")
    add_scenario_overrides(p)
    p.set_defaults(func=cmd_ablate)
