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
import collections.abc
import dataclasses
import enum
import functools
import os
import pathlib
import pickle
import types
import weakref
from pathlib import Path

import mujoco
import numpy as np

from mjquad.core.errors import ConfigError
from mjquad.core.result import CHECKPOINT  # in a streaming run's folder, beside partial.json

FORMAT = "mjquad.checkpoint/1"

_PLAIN = (bool, int, float, complex, str, bytes, type(None), np.generic, slice, pathlib.PurePath, enum.Enum)
# skipped: code, the model (built again from the scenario), read-only views (never changed by a run)
_CODE = (types.FunctionType, types.BuiltinFunctionType, types.MethodType, types.ModuleType, type,
         functools.partial, weakref.ref, weakref.finalize, mujoco.MjModel, types.MappingProxyType)
_CONTAINERS = (list, dict, set, collections.deque)
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION  # time, qpos, qvel, act, ctrl, applied forces, warm start, plugins


def _skipped(value) -> bool:
    from mjquad.sim.recorder import Recorder

    if callable(getattr(value, "py_func", None)) or isinstance(value, Recorder):
        return True  # numba dispatchers and compiled entry points carry py_func
    if isinstance(value, types.FunctionType) and value.__closure__:
        return False  # a closure's cells are state (a sampler's generator, a Markov chain's state)
    return isinstance(value, _CODE)


def _values(value) -> bool:
    """Plain values only, alone or in containers (no array another part of the loop may view)."""
    if isinstance(value, _PLAIN):
        return True
    if isinstance(value, (tuple, list, set, collections.deque)):
        return all(_values(v) for v in value)
    if isinstance(value, dict):
        return all(_values(k) and _values(v) for k, v in value.items())
    return False


def _frozen_values(value) -> bool:
    """A frozen dataclass of plain values (configuration): kept and compared as one value."""
    return (dataclasses.is_dataclass(value) and not isinstance(value, type)
            and getattr(type(value), "__dataclass_params__").frozen
            and all(_values(getattr(value, f.name)) for f in dataclasses.fields(value)))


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


def _node_kind(value) -> str:
    """How a walked-into (non-leaf) value is rebuilt where a fresh build lacks or differs from it."""
    if isinstance(value, tuple):
        return "tuple"
    if isinstance(value, (list, collections.deque)):
        return "length"  # a queue: its length first, then its items
    if isinstance(value, dict):
        return "dict"
    if isinstance(value, (types.FunctionType, types.CellType)):
        return "code"  # a closure or its cell: built with the run, never rebuilt
    return "object"


def _walk(root):
    """(path, parent, key, value, kind) for the leaves and nodes of root's object graph in a fixed
    order (attribute order is construction order, the same in a fresh build), each node before
    its children. An object met again is an ``alias`` of its first path (sharing is restored);
    an array is recorded wherever it is held (a fresh build may not share it)."""
    first, out = {id(root): ()}, []

    def visit(obj, path):
        for key, value in _children(obj):
            p = (*path, key)
            if isinstance(value, np.ndarray):
                out.append((p, obj, key, value, "array"))
            elif isinstance(value, _PLAIN):
                out.append((p, obj, key, value, "value"))
            elif _skipped(value):
                continue
            elif id(value) in first:
                out.append((p, obj, key, first[id(value)], "alias"))
            else:
                first[id(value)] = p
                if isinstance(value, (types.GeneratorType, collections.abc.Iterator)):
                    raise ConfigError(f"checkpoint: {'.'.join(map(str, p))} is a {type(value).__name__} "
                                      "(its position cannot be saved); keep a stage's state in arrays or attributes")
                if isinstance(value, (np.random.Generator, np.random.RandomState)):
                    out.append((p, obj, key, value, "rng"))
                elif isinstance(value, mujoco.MjData):
                    out.append((p, obj, key, value, "mjdata"))
                elif (isinstance(value, (tuple, *_CONTAINERS)) and _values(value)) or _frozen_values(value):
                    out.append((p, obj, key, value, "container"))
                else:
                    out.append((p, obj, key, value, _node_kind(value)))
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
        return type(value), len(value)
    if kind in ("tuple", "code"):
        return len(value) if kind == "tuple" else None
    if kind == "dict":
        return list(value)  # its keys: one the run removed goes from the fresh build too
    if kind == "object":
        return type(value)
    if kind == "container":
        return pickle.loads(pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL))
    return value  # a plain value; an alias's first path


def capture(root) -> dict:
    """The state of ``root`` (a run's loop): {path: (kind, value)} (ConfigError for what cannot
    be saved: a generator or an iterator in the loop)."""
    return {p: (kind, _snapshot(v, kind)) for p, _, _, v, kind in _walk(root)}


_MISSING = object()


def _same(a, b) -> bool:
    if type(a) is not type(b):
        return False
    if isinstance(a, float) and a != a:
        return b != b
    try:
        return bool(a == b)
    except (ValueError, TypeError):
        return False


def _child(obj, key):
    """``obj``'s child ``key`` as the walk names it, or _MISSING."""
    if isinstance(obj, dict):
        return obj.get(key, _MISSING)
    if isinstance(obj, (list, tuple, collections.deque)):
        return obj[key] if isinstance(key, int) and 0 <= key < len(obj) else _MISSING
    if isinstance(obj, types.CellType):
        try:
            return obj.cell_contents
        except ValueError:
            return _MISSING
    if isinstance(obj, types.FunctionType):
        names = obj.__code__.co_freevars
        return obj.__closure__[names.index(key)] if key in names else _MISSING
    return getattr(obj, key, _MISSING)


