"""``python -m mjquad`` is the ``mjquad`` command."""

from mjquad.cli import main

raise SystemExit(main())
