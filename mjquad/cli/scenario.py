"""``mjquad scenario``: list the presets, print one as a complete TOML file, check a file, list
every key (what ``--set KEY=VALUE`` and a scenario file accept)."""

from __future__ import annotations

import argparse
import sys

from mjquad.scenario import config as scenario_mod

EXAMPLES = """examples:
  mjquad scenario list
  mjquad scenario show thesis-f > my.toml      # a complete, commented file to start from
  mjquad scenario check my.toml                # validate only (exit 2 and one line if bad)
  mjquad scenario keys                         # every key: type, default, accepted values, meaning
  mjquad run my.toml --out runs/my"""


def _load(spec: str) -> scenario_mod.Scenario:
    from mjquad.cli.run import load_scenario

    return load_scenario(spec)


def _describe(sc: scenario_mod.Scenario) -> str:
    d = sc.network.delay
    delay = f"{d.model} tau={d.tau:g} s" + (f" d={d.bound:g} s" if d.model in scenario_mod.models_taking(scenario_mod.DELAY_MODELS, "bound") else "")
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
    from pathlib import Path

    from mjquad.sim import preflight

    sc = _load(a.file)
    topo = scenario_mod.build_topology(sc.topology)
    if a.gains:
        scenario_mod.build_gains(sc, topo)  # a designed gain solves its LMI
    # The estimate `mjquad run` makes (it streams on its own past recorder.AUTO_STREAM_BYTES), and its refusal.
    stream = a.stream or preflight.streamed_by_cli(preflight.estimate(sc, topology=topo))
    est = preflight.check(sc, topology=topo, stream=Path("mjquad-out") / sc.name if stream else False,
                          max_memory=a.max_memory)
    print(f"ok: {a.file}: {sc.name}: {topo.n_agents} agents, {topo.n_channels} channels; {_describe(sc)}")
    print("\n".join(est.lines(preflight.memory_limit(a.max_memory))))
    return 0


def _key_rows(section: str, cfg, prefix: str = "") -> list[tuple[str, str, str]]:
    """(key path, default, accepted and meaning) of every key of a table and its sub-tables."""
    from mjquad.scenario import fields

    rows = []
    model = getattr(cfg, "model", None) if section in ("network.delay", "network.loss") else None
    own = dict(getattr(cfg, "params", ()))
    for key, spec in scenario_mod.table_specs(section, model).items():
        path = fields.path_of(section, key)
        if key in ("schema", "base") and not section:
            continue
        if spec.kind == "table" and hasattr(cfg, key):
            rows += _key_rows(path, getattr(cfg, key))
            continue
        value = own[key] if key in own else getattr(cfg, key, None)
        if spec.kind == "tables":  # an array of tables ([[faults]]): how many, and each one's keys
            each = "; ".join(f"{k}: {fields.accepted(sub)}" for k, sub in fields.specs(spec.item).items())
            rows.append((path, f"{len(value)} table(s)", f"{fields.accepted(spec)}: {spec.doc}; each table's keys: "
                         f"{each} (their meaning: mjquad scenario show faults-f)"))
            continue
        shown = "table" if not isinstance(value, (str, int, float, tuple, type(None))) else fields.literal(value) if value is not None else "unset"
        why = f" (range: {spec.why})" if spec.why else ""
        rows.append((path, shown, f"{fields.accepted(spec)}: {spec.doc}{why}" if spec.kind != "any" else spec.doc))
        if not section and key == "controller":  # its options: the [controller] table's own keys
            opts = cfg.controller_settings()
            for sub, sp in scenario_mod.table_specs("controller", value).items():
                if sub != "name":
                    rows.append((f"controller.{sub}", fields.literal(getattr(opts, sub)),
                                 f"{fields.accepted(sp)}: {sp.doc}"))
    return rows


def cmd_keys(a: argparse.Namespace) -> int:
    sc = _load(a.scenario)
    rows = _key_rows("", sc)
    width = max(len(r[0]) for r in rows)
    for path, value, what in rows:
        print(f"{path:<{width}}  {value}  ({what})")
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
                            epilog="example:\n  mjquad scenario check my.toml\n"
                            "prints the pre-flight estimate (steps, samples, network history, MuJoCo model, memory,\n"
                            "wall time) and refuses, like mjquad run, what the memory limit or MuJoCo cannot hold",
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    check.add_argument("file", help="a scenario .toml file (or a preset name)")
    check.add_argument("--no-gains", dest="gains", action="store_false",
                       help="skip resolving the gains (a designed gain solves its LMI)")
    check.add_argument("--stream", action="store_true", help="estimate for mjquad run --stream (samples written in chunks)")
    check.add_argument("--max-memory", metavar="SIZE",
                       help="the memory limit to check against, as mjquad run --max-memory (8G, 512M, bytes)")
    check.set_defaults(func=cmd_check)
    keys = cmds.add_parser("keys", help="every key a scenario file and --set KEY=VALUE accept, with its value",
                           epilog="example:\n  mjquad scenario keys thesis-f\n  mjquad run thesis-f --set network.delay.tau=0.7",
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    keys.add_argument("scenario", nargs="?", default=scenario_mod.DEFAULT_PRESET,
                      help="whose values to show: a preset or a .toml file (default thesis-f)")
    keys.set_defaults(func=cmd_keys)
