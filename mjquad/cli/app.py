"""The ``mjquad`` command line.

Each sub-command lives in a module ``mjquad/cli/<name>.py`` that defines ``register(subparsers)``;
they are discovered here, so adding a command touches no other file. Exit codes: 0 ran, 1 ran but
diverged or did not settle (only with ``--strict``), 2 bad input (a one-line message, no traceback).
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from pathlib import Path

import mjquad
from mjquad.core.errors import MjquadError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class OneLineParser(argparse.ArgumentParser):
    """argparse, but bad arguments give one line on stderr and exit code 2."""

    def error(self, message):  # noqa: D102 - argparse API
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def _command_modules():
    here = [str(Path(__file__).parent)]  # this package's folder: one module per sub-command
    names = sorted(m.name for m in pkgutil.iter_modules(here) if m.name != "app")
    return [importlib.import_module(f"mjquad.cli.{n}") for n in names]


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="mjquad",
        description="MuJoCo testbed for quadcopter fleets under networked, delayed consensus control.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example:\n  mjquad run thesis-f --out runs/f\n  mjquad taumax --topology e --json",
    )
    parser.add_argument("--version", action="version", version=f"mjquad {mjquad.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    for module in _command_modules():
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from mjquad.viz.render import choose_gl_backend

    # The command is headless by default: EGL unless the user set MUJOCO_GL, chosen here, before
    # any sub-command imports mujoco (importing an mjquad module never sets it).
    choose_gl_backend()
    from mjquad.core import plugins

    try:  # before the parser reads the flags, so that what a plug-in registers is a valid choice
        plugins.load_all(plugins.from_argv(sys.argv[1:] if argv is None else list(argv)))
    except MjquadError as exc:
        print(f"mjquad: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return int(args.func(args) or 0)
    except MjquadError as exc:
        print(f"mjquad {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"mjquad {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())
