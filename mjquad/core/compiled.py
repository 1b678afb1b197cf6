"""Where a stage written once in loop form finds its compiled form.

A layer's stages (``mjquad.control.stages``, ``mjquad.network.stages``, the wind's gusts) are
plain functions of loops, ``math`` and array indexing. The compiled tick (:mod:`mjquad.sim.kernel`)
compiles them and registers each compiled form here; the classes that call a stage from Python
call :func:`form` of it, which hands back that compiled form once the kernel has registered one,
else the function as written (no numba, ``MJQUAD_NO_COMPILE=1``: the same floats, interpreted).
"""

from __future__ import annotations

COMPILED: dict = {}  # (module, name) -> the compiled form of that stage (the kernel fills it)


def key(fn) -> tuple[str, str]:
    """A stage's key in :data:`COMPILED`."""
    return fn.__module__, fn.__qualname__


def form(fn):
    """The compiled form of stage ``fn`` where the kernel has registered one, else ``fn``."""
    return COMPILED.get(key(fn), fn)
