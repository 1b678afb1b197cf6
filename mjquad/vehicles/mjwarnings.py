"""MuJoCo's warnings as data: counted per run, their text kept, none of it printed to stderr.

MuJoCo counts each warning in ``data.warning[w].number`` and passes the text of the first one of
each kind to ``mju_user_warning`` (by default printed to stderr, after which the run goes on with
the offending values zeroed or the state reset). A run must not carry on quietly after that:

- :data:`FATAL` are the warnings after which the physics is no longer what was asked for (a bad
  position, velocity, acceleration or control is replaced by MuJoCo; a full contact or constraint
  buffer drops contacts). A run whose counter rises stops (status ``diverged``) with the reason
  from :func:`reason`.
- :func:`counts` reads every counter that rose, for the run's summary (``mujoco_warnings``).
- :func:`captured` routes the text of the warnings issued on this thread into a list while it is
  open (outside any capture MuJoCo's own handler is in place).
"""

from __future__ import annotations

import contextlib
import sys
import threading

import mujoco
import numpy as np

_W = mujoco.mjtWarning
# warning -> what it means for the run (the physics is no longer trustworthy after it)
FATAL = {
    int(_W.mjWARN_BADQPOS): "MuJoCo replaced a non-finite or huge position (mjWARN_BADQPOS)",
    int(_W.mjWARN_BADQVEL): "MuJoCo replaced a non-finite or huge velocity (mjWARN_BADQVEL)",
    int(_W.mjWARN_BADQACC): "MuJoCo reported an unstable acceleration (mjWARN_BADQACC)",
    int(_W.mjWARN_BADCTRL): "MuJoCo dropped a non-finite or huge actuator command (mjWARN_BADCTRL)",
    int(_W.mjWARN_CONTACTFULL): "MuJoCo's contact buffer overflowed and contacts were dropped (mjWARN_CONTACTFULL)",
    int(_W.mjWARN_CNSTRFULL): "MuJoCo's constraint buffer overflowed and constraints were dropped (mjWARN_CNSTRFULL)",
}
FATAL_INDEX = np.array(sorted(FATAL), dtype=np.intp)  # indices into data.warning.number
NAMES = {int(w): w.name for w in _W.__members__.values() if w.name != "mjNWARNING"}

_local = threading.local()
_lock = threading.Lock()
_active = 0  # captures open in this process
_previous = None  # the handler in place before the first one opened


def counts(number: np.ndarray) -> dict[str, int]:
    """``{name: count}`` of every warning counter above zero (``number``: ``data.warning.number``)."""
    return {NAMES[i]: int(number[i]) for i in range(len(number)) if number[i] > 0 and i in NAMES}


def reason(number: np.ndarray) -> str:
    """Why the run must stop (the first fatal warning that rose), or ''."""
    for i in FATAL_INDEX:
        if number[i] > 0:
            return FATAL[int(i)]
    return ""


def _handler(msg: str) -> None:
    sink = getattr(_local, "sink", None)
    if sink is None:  # another thread's MuJoCo call while a capture is open
        sys.stderr.write(f"WARNING: {msg}\n")
    else:
        sink.append(msg)


@contextlib.contextmanager
def captured():
    """Collect the text of MuJoCo's warnings issued on this thread into the yielded list.

    The handler is MuJoCo's process-wide ``mju_user_warning``: it is set while any capture is open
    and the previous one is restored when the last closes (so MuJoCo's own threads, e.g.
    ``mujoco.batch``, never call into Python outside a capture)."""
    global _active, _previous
    with _lock:
        if _active == 0:
            _previous = mujoco.get_mju_user_warning()
            mujoco.set_mju_user_warning(_handler)
        _active += 1
    outer = getattr(_local, "sink", None)
    sink: list[str] = []
    _local.sink = sink
    try:
        yield sink
    finally:
        _local.sink = outer
        with _lock:
            _active -= 1
            if _active == 0:
                mujoco.set_mju_user_warning(_previous)
