"""``mjquad model``: write the MuJoCo fleet as one MJCF file that plain ``mujoco`` compiles."""

from __future__ import annotations

import argparse

from mjquad.core.errors import ConfigError

EXAMPLE = """\
example:
  mjquad model --agents 4 -o fleet.xml      # Table 5.1 initial conditions, unlimited actuators
  mjquad model --agents 7 -o ring7.xml --limits --contacts
  python -m mujoco.viewer --mjcf fleet.xml

Initial poses: N = 4 uses the thesis's Table 5.1; other N use (5.6) (leader at the origin,
followers on a circle of radius 10 m at z = 10 m). The floor is at z = -2 m."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "model",
        help="write the fleet as one MJCF file",
        description=__doc__.split("\n")[0].strip("`").replace("``", ""),
        epilog=EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--agents", type=int, default=4, metavar="N", help="number of vehicles, leader included (default 4)")
    p.add_argument("-o", "--output", required=True, metavar="PATH", help="MJCF file to write")
    p.add_argument("--limits", action="store_true", help="clamp ctrl to the rotor limits (default: unlimited, as the thesis)")
    p.add_argument("--contacts", action="store_true", help="let vehicles collide with each other (default: off)")
    p.add_argument("--actuation", choices=("site", "xfrc"), default="site",
                   help="site motors (default) or no actuators, for a loop that writes xfrc_applied")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from mjquad.vehicles import fleet  # imports mujoco / dm_control only when the command runs

    if args.agents < 1:
        raise ConfigError(f"--agents = {args.agents}: expected an integer >= 1")
    positions, euler = fleet.default_layout(args.agents)
    spec = fleet.FleetSpec(positions=positions, euler=euler, actuator_limits=args.limits,
                           vehicle_contacts=args.contacts, actuation=args.actuation)
    try:
        fleet.write_xml(spec, args.output)
    except OSError as exc:
        raise ConfigError(f"-o {args.output}: cannot write ({exc.strerror})") from None
    print(f"wrote {args.output}: {args.agents} quadrotors ({args.actuation} actuation, "
          f"limits {'on' if args.limits else 'off'}, vehicle contacts {'on' if args.contacts else 'off'})")
    return 0
