"""Checkpoints of a running loop, so that a killed run resumes to the uninterrupted run's bits.

A checkpoint is taken between ticks (tick k recorded, its physics not yet stepped) of a run that
streams into a directory: the recorder's rows are flushed, then the loop's whole state goes into
``checkpoint.pkl`` (written whole, synced, then renamed over the last one). Resuming builds the
same run afresh from the directory's ``scenario.toml``, cuts the streamed files back to the
checkpoint's rows, writes the state back and steps on from tick k + 1.

What "the loop's whole state" is, is found, not listed: :func:`capture` walks the loop's object
graph (attributes, lists, dicts, tuples, closures' cells) and keeps every numpy array, every random generator's
state, every plain value and MuJoCo's ``MjData`` (``mj_getState``'s integration state: time,
positions, velocities, actuator states, controls, applied forces, warm start; and its warning
counters). :func:`restore` walks the freshly built loop the same way and writes each value back
in place, so the views the compiled tick holds (its workspace, the network's counters, the
plant's ``qpos``) stay the arrays it reads. A stage that keeps new state therefore checkpoints
with no code of its own; the resume tests of every preset check that nothing escapes the walk.
Skipped: the model (built again from the scenario), code (functions, compiled kernels), the
recorder (its files are the record) and what a run never changes (frozen configuration).
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import os
import pickle
import types
import weakref
from pathlib import Path

import mujoco
import numpy as np

from mjquad.core.errors import ConfigError
from mjquad.core.result import CHECKPOINT  # in a streaming run's folder, beside partial.json

FORMAT = "mjquad.checkpoint/1"

_PLAIN = (bool, int, float, complex, str, bytes, type(None), np.generic)
_CODE = (types.FunctionType, types.BuiltinFunctionType, types.MethodType, types.ModuleType, type,
         functools.partial, weakref.ref, weakref.finalize, mujoco.MjModel)
_CONTAINERS = (list, dict, set, collections.deque)
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION  # time, qpos, qvel, act, ctrl, applied forces, warm start, plugins


def _skipped(value) -> bool:
    from mjquad.sim.recorder import Recorder

    if callable(getattr(value, "py_func", None)) or isinstance(value, Recorder):
        return True  # numba dispatchers and compiled entry points carry py_func
    if isinstance(value, types.FunctionType) and value.__closure__:
        return False  # a closure's cells are state (a sampler's generator, a Markov chain's state)
    if isinstance(value, _CODE):
        return True
    if dataclasses.is_dataclass(value) and getattr(type(value), "__dataclass_params__").frozen \
            and all(_values(getattr(value, f.name)) for f in dataclasses.fields(value)):
        return True  # frozen configuration of plain values: built again from the scenario
    return False


def _values(value) -> bool:
    """Plain values only, alone or in containers (no array another part of the loop may view)."""
    if isinstance(value, _PLAIN):
        return True
    if isinstance(value, (tuple, list, set, collections.deque)):
        return all(_values(v) for v in value)
    if isinstance(value, dict):
        return all(_values(k) and _values(v) for k, v in value.items())
    return False


def _children(obj):
    if isinstance(obj, types.FunctionType):  # a closure: its cells, by name
        return list(zip(obj.__code__.co_freevars, obj.__closure__ or ()))
    if isinstance(obj, types.CellType):
        try:
            return [("cell_contents", obj.cell_contents)]
        except ValueError:  # an empty cell
            return []
    if isinstance(obj, dict):
        return list(obj.items())
    if isinstance(obj, (list, tuple, collections.deque)):
        return list(enumerate(obj))
    names = list(getattr(obj, "__dict__", {}))
    for cls in type(obj).__mro__:
        names += [s for s in getattr(cls, "__slots__", ()) if s not in ("__dict__", "__weakref__") and hasattr(obj, s)]
    return [(n, getattr(obj, n)) for n in names]


def _walk(root):
    """(path, parent, key, value, kind) for every leaf of root's object graph, each object once,
    in a fixed order (attribute order is construction order, the same in a fresh build). Arrays
    and containers holding them are walked into, so that each array is written back in place."""
    seen, out = {id(root)}, []

    def visit(obj, path):
        for key, value in _children(obj):
            p = (*path, key)
            if isinstance(value, np.ndarray):  # recorded wherever held (a fresh build may not share it)
                out.append((p, obj, key, value, "array"))
            elif isinstance(value, _PLAIN):
                out.append((p, obj, key, value, "value"))
            elif id(value) in seen or _skipped(value):
                continue
            else:
                seen.add(id(value))
                if isinstance(value, (np.random.Generator, np.random.RandomState)):
                    out.append((p, obj, key, value, "rng"))
                elif isinstance(value, mujoco.MjData):
                    out.append((p, obj, key, value, "mjdata"))
                elif isinstance(value, (tuple, *_CONTAINERS)) and _values(value):
                    out.append((p, obj, key, value, "container"))
                else:
                    if isinstance(value, (list, collections.deque)):  # a queue: its length first
                        out.append((p, obj, key, value, "length"))
                    visit(value, p)

    visit(root, ())
    return out


def _snapshot(value, kind):
    if kind == "array":
        return value.copy()
    if kind == "rng":
        return value.bit_generator.state if isinstance(value, np.random.Generator) else value.get_state()
    if kind == "mjdata":  # what the next mj_step reads (warm start included) and the warning counters
        state = np.empty(mujoco.mj_stateSize(value.model, _STATE))
        mujoco.mj_getState(value.model, value, state, _STATE)
        return state, [(int(w.number), int(w.lastinfo)) for w in value.warning]
    if kind == "length":
        return len(value)
    if kind == "container":
        return pickle.loads(pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL))
    return value


def capture(root) -> dict:
    """The state of ``root`` (a run's loop): {path: (kind, value)}."""
    return {p: (kind, _snapshot(v, kind)) for p, _, _, v, kind in _walk(root)}


def _same(a, b) -> bool:
    if type(a) is not type(b):
        return False
    if isinstance(a, float) and a != a:
        return b != b
    try:
        return bool(a == b)
    except (ValueError, TypeError):
        return False


def _set(parent, key, value) -> None:
    if isinstance(parent, tuple):
        raise ConfigError(f"checkpoint: a tuple's item {key!r} changed during the run; it cannot be restored")
    if isinstance(parent, (dict, list)):
        parent[key] = value
    elif isinstance(parent, types.CellType):
        parent.cell_contents = value
    else:
        object.__setattr__(parent, key, value)


def _put(parent, key, current, kind, saved) -> None:
    if kind == "array":
        if isinstance(current, np.ndarray) and current.shape == saved.shape and current.dtype == saved.dtype:
            if current.flags.writeable:
                current[...] = saved
                return
            if np.array_equal(current, saved, equal_nan=saved.dtype.kind in "fc"):
                return
        _set(parent, key, saved)
    elif kind == "rng":
        if isinstance(current, np.random.Generator):
            current.bit_generator.state = saved
        else:
            current.set_state(saved)
    elif kind == "mjdata":
        state, warnings = saved
        mujoco.mj_setState(current.model, current, state, _STATE)
        for w, (number, lastinfo) in zip(current.warning, warnings):
            w.number, w.lastinfo = number, lastinfo
    elif kind == "length":
        while len(current) > saved:
            current.pop()
        current.extend([None] * (saved - len(current)))  # the items are written next
    elif kind == "container" and type(current) is type(saved) and not isinstance(current, tuple):
        if isinstance(current, dict):
            current.clear()
            current.update(saved)
        elif isinstance(current, list):
            current[:] = saved
        else:  # set, deque
            current.clear()
            (current.update if isinstance(current, set) else current.extend)(saved)
    elif not _same(current, saved):
        _set(parent, key, saved)


def restore(root, state: dict) -> None:
    """Write ``state`` (from :func:`capture` of the same run) back into a fresh build of it."""
    fresh = {p: (parent, key, v) for p, parent, key, v, _ in _walk(root)}
    for path, (kind, saved) in state.items():
        if path in fresh:
            _put(*fresh[path], kind, saved)
            continue
        parent = _parent(root, path[:-1])  # state a stage created during the run (a lazy attribute)
        if parent is None:
            raise ConfigError(f"checkpoint: {'.'.join(map(str, path))} has no place in this run; "
                              "it was written by another version of mjquad")
        if kind == "length":
            _set(parent, path[-1], [None] * saved)
        elif kind in ("array", "value", "container"):
            _set(parent, path[-1], saved.copy() if kind == "array" else saved)
        else:
            raise ConfigError(f"checkpoint: {'.'.join(map(str, path))} ({kind}) was made during the run; "
                              "it cannot be rebuilt")


def _parent(root, path):
    """The object at ``path`` (the walk's keys: attributes, items, closure cells), or None."""
    obj = root
    for key in path:
        for k, child in _children(obj):
            if k == key:
                obj = child
                break
        else:
            return None
    return obj


def write(directory: Path, tick: int, rows: int, state: dict, warnings: list[str]) -> None:
    """``checkpoint.pkl`` in ``directory``: written whole, synced, renamed over the last one."""
    part = Path(directory) / f".{CHECKPOINT}.part"
    with open(part, "wb") as fh:
        pickle.dump({"format": FORMAT, "tick": int(tick), "rows": int(rows), "state": state,
                     "warnings": list(warnings)}, fh, protocol=pickle.HIGHEST_PROTOCOL)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(part, Path(directory) / CHECKPOINT)


def read(directory: Path) -> dict | None:
    """The checkpoint in ``directory``, or None when the run was killed before its first."""
    path = Path(directory) / CHECKPOINT
    if not path.is_file():
        return None
    try:
        with open(path, "rb") as fh:
            ck = pickle.load(fh)
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError, ValueError) as exc:
        raise ConfigError(f"{path}: an unreadable checkpoint ({type(exc).__name__}); "
                          "'mjquad result recover' keeps its samples") from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise ConfigError(f"{path}: not a checkpoint of this mjquad (expected format {FORMAT})")
    return ck


class Checkpointer:
    """Called after each recorded tick k: a checkpoint when ``every`` seconds of wall time have
    passed since the last (or since the start)."""

    def __init__(self, loop, directory: Path, every: float, clock=None):
        import time

        self.loop, self.dir, self.every = loop, Path(directory), float(every)
        self.clock = clock or time.monotonic
        self.last = self.clock()
        self.count = 0

    def __call__(self, k: int) -> None:
        if self.clock() - self.last < self.every:
            return
        self.save(k)

    def save(self, k: int) -> None:
        rec = self.loop.rec
        rec.flush()  # the rows the checkpoint counts are on disk first
        write(self.dir, k, rec.n, capture(self.loop), self.loop.warning_text)
        self.count += 1
        self.last = self.clock()
