"""The ``mjquad`` command: one module per sub-command.
"""

from mjquad.cli.app import main

__all__ = ["main"]
