"""Recorders: the loop's samples at the recording rate, in memory or streamed to disk.

:class:`Recorder` preallocates every sample of the run in memory (the default: small runs, and
the arrays the golden numbers are computed from). :class:`StreamRecorder` keeps one chunk of
samples in memory and appends each full chunk to one ``.npy`` file per array (the format of
:mod:`mjquad.core.result`'s streamed results), so memory stays flat however long the run.

Why one appended ``.npy`` per array, not a preallocated memory map or chunk files: a chunk is
written with ``os.pwrite`` (no mapping, so the run's resident memory is one chunk, not the
page cache of a growing file mapped into it); after each chunk the file's fixed-size header is
rewritten with the rows written so far, so every file is a valid ``.npy`` at every chunk boundary
(even after a hard kill, the temporary directory holds readable arrays); and a finished file is
what ``np.load(..., mmap_mode="r")`` maps directly, with no index of chunks to stitch.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import tempfile
import time
from pathlib import Path

import numpy as np

from mjquad.core.errors import ConfigError
from mjquad.core.result import PARTIAL, STREAM_DIR, load_arrays

CHUNK_BYTES = 4 << 20  # bytes of samples (all arrays together) buffered before a chunk is written ...
CHUNK_ROWS = 4096  # ... and at most this many rows (preflight.STREAM_CHUNK_ROWS counts on it)
HEADER_BYTES = 128  # a streamed .npy header, fixed so that it is rewritten in place as rows are added
AUTO_STREAM_BYTES = 1 << 30  # the CLI streams on its own past this estimated recording size
FLUSH_SECONDS = 1.0  # wall time between flushes at most: a killed run loses at most this much of its samples


def _row_shapes(n_agents: int, n_channels: int, extras: dict | None = None) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Per-sample shape and dtype of each recorded array (``extra_*`` files hold Result.extra)."""
    f8, b1 = np.dtype(np.float64), np.dtype(np.bool_)
    out = {"times": ((), f8), "states": ((n_agents, 12), f8), "inputs": ((n_agents, 4), f8),
           "actuators": ((n_agents, 4), f8), "extra_delays": ((n_channels,), f8), "extra_lost": ((n_channels,), b1)}
    out.update({f"extra_{k}": (tuple(shape), np.dtype(dt)) for k, (shape, dt) in (extras or {}).items()})
    return out


def rotor_extras(n_agents: int) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """The rotor records of a rotor-mode run: commanded and actual rotor thrusts [N], and
    whether any rotor command is at its limit."""
    return {"rotor_commands": ((n_agents, 4), np.dtype(np.float64)), "rotor_thrusts": ((n_agents, 4), np.dtype(np.float64)),
            "saturated": ((n_agents,), np.dtype(np.bool_))}


def sample_count(duration: float, control_rate: float, controls_per_record: int) -> int:
    """Samples a run records at most: every record tick and the final tick."""
    return int(round(duration * control_rate)) // controls_per_record + 2


def estimate_bytes(n_samples: int, n_agents: int, n_channels: int, extras: dict | None = None) -> int:
    """Bytes the recording of ``n_samples`` samples holds (what :class:`Recorder` preallocates)."""
    row = sum(int(np.prod(shape, dtype=np.int64)) * dt.itemsize
              for shape, dt in _row_shapes(n_agents, n_channels, extras).values())
    return int(n_samples) * row


def recording_bytes(scenario, topology) -> int:
    """Bytes the in-memory recording of ``scenario`` on ``topology`` would preallocate (the rotor
    records included in rotor mode)."""
    n = sample_count(scenario.duration, scenario.control_rate, scenario.controls_per_record)
    extras = rotor_extras(topology.n_agents) if getattr(scenario.fleet, "actuation", "wrench") == "rotors" else None
    if getattr(getattr(scenario, "wind", None), "enabled", False):
        extras = {**(extras or {}), **wind_extras(topology.n_agents)}
    return estimate_bytes(n, topology.n_agents, topology.n_channels, extras)


def wind_extras(n_agents: int) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """The record of a run with ``[wind]``: the wind at each vehicle [m/s], world frame."""
    return {"wind": ((n_agents, 3), np.dtype(np.float64))}


def observer_extras(n_agents: int) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """The record of a run with ``[observer]``: estimate minus truth, position [m] then velocity [m/s]."""
    return {"observer_error": ((n_agents, 6), np.dtype(np.float64))}


