"""``mjquad model``: write the compiled MuJoCo fleet of any scenario as one MJCF file that plain ``mujoco`` compiles."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from mjquad.core.errors import ConfigError

EXAMPLE = """\
example:
  mjquad model thesis-f -o fleet.xml                       # the fleet thesis-f flies
  mjquad model crazyflie-f -o cf.xml --set fleet.vehicle_contacts=true
  mjquad model thesis-ring6 --topology ring:64 --set fleet.transmission=xfrc -o ring64.xml
  python -m mujoco.viewer --mjcf fleet.xml

The file is the model a run of the scenario composes and compiles (vehicle, rotors and their lag,
limits, contacts, transmission, timestep, integrator), with the vehicles at the scenario's initial
poses ([mismatch]: each vehicle's drawn mass, inertia and centre of mass, as the run draws them).
What the loop adds at run time is not in it: the commands, and with fleet.transmission =
"xfrc" or [aero]/[wind] the forces written into xfrc_applied/qfrc_applied each tick."""


def register(subparsers) -> None:
    from mjquad.cli.run import add_scenario_overrides
    from mjquad.scenario import config as scenario_mod

    p = subparsers.add_parser(
        "model",
        help="write a scenario's compiled fleet as one MJCF file",
        description=__doc__.split("\n")[0].strip("`").replace("``", ""),
        epilog=EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", help=f"a preset ({', '.join(scenario_mod.PRESETS)}) or a scenario .toml file")
    p.add_argument("-o", "--output", required=True, metavar="PATH", help="MJCF file to write (.xml)")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    add_scenario_overrides(p)
    p.set_defaults(func=run)


def _check_output(path: Path, force: bool) -> None:
    if path.suffix.lower() != ".xml":
        raise ConfigError(f"-o {str(path)!r}: expected an MJCF file name ending in .xml")
    if path.exists() and not force:
        raise ConfigError(f"-o {str(path)!r}: exists; pass --force to overwrite it")
    if not path.parent.is_dir():
        raise ConfigError(f"-o {str(path)!r}: the folder {str(path.parent)!r} does not exist")


def run(args: argparse.Namespace) -> int:
    from mjquad.cli.run import apply_overrides, load_scenario
    from mjquad.sim import loop
    from mjquad.vehicles import fleet, mismatch, mujoco_plant

    out = Path(args.output)
    _check_output(out, args.force)
    sc = apply_overrides(load_scenario(args.scenario), args)
    if sc.plant != "mujoco":
        raise ConfigError(f"plant = {sc.plant!r}: has no MuJoCo model; mjquad model writes plant = 'mujoco' fleets")
    setup = loop.resolve(sc)
    ctx = loop.plant_context(setup)
    spec = mujoco_plant.fleet_spec(ctx)
    inertials = None
    if sc.mismatch.enabled:  # the run's per-vehicle masses, inertias and centres of mass (same seed)
        built = fleet.build(spec)
        drawn = mismatch.apply(built.model, built.body_id, sc.mismatch, sc.seed)
        inertials = (drawn.mass, drawn.inertia, drawn.com)
    tmp = out.with_name(f".{out.name}.tmp")
    try:
        fleet.write_xml(spec, tmp, inertials)
        os.replace(tmp, out)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ConfigError(f"-o {str(out)!r}: cannot write ({exc.strerror})") from None
    fc = sc.fleet
    print(f"wrote {out}: {setup.topology.n_agents} x {ctx.vehicle.name} ({sc.name}; fleet.actuation = {fc.actuation!r}, "
          f"fleet.transmission = {ctx.transmission!r}, actuator limits {'on' if fc.actuator_limits else 'off'}, "
          f"vehicle contacts {'on' if fc.vehicle_contacts else 'off'}, {sc.integrator} at {1.0 / sc.physics_dt:g} Hz)")
    return 0