def _set(parent, key, value) -> None:
    if isinstance(parent, (dict, list, collections.deque)):
        parent[key] = value
    elif isinstance(parent, types.CellType):
        parent.cell_contents = value
    elif isinstance(parent, (tuple, types.FunctionType)):
        raise ConfigError(f"checkpoint: item {key!r} of a {type(parent).__name__} cannot be restored")
    else:
        object.__setattr__(parent, key, value)


class _Restorer:
    """Writes a state back into a fresh build, entry by entry (nodes before their children):
    values in place where the fresh build has them, rebuilt where it lacks them (state a stage
    made during the run: a lazy attribute, a grown queue, a tuple), sharing as it was."""

    def __init__(self, root):
        self.root, self.at, self.tuples, self.aliases = root, {(): root}, [], []

    def obj(self, path):
        if path not in self.at:
            parent = self.obj(path[:-1])
            self.at[path] = _MISSING if parent is _MISSING else _child(parent, path[-1])
        return self.at[path]

    def put(self, path, value) -> None:
        parent = self.obj(path[:-1])
        if parent is _MISSING:
            raise ConfigError(f"checkpoint: {'.'.join(map(str, path))} has no place in this run; "
                              "it was written by another version of mjquad")
        _set(parent, path[-1], value)
        self.at[path] = value

    def entry(self, path, kind, saved) -> None:
        cur = self.obj(path)
        if kind == "array":
            ok = isinstance(cur, np.ndarray) and cur.shape == saved.shape and cur.dtype == saved.dtype
            if ok and cur.flags.writeable:
                cur[...] = saved
            elif not (ok and np.array_equal(cur, saved, equal_nan=saved.dtype.kind in "fc")):
                self.put(path, saved.copy())
        elif kind == "rng":
            if isinstance(cur, np.random.Generator):
                cur.bit_generator.state = saved
            elif isinstance(cur, np.random.RandomState):
                cur.set_state(saved)
            else:
                raise ConfigError(f"checkpoint: {'.'.join(map(str, path))}: a random generator not in this run")
        elif kind == "mjdata":
            state, warnings = saved
            mujoco.mj_setState(cur.model, cur, state, _STATE)
            for w, (number, lastinfo) in zip(cur.warning, warnings):
                w.number, w.lastinfo = number, lastinfo
        else:
            self._node(path, cur, kind, saved)

    def _node(self, path, cur, kind, saved) -> None:
        if kind == "alias":
            self.aliases.append((path, saved))
            target = self.obj(saved)
            if cur is not target:
                self.put(path, target)
        elif kind == "object":
            if type(cur) is not saved:
                self.put(path, saved.__new__(saved))
        elif kind == "dict":
            if not isinstance(cur, dict):
                cur = {}
                self.put(path, cur)
            for k in [k for k in cur if k not in set(saved)]:
                del cur[k]
        elif kind == "length":
            cls, n = saved
            if type(cur) is not cls:
                cur = cls()
                self.put(path, cur)
            while len(cur) > n:
                cur.pop()
            cur.extend([None] * (n - len(cur)))  # the items are written next
        elif kind == "tuple":  # a list while its items are written; a tuple again at the end
            items = list(cur) if isinstance(cur, tuple) and len(cur) == saved else [None] * saved
            self.put(path, items)
            self.tuples.append(path)
        elif kind == "code":
            if cur is _MISSING:
                raise ConfigError(f"checkpoint: {'.'.join(map(str, path))}: a closure made during the run; "
                                  "it cannot be rebuilt")
        elif kind == "container" and type(cur) is type(saved) and isinstance(cur, _CONTAINERS):
            if isinstance(cur, dict):
                cur.clear()
                cur.update(saved)
            elif isinstance(cur, list):
                cur[:] = saved
            else:  # set, deque
                cur.clear()
                (cur.update if isinstance(cur, set) else cur.extend)(saved)
        elif not _same(cur, saved):  # a plain value, a tuple of them, a frozen configuration
            self.put(path, saved)

    def finish(self) -> None:
        for path in reversed(self.tuples):  # the deepest first
            self.put(path, tuple(self.obj(path)))
        for path, target in self.aliases:  # a shared tuple: its holders get the tuple, not the list
            if self.obj(path) is not self.obj(target):
                self.put(path, self.obj(target))


def restore(root, state: dict) -> None:
    """Write ``state`` (from :func:`capture` of the same run) back into a fresh build of it."""
    r = _Restorer(root)
    for path, (kind, saved) in state.items():
        r.entry(path, kind, saved)
    r.finish()


def write(directory: Path, tick: int, rows: int, state: dict) -> None:
    """``checkpoint.pkl`` in ``directory``: written whole, synced, renamed over the last one."""
    part = Path(directory) / f".{CHECKPOINT}.part"
    with open(part, "wb") as fh:
        pickle.dump({"format": FORMAT, "tick": int(tick), "rows": int(rows), "state": state}, fh, protocol=pickle.HIGHEST_PROTOCOL)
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
        if self.every is None or self.clock() - self.last < self.every:
            return
        self.save(k)

    def save(self, k: int) -> None:
        rec = self.loop.rec
        rec.flush()  # the rows the checkpoint counts are on disk first
        try:
            state = capture(self.loop)
        except ConfigError as exc:  # said once; the run goes on, crash-safe but not resumable
            import sys

            print(f"mjquad: checkpoints off for this run: {exc}", file=sys.stderr)
            self.every = None
            return
        write(self.dir, k, rec.n, state)
        self.count += 1
        self.last = self.clock()
