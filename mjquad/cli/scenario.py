"""``mjquad scenario``: list the presets, print one as a complete TOML file, check a file."""

from __future__ import annotations

import argparse
import sys

from mjquad.scenario import config as scenario_mod

EXAMPLES = """examples:
  mjquad scenario list
  mjquad scenario show thesis-f > my.toml      # a complete, commented file to start from
  mjquad scenario check my.toml                # validate only (exit 2 and one line if bad)
  mjquad run my.toml --out runs/my"""


def _load(spec: str) -> scenario_mod.Scenario:
    from mjquad.cli.run import load_scenario

    return load_scenario(spec)


def _describe(sc: scenario_mod.Scenario) -> str:
    d = sc.network.delay
    delay = f"{d.model} tau={d.tau:g} s" + (f" d={d.bound:g} s" if d.model in ("sine", "random") else "")
    topo = sc.topology if isinstance(sc.topology, str) else f"inline {sc.topology.name}"
    gains = sc.gains if isinstance(sc.gains, str) else "table"
    return f"topology {topo}, gains {gains}, delay {delay}, leader {sc.leader.motion}, {sc.duration:g} s, plant {sc.plant}"


def cmd_list(a: argparse.Namespace) -> int:
    width = max(map(len, scenario_mod.PRESETS))
    for name, sc in scenario_mod.PRESETS.items():
        print(f"{name:<{width}}  {_describe(sc)}")
    return 0


def cmd_show(a: argparse.Namespace) -> int:
    sys.stdout.write(scenario_mod.to_toml(_load(a.scenario)))
    return 0


def cmd_check(a: argparse.Namespace) -> int:
    sc = _load(a.file)
    topo = scenario_mod.build_topology(sc.topology)
    if a.gains:
        scenario_mod.build_gains(sc, topo)  # a designed gain solves its LMI
    print(f"ok: {a.file}: {sc.name}: {topo.n_agents} agents, {topo.n_channels} channels; {_describe(sc)}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("scenario", help="list presets, print one as TOML, or check a scenario file",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXAMPLES)
    cmds = p.add_subparsers(dest="scenario_command", metavar="ACTION", parser_class=type(p), required=True)
    ls = cmds.add_parser("list", help="the built-in presets", epilog="example:\n  mjquad scenario list",
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    ls.set_defaults(func=cmd_list)
    show = cmds.add_parser("show", help="print a preset (or file) as a complete, commented TOML file",
                           epilog="example:\n  mjquad scenario show thesis-f > my.toml",
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    show.add_argument("scenario", help=f"a preset ({', '.join(scenario_mod.PRESETS)}) or a .toml file")
    show.set_defaults(func=cmd_show)
    check = cmds.add_parser("check", help="validate a scenario file without running it",
                            epilog="example:\n  mjquad scenario check my.toml",
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    check.add_argument("file", help="a scenario .toml file (or a preset name)")
    check.add_argument("--no-gains", dest="gains", action="store_false",
                       help="skip resolving the gains (a designed gain solves its LMI)")
    check.set_defaults(func=cmd_check)