class Recorder:
    """Samples of the loop at the recording rate, preallocated for the whole run.

    ``extras``: further per-sample arrays, name -> (shape, dtype), given to :meth:`add` as a
    dict and returned in ``Result.extra`` (a sample without them: NaN, or False for booleans).
    """

    def __init__(self, n: int, n_agents: int, n_channels: int, overdue: float, extras: dict | None = None):
        self.times = np.zeros(n)
        self.states = np.zeros((n, n_agents, 12))
        self.inputs = np.zeros((n, n_agents, 4))
        self.actuators = np.zeros((n, n_agents, 4))
        self.delays = np.zeros((n, n_channels))
        self.lost = np.zeros((n, n_channels), dtype=bool)
        self.extras = {k: np.full((n, *shape), _blank(dt), dtype=dt) for k, (shape, dt) in (extras or {}).items()}
        self.overdue = overdue  # age [s] beyond which a channel counts as losing packets
        self.n = 0
        self.storage = None  # in memory: no directory behind the arrays

    def _row(self, r: int, t: float, state: np.ndarray, cmd, delivery, extra=None) -> None:
        self.times[r], self.states[r] = t, state
        if extra:
            for k, v in extra.items():
                self.extras[k][r] = v
        if cmd is not None:  # a diverged tick records its state only
            self.inputs[r] = np.nan if cmd.u is None else cmd.u  # a controller without thesis inputs: NaN
            self.actuators[r], self.delays[r] = cmd.actuators, delivery.delays
            self.lost[r] = delivery.delays > self.overdue

    def add(self, t: float, state: np.ndarray, cmd, delivery, extra: dict | None = None) -> None:
        r = self.n
        self._row(r, t, state, cmd, delivery, extra)
        self.n = r + 1

    def arrays(self) -> dict:
        k = slice(0, self.n)
        return {"times": self.times[k], "states": self.states[k], "inputs": self.inputs[k], "actuators": self.actuators[k],
                "extra": {"delays": self.delays[k], "lost": self.lost[k], **{n: a[k] for n, a in self.extras.items()}}}

    def discard(self) -> None:
        """Drop what was recorded (the run failed)."""


def _blank(dtype) -> object:
    return False if np.dtype(dtype) == np.bool_ else np.nan


def npy_header(dtype: np.dtype, shape: tuple[int, ...]) -> bytes:
    """A version 1.0 ``.npy`` header of exactly HEADER_BYTES bytes for a C-order array."""
    d = {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)), "fortran_order": False, "shape": tuple(int(s) for s in shape)}
    text = repr(d)
    width = HEADER_BYTES - 10 - 1  # magic (6) + version (2) + length (2); the text ends in a newline
    if len(text) > width:
        raise ValueError(f"shape {shape}: too long for a {HEADER_BYTES}-byte .npy header")
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", width + 1) + (text.ljust(width) + "\n").encode("latin1")


