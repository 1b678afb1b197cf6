"""``python -m mjquad`` is the ``mjquad`` command."""

from mjquad.cli.app import main

if __name__ == "__main__":  # spawned pool workers import this module: they must not run the CLI
    raise SystemExit(main())