class StreamRecorder(Recorder):
    """Samples buffered one chunk at a time and appended to ``<dir>/trajectory/<name>.npy``.

    ``directory`` is created here (a fresh temporary one when None; callers pass a temporary
    sibling of the output directory, so that saving the result is a rename). ``arrays()`` writes
    the last partial chunk, truncates each file to its rows and returns the arrays memory-mapped
    read-only. ``discard()`` removes the directory.
    """

    def __init__(self, n_agents: int, n_channels: int, overdue: float, directory: str | os.PathLike | None = None,
                 chunk_bytes: int | None = None, extras: dict | None = None, keep: int | None = None):
        """``keep``: resume into ``directory``, whose files hold at least this many rows (a
        checkpoint's): they are cut back to them and appended to from there."""
        self.shapes = _row_shapes(n_agents, n_channels, extras)
        row = sum(int(np.prod(shape, dtype=np.int64)) * dt.itemsize for shape, dt in self.shapes.values())
        rows = max(1, min(CHUNK_ROWS, int(CHUNK_BYTES if chunk_bytes is None else chunk_bytes) // row))
        super().__init__(rows, n_agents, n_channels, overdue, extras)
        self.temporary = directory is None  # removed with the Result (a saved copy stays)
        self.dir = Path(tempfile.mkdtemp(prefix="mjquad-stream-")) if directory is None else Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        (self.dir / STREAM_DIR).mkdir(exist_ok=True)
        self.storage = self.dir
        self.rows = rows
        self.written = self.n = keep or 0  # rows on disk (and in every header)
        self._flushed = time.monotonic()
        self._fds: dict[str, int] = {}
        for name, (shape, dt) in self.shapes.items():
            path = self.dir / STREAM_DIR / f"{name}.npy"
            fd = os.open(path, os.O_RDWR | os.O_CREAT | (0 if keep else os.O_TRUNC), 0o644)
            self._fds[name] = fd
            if keep:
                row_bytes = int(np.prod(shape, dtype=np.int64)) * dt.itemsize
                if os.fstat(fd).st_size < HEADER_BYTES + keep * row_bytes:
                    raise ConfigError(f"{path}: holds fewer than the checkpoint's {keep} rows; it cannot be resumed")
                os.ftruncate(fd, HEADER_BYTES + keep * row_bytes)
            os.pwrite(fd, npy_header(dt, (self.written, *shape)), 0)

    def _buffers(self) -> dict[str, np.ndarray]:
        return {"times": self.times, "states": self.states, "inputs": self.inputs, "actuators": self.actuators,
                "extra_delays": self.delays, "extra_lost": self.lost, **{f"extra_{k}": a for k, a in self.extras.items()}}

    def add(self, t: float, state: np.ndarray, cmd, delivery, extra: dict | None = None) -> None:
        r = self.n - self.written
        self.inputs[r] = 0.0  # a reused buffer row: what a diverged tick leaves unset reads as at first
        self.actuators[r], self.delays[r], self.lost[r] = 0.0, 0.0, False
        for a in self.extras.values():
            a[r] = _blank(a.dtype)
        self._row(r, t, state, cmd, delivery, extra)
        self.n += 1
        if self.n - self.written == self.rows or time.monotonic() - self._flushed > FLUSH_SECONDS:
            self.flush()

    def flush(self) -> None:
        """Append the buffered rows to every file, then record the new length in every header,
        times.npy's last.

        Idempotent: rows are written at their own offsets, so a flush interrupted part way is
        simply done again by the next one."""
        k = self.n - self.written
        if k <= 0 or not self._fds:
            return
        bufs = self._buffers()
        for name, (shape, dt) in self.shapes.items():
            row_bytes = int(np.prod(shape, dtype=np.int64)) * dt.itemsize
            os.pwrite(self._fds[name], np.ascontiguousarray(bufs[name][:k]).data.cast("B"),
                      HEADER_BYTES + self.written * row_bytes)
        # times.npy's header last: once it counts a row, every other file holds that row too (what
        # a reader polling times.npy sees is already readable from all of them)
        for name in sorted(self.shapes, key=lambda name: name == "times"):
            shape, dt = self.shapes[name]
            os.pwrite(self._fds[name], npy_header(dt, (self.n, *shape)), 0)
        self.written = self.n
        self._flushed = time.monotonic()

    def write_partial(self, info: dict, files: dict[str, str]) -> None:
        """``partial.json`` (what run this is, and whose process) and ``files`` (e.g. the scenario)
        into the directory before the first tick, each written whole and renamed: after a kill, the
        directory says what it holds (``mjquad result check``)."""
        for name, text in {**files, PARTIAL: json.dumps(info, indent=1) + "\n"}.items():
            tmp = self.dir / f".{name}.tmp"
            tmp.write_text(text)
            os.replace(tmp, self.dir / name)

    def close(self) -> None:
        """Write what is buffered, cut every file to its rows and close it."""
        if not self._fds:
            return
        self.flush()
        for name, (shape, dt) in self.shapes.items():
            row_bytes = int(np.prod(shape, dtype=np.int64)) * dt.itemsize
            os.ftruncate(self._fds[name], HEADER_BYTES + self.written * row_bytes)
            os.close(self._fds.pop(name))

    def arrays(self) -> dict:
        self.close()
        arr = load_arrays(self.dir / STREAM_DIR, names=self.shapes)
        return {"times": arr["times"], "states": arr["states"], "inputs": arr["inputs"], "actuators": arr["actuators"],
                "extra": {k[6:]: v for k, v in arr.items() if k.startswith("extra_")}}

    def discard(self) -> None:
        for fd in self._fds.values():
            os.close(fd)
        self._fds.clear()
        shutil.rmtree(self.dir, ignore_errors=True)


def stream_directory(stream) -> Path | None:
    """Where a run streams to: ``stream`` True: a fresh temporary directory (None here); a path:
    a new hidden temporary sibling of that output directory (so saving there is a rename)."""
    if stream is True:
        return None
    if isinstance(stream, (str, os.PathLike)):
        out = Path(stream)
        out.parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    raise ConfigError(f"stream = {stream!r}: expected False, True or the output directory the result will be saved to")
