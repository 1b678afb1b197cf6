"""The result of one run: recorded trajectories, status, channel counters and metrics.

Saved as a directory holding ``summary.json`` (status, metrics, provenance) and the arrays,
either as one compressed ``trajectory.npz`` (an ordinary run) or, for a streamed run
(``mjquad run --stream``), as a folder ``trajectory/`` of one ``.npy`` file per array (``times``,
``states``, ``inputs``, ``actuators``, ``extra_<name>``, ``channel_<name>``), appended chunk by
chunk while the run goes. A save writes into a temporary sibling directory and renames it into
place, so a reader never sees half a result.

:meth:`Result.load` maps a streamed result's ``.npy`` files read-only (``np.load(mmap_mode="r")``)
instead of reading them, and :meth:`Result.metrics`, :meth:`Result.finite_rows` and
:meth:`Result.consensus_error` evaluate mapped arrays a block of rows at a time, giving back each
block's pages once read, so a 3600 s x 1 kHz result is summarised without being loaded whole.
"""

from __future__ import annotations

import dataclasses
import json
import math
import mmap
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from mjquad.core import metrics
from mjquad.core.errors import ConfigError

SCHEMA = "mjquad.result/1"
STATUSES = ("completed", "diverged", "interrupted", "collided", "failed")  # collided: mjquad/vehicles/contacts.py;
# failed: a stage produced a non-finite value, or MuJoCo raised (reason names which, the agent and the time)
NPZ = "trajectory.npz"  # an ordinary result's arrays
STREAM_DIR = "trajectory"  # a streamed result's arrays: one .npy per array
# The rendering layer (mjquad.viz.render, above this one) registers Result.frames and Result.video
# here when it is imported; ``mjquad.run``, ``mjquad.Result`` and the CLI import it.
_VIEWS: dict[str, Any] = {}


def provide_view(name: str, fn) -> None:
    """Register ``fn(result, **options)`` as ``Result.<name>`` (``frames`` or ``video``)."""
    _VIEWS[name] = fn


def _view(name: str):
    if name not in _VIEWS:
        raise ConfigError(f"Result.{name}() renders through mjquad.viz.render: import it first (import mjquad.viz.render)")
    return _VIEWS[name]


CHECKPOINT = "checkpoint.pkl"  # a streaming run's state for --resume (mjquad.sim.checkpoint)
PARTIAL = "partial.json"  # a streaming run's own record of itself, until it is saved (mjquad result check)
BLOCK_BYTES = 8 << 20  # bytes of a mapped array read at a time by the chunked evaluations


@dataclasses.dataclass
class Result:
    """One run.

    Attributes:
        times: ``(T,)`` recording instants [s].
        states: ``(T, N, 12)`` thesis-order states [m, rad, m/s, rad/s].
        inputs: ``(T, N, 4)`` thesis inputs ``[T/m, phi_dd, theta_dd, psi_dd]`` held at each instant.
        actuators: ``(T, N, 4)`` thrust [N] and body torques [N m] sent to the plant.
        status: one of :data:`STATUSES`.
        status_time: simulated time at which a run diverged or was interrupted [s], else None.
        reason: why it diverged (empty otherwise).
        plant: ``mujoco`` or ``reference``.
        cutoff: consensus cutoff for t_c [m].
        channels: per-channel arrays (receivers, senders, counters), each ``(E,)``.
        meta: provenance: scenario name, seed, versions, wall time, etc.
        extra: further recorded arrays (e.g. per-channel delays ``(T, E)``; in rotor mode
            ``rotor_commands`` and ``rotor_thrusts`` ``(T, N, 4)`` [N], commanded and actual, and
            ``saturated`` ``(T, N)``: any rotor command at or beyond [0, f_max]; saved as
            ``extra_<name>`` in trajectory.npz).
        storage: the directory whose ``trajectory/*.npy`` the arrays are memory-mapped from (a
            streamed run or a loaded streamed result), else None (arrays in memory).
    """

    times: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    actuators: np.ndarray
    status: str
    status_time: float | None
    reason: str
    plant: str
    cutoff: float
    channels: dict = dataclasses.field(default_factory=dict)
    meta: dict = dataclasses.field(default_factory=dict)
    extra: dict = dataclasses.field(default_factory=dict)
    storage: Path | None = dataclasses.field(default=None, repr=False, compare=False)

    @property
    def mapped(self) -> bool:
        """True when the arrays are memory-mapped from files (evaluated block by block)."""
        return isinstance(self.states, np.memmap)

    @property
    def consensus_error(self) -> np.ndarray:
        """e_c(t) of (5.5) at each recording instant [m]."""
        f = self.formation
        if not self.mapped:
            return metrics.consensus_error(self.states, f)
        return np.concatenate([metrics.consensus_error(b, f) for _, b in blocks(self.states)] or [np.zeros(0)])

    @property
    def formation(self) -> dict | None:
        """``{"offsets", "frame"}`` of a formation run (``meta["formation"]``): its errors are
        formation errors (each follower's distance from leader + offset); None otherwise."""
        return self.meta.get("formation")

    def metrics(self) -> dict:
        if not self.mapped:
            out = metrics.summarize(self.times, self.states, self.actuators, self.cutoff, self.formation)
        else:
            out = summarize_blocks(self.times, self.states, self.actuators, self.cutoff, formation=self.formation)
        return {**out, **rotor_summary(self.extra)}

    def finite_rows(self) -> int:
        """Number of leading samples with finite states (a diverged run may end in inf/nan); of a
        memory-mapped result (read-only) counted once and kept."""
        cached = self.__dict__.get("_finite_rows")
        if cached is not None and cached[0] is self.states:
            return cached[1]
        n = len(self.states)
        for start, b in blocks(self.states):
            bad = np.nonzero(~np.all(np.isfinite(b.reshape(len(b), -1)), axis=1))[0]
            if bad.size:
                n = start + int(bad[0])
                break
        if self.mapped:
            self.__dict__["_finite_rows"] = (self.states, n)
        return n

    def frames(self, **options) -> np.ndarray:
        """Every video frame, ``(F, H, W, 3)`` uint8, carrying the frame rate that
        ``mediapy.show_video(result.frames())`` plays it at; ``options``: the video's
        (``mjquad.viz.render.RenderOptions``: width, height, fps, speed, camera...)."""
        return _view("frames")(self, **options)

    def video(self, path: str | Path | None = None, **options):
        """The H.264 video of the run (``mjquad.viz.render.Video``): shown inline as the last
        line of a notebook cell, played by ``mediapy.show_video``, written to ``path`` if given."""
        return _view("video")(self, path, **options)

    def decimation(self, max_points: int, n: int | None = None) -> np.ndarray:
        """Indices of at most about ``max_points`` samples evenly spread over the first ``n``
        (default all), the first and the last included: every sample when there are few enough."""
        return decimation(len(self.times) if n is None else n, max_points)

    def summary(self) -> dict:
        """JSON-ready summary (schema ``mjquad.result/1``)."""
        m = self.metrics()
        out = {
            "schema": SCHEMA,
            "status": self.status,
            "status_time": self.status_time,
            "reason": self.reason,
            "plant": self.plant,
            **m,
            "sim_time": float(self.times[-1]) if self.times.size else 0.0,
            "n_agents": int(self.states.shape[1]) if self.states.ndim == 3 else 0,
            "channels": {k: np.asarray(v).tolist() for k, v in self.channels.items()},
            **self.meta,
        }
        return _clean(out)

    def save(self, out_dir: str | Path, force: bool = False, pack: bool = False) -> Path:
        """Write ``trajectory.npz`` and ``summary.json`` into ``out_dir`` atomically.

        The files go into a temporary sibling directory first. With ``force``, an earlier result at
        ``out_dir`` (and only a result: see :func:`check_output_dir`) is renamed aside, the new one
        renamed into place, and the old one removed only then; a failure at any point leaves the
        old result where it was and no temporary directory behind.

        ``pack``: a memory-mapped result is written as ``trajectory.npz`` like an in-memory one (the
        CLI streams every run for crash safety, and packs those the user did not ask to stream);
        its arrays are read into memory then.
        """
        out = Path(out_dir)
        check_output_dir(out, force)
        out.parent.mkdir(parents=True, exist_ok=True)
        if self.storage is not None and self.mapped and not pack:
            return self._save_streamed(out)
        streamed_into = self._unmap() if self.storage is not None and pack else None
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
        record = None  # the streamed folder's partial.json while the packed copy is renamed into place
        try:
            arrays = {
                "times": self.times,
                "states": self.states,
                "inputs": self.inputs,
                "actuators": self.actuators,
                **{f"channel_{k}": np.asarray(v) for k, v in self.channels.items()},
                **{f"extra_{k}": np.asarray(v) for k, v in self.extra.items()},
            }
            np.savez_compressed(tmp / NPZ, **arrays)
            self._write_rest(tmp)
            if streamed_into is not None and (streamed_into / PARTIAL).is_file():
                # the packed copy, whole, is the run's record from here: a kill before its rename
                # leaves it as a finished save (unrenamed_save) that recover and --resume move into place
                record = (streamed_into / PARTIAL).read_bytes()
                (streamed_into / PARTIAL).unlink()
            _swap_into_place(tmp, out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            if record is not None:
                (streamed_into / PARTIAL).write_bytes(record)  # the samples stay a killed run's to resume
            raise
        if streamed_into is not None:  # only once the packed copy is in place: a kill before keeps the samples
            shutil.rmtree(streamed_into, ignore_errors=True)
        return out

    def _unmap(self) -> Path | None:
        """Read a streamed result's arrays into memory; the folder it streamed into when that is a
        hidden ``.NAME.*.tmp`` sibling (for the caller to remove), else None (never a saved result)."""
        for name in ("times", "states", "inputs", "actuators"):
            setattr(self, name, np.array(getattr(self, name)))
        self.extra = {k: np.array(v) for k, v in self.extra.items()}
        src, self.storage = Path(self.storage), None
        return src if src.name.startswith(".") and src.name.endswith(".tmp") else None

    def _save_streamed(self, out: Path) -> Path:
        """Save a memory-mapped result: its ``trajectory/`` folder is renamed into place when it is
        a temporary sibling of ``out`` (the run streamed there), else copied file by file.

        A failure leaves an earlier result at ``out`` as it was; the folder the run streamed into
        (a hidden sibling, never taken for the result) is kept, so a long run's samples survive it."""
        src = Path(self.storage)
        own = src.parent.resolve() == out.parent.resolve() and src.name.startswith(f".{out.name}.") and src.name.endswith(".tmp")
        tmp = src if own else Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
        try:
            if not own:
                (tmp / STREAM_DIR).mkdir()
                for f in sorted((src / STREAM_DIR).glob("*.npy")):
                    if not f.name.startswith("channel_"):
                        shutil.copyfile(f, tmp / STREAM_DIR / f.name)  # streamed by the OS, never loaded
            for k, v in self.channels.items():  # each written whole, then renamed: a kill leaves no half file
                part = tmp / STREAM_DIR / f".channel_{k}.part"
                with open(part, "wb") as fh:
                    np.save(fh, np.asarray(v))
                os.replace(part, tmp / STREAM_DIR / f"channel_{k}.npy")
            self._write_rest(tmp)
            (tmp / CHECKPOINT).unlink(missing_ok=True)  # not one to resume (a kill here: resumed from the start)
            (tmp / PARTIAL).unlink(missing_ok=True)  # a saved result, not a run's unfinished folder
            _swap_into_place(tmp, out)
        except BaseException:
            if not own:
                shutil.rmtree(tmp, ignore_errors=True)
            raise
        self.storage = out  # the mapped files moved with the folder (open mappings stay valid)
        return out

    def _write_rest(self, tmp: Path) -> None:
        """The result's own files (``meta['_files']``) into ``tmp``, then summary.json: each written
        whole and renamed, summary.json last (a folder holding it holds the whole result)."""
        for name, content in self.meta.get("_files", {}).items():  # relative paths: str or bytes
            dest = tmp / name
            if dest.resolve().parent != tmp.resolve() and tmp.resolve() not in dest.resolve().parents:
                raise ValueError(f"result file {name!r}: expected a path inside the result directory")
            dest.parent.mkdir(parents=True, exist_ok=True)
            # whole, then renamed: a save into the folder the run streamed into replaces the
            # scenario.toml a kill's resume reads, and a kill mid-write must not leave it cut short
            part = dest.with_name(f".{dest.name}.part")
            part.write_bytes(content) if isinstance(content, bytes) else part.write_text(content)
            os.replace(part, dest)
        part = tmp / ".summary.json.part"
        part.write_text(json.dumps(self.summary(), indent=2) + "\n")
        os.replace(part, tmp / "summary.json")

    @classmethod
    def load(cls, out_dir: str | Path) -> "Result":
        """Read a saved result directory; a streamed one's arrays are memory-mapped, not read.

        The folder a streamed run was writing into when it was killed (``partial.json``, no
        ``summary.json``) loads too: the samples written so far, status ``interrupted``, the reason
        saying where they stop (``meta["partial"]``: the run's own record)."""
        d = Path(out_dir)
        streamed = (d / STREAM_DIR).is_dir()
        if streamed and (d / PARTIAL).is_file():  # removed only as a save renames the folder into place
            return cls._load_partial(d)
        if not (d / "summary.json").is_file() or not ((d / NPZ).is_file() or streamed):
            raise ConfigError(f"result {str(d)!r}: expected a directory with summary.json and trajectory.npz "
                              "(or trajectory/ of a streamed run)")
        summary = json.loads((d / "summary.json").read_text())
        if streamed:
            arr = load_arrays(d / STREAM_DIR)
        else:
            with np.load(d / NPZ) as z:
                arr = {k: z[k] for k in z.files}
        channels = {k[8:]: v for k, v in arr.items() if k.startswith("channel_")}
        extra = {k[6:]: v for k, v in arr.items() if k.startswith("extra_")}
        known = set(metrics.summarize(arr["times"][:2], arr["states"][:2], None, 1.0)) | {
            "schema", "status", "status_time", "reason", "plant", "sim_time", "n_agents", "channels",
            "peak_thrust", "peak_torque", *ROTOR_SUMMARY,
        }
        meta = {k: v for k, v in summary.items() if k not in known}
        return cls(
            times=arr["times"], states=arr["states"], inputs=arr["inputs"], actuators=arr["actuators"],
            status=summary["status"], status_time=summary.get("status_time"), reason=summary.get("reason", ""),
            plant=summary.get("plant", ""), cutoff=summary["cutoff"], channels=channels, meta=meta, extra=extra,
            storage=d if streamed else None,
        )


    @classmethod
    def _load_partial(cls, d: Path) -> "Result":
        try:
            info = json.loads((d / PARTIAL).read_text())
            names = [f.stem for f in sorted((d / STREAM_DIR).glob("*.npy")) if not f.name.startswith("channel_")]
            arr = load_arrays(d / STREAM_DIR, names=names)
            if not {"times", "states", "inputs", "actuators"} <= set(arr):
                raise ValueError("its trajectory/ lacks the recorded arrays")
        except (OSError, ValueError) as exc:
            raise ConfigError(f"result {str(d)!r}: a run's unfinished folder that cannot be read ({exc})") from None
        # a kill between the headers of one flush (each file's header is rewritten in turn) leaves
        # files a chunk apart: every array is cut to the rows all of them hold
        n = min(len(a) for a in arr.values())
        arr = {k: a[:n] if len(a) > n else a for k, a in arr.items()}  # unsliced: still mapped (a[:0] is not)
        times = arr["times"]
        last = float(times[-1]) if len(times) else None
        until = "before its first sample" if last is None else f"after t = {last:g} s"
        reason = f"the run stopped {until} of {info.get('duration', float('nan')):g} s without saving (killed or crashed)"
        extra = {k[6:]: v for k, v in arr.items() if k.startswith("extra_")}
        return cls(times=times, states=arr["states"], inputs=arr["inputs"], actuators=arr["actuators"],
                   status="interrupted", status_time=last, reason=reason, plant=info.get("plant", ""),
                   cutoff=float(info.get("cutoff", 0.1)), channels={}, extra=extra, storage=d,
                   meta={"scenario": info.get("scenario"), "partial": info})


ROTOR_SUMMARY = ("saturated_fraction", "peak_rotor_thrust")


def rotor_summary(extra: dict) -> dict:
    """``saturated_fraction``: the fraction of recorded samples at which any rotor of any vehicle
    is at or beyond its limit; ``peak_rotor_thrust``: the largest actual rotor thrust [N]. Empty
    without rotor records (a wrench-mode run). Block by block for mapped arrays."""
    if "saturated" not in extra or "rotor_thrusts" not in extra:
        return {}
    sat, f = extra["saturated"], extra["rotor_thrusts"]
    if len(sat) == 0:
        return {"saturated_fraction": None, "peak_rotor_thrust": None}
    hits = sum(int(b.reshape(len(b), -1).any(axis=1).sum()) for _, b in blocks(sat))
    peaks = [np.nanmax(b) for _, b in blocks(f) if np.isfinite(b).any()]
    return {"saturated_fraction": hits / len(sat), "peak_rotor_thrust": float(max(peaks)) if peaks else None}


def load_arrays(folder: str | Path, names=None) -> dict[str, np.ndarray]:
    """The ``.npy`` files of a streamed result's ``trajectory/`` (all, or ``names``), mapped
    read-only (channel counters, a few numbers each, are read)."""
    folder = Path(folder)
    files = sorted(folder.glob("*.npy")) if names is None else [folder / f"{n}.npy" for n in names]
    out = {}
    for f in files:
        try:
            a = np.load(f, mmap_mode=None if f.name.startswith("channel_") else "r")
        except (OSError, ValueError, EOFError) as exc:  # EOFError: an empty file
            raise ConfigError(f"result array {str(f)!r}: not a readable .npy file ({exc or type(exc).__name__})") from None
        out[f.stem] = a
    for k in ("times", "states", "inputs", "actuators"):
        if names is None and k not in out:
            raise ConfigError(f"result {str(folder.parent)!r}: trajectory/{k}.npy is missing")
    return out


def _release(a: np.ndarray) -> None:
    """Give back the pages of a memory-mapped array that were read (they stay in the page cache,
    not in this process's resident memory)."""
    mm = getattr(a, "_mmap", None)
    if mm is not None and hasattr(mmap, "MADV_DONTNEED"):
        try:
            mm.madvise(mmap.MADV_DONTNEED)
        except (OSError, ValueError):
            pass


def blocks(a: np.ndarray, block_bytes: int | None = None, multiple: int = 1):
    """``(start, rows)`` blocks of ``a`` along its first axis (a multiple of ``multiple`` rows each),
    each read into memory; the pages of a memory-mapped ``a`` are given back after each block."""
    row = max(1, int(np.prod(a.shape[1:], dtype=np.int64)) * a.dtype.itemsize)
    rows = max(1, int(BLOCK_BYTES if block_bytes is None else block_bytes) // row)
    rows = max(multiple, rows // multiple * multiple)
    for start in range(0, len(a), rows):
        b = np.array(a[start : start + rows])
        _release(a)
        yield start, b


def decimation(n: int, max_points: int) -> np.ndarray:
    """Indices of at most about ``max_points`` of ``n`` samples, evenly strided, first and last kept."""
    if n <= max_points:
        return np.arange(n)
    step = -(-n // max(1, max_points - 1))
    idx = np.arange(0, n, step)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def take(a: np.ndarray, idx: np.ndarray, group: int = 256) -> np.ndarray:
    """``a[idx]`` in memory. From a memory-mapped ``a``, ``group`` rows at a time with the pages
    given back in between: the kernel maps the pages around each one read (fault-around), so
    20 000 rows strided over a 1.4 GB file would otherwise map most of it."""
    if getattr(a, "_mmap", None) is None:
        return np.asarray(a[idx])
    idx = np.asarray(idx)
    out = np.empty((len(idx), *a.shape[1:]), dtype=a.dtype)
    for g in range(0, len(idx), group):
        out[g : g + group] = a[idx[g : g + group]]
        _release(a)
    return out


def release_pages(a: np.ndarray) -> None:
    """Give back the pages of a memory-mapped ``a`` read so far (no-op for an array in memory)."""
    _release(a)


def summarize_blocks(times, states, controls, cutoff: float, block_bytes: int | None = None,
                     formation: dict | None = None) -> dict:
    """:func:`metrics.summarize` evaluated a block of rows at a time: the same numbers, bit for bit
    (per-row quantities are computed row by row either way; the rest are maxima and minima, which
    do not depend on grouping, and the l2-norm's sum, taken over the whole (T,) series at once).

    Held at once: the (T,) error series and the l2-norm's (T-1,) terms, one block of rows, and
    metrics.min_separation's own chunk of differences (about 32 MB)."""
    import warnings

    T = len(times)
    n = states.shape[-2] if states.ndim >= 2 else 0
    err = np.empty(T)
    tilt_max, late_max, sep, thrust, torque = [], [], np.inf, [], []
    half = 0.5 * times[-1] if T else 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN blocks: NaN, as over the whole
        for start, b in blocks(states, block_bytes):
            err[start : start + len(b)] = metrics.consensus_error(b, formation)
            tl = metrics.tilt(b)
            tilt_max.append(np.nanmax(tl))
            lt = tl[np.asarray(times[start : start + len(b)]) >= half]
            _release(times)
            if lt.size:
                late_max.append(np.nanmax(lt))
        if n >= 2:
            # metrics.min_separation skips a whole chunk of 2**22 // (3 N^2) frames whose minimum is
            # NaN: blocks of exactly one such chunk (positions only) give the same minimum.
            per = metrics.separation_chunk(n)
            for _, p in blocks(states[:, :, :3], 1, multiple=per):
                sep = min(sep, metrics.min_separation(p))
        if controls is not None and controls.size:
            for _, c in blocks(controls, block_bytes):
                thrust.append(np.nanmax(c[..., 0]))
                torque.append(np.nanmax(np.abs(c[..., 1:4]), axis=(0, 1)))
        tilt_all = np.nanmax(np.array(tilt_max)) if tilt_max else None
        late_all = np.nanmax(np.array(late_max)) if late_max else None
    finite = np.isfinite(err)
    any_finite = bool(finite.any())
    if finite.all():
        tf, ef = times, err  # the same values as times[finite], err[finite], without copies
    else:
        tf, ef = np.asarray(times)[finite], err[finite]
    del finite
    out = {
        "cutoff": float(cutoff),
        "t_c": metrics.consensus_time(tf, ef, cutoff) if any_finite else None,
        "l2_norm": _l2_norm_blocks(tf, ef) if any_finite else None,
        "final_error": float(ef[-1]) if any_finite else None,
        "max_error": float(ef.max()) if any_finite else None,
        "max_tilt_deg": float(np.degrees(tilt_all)) if states.size else None,
        "late_max_tilt_deg": float(np.degrees(late_all)) if states.size else None,
        "min_separation": float(sep),
    }
    if controls is not None and controls.size:
        out["peak_thrust"] = float(np.nanmax(np.array(thrust)))
        out["peak_torque"] = [float(v) for v in np.nanmax(np.stack(torque), axis=0)]
    return out


def _l2_norm_blocks(times, error, rows: int = 1 << 18) -> float:
    """:func:`metrics.l2_norm` with its (T-1,) trapezoid terms computed a block at a time into one
    array (each term by the same operations) and summed at once, as there: the same float, without
    its three (T,) temporaries."""
    if times.size < 2:
        return 0.0
    terms = np.empty(times.size - 1)
    for i in range(0, times.size - 1, rows):
        j = min(i + rows, times.size - 1)
        terms[i:j] = metrics.l2_terms(np.asarray(times[i : j + 1]), error[i : j + 1])
        _release(times)
    return float(np.sqrt(np.sum(terms)))


def unrenamed_save(path: str | Path) -> bool:
    """True when ``path`` (a hidden ``.NAME.*.tmp`` folder) holds a whole saved result that was
    killed before its rename into place: its summary.json (written last) and no partial.json."""
    return is_result_dir(path) and not (Path(path) / PARTIAL).is_file()


def is_result_dir(path: str | Path) -> bool:
    """True when ``path`` is a directory holding an mjquad result (``summary.json`` of schema ``mjquad.result/1``)."""
    summary = Path(path) / "summary.json"
    try:
        data = json.loads(summary.read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(data, dict) and data.get("schema") == SCHEMA


def _protected(p: Path) -> str | None:
    """Why ``p`` may never be replaced (the file-system root, the home directory, the working directory
    or one of its parents), or None."""
    try:
        real = p.resolve()
    except OSError:
        return None
    if real == Path(real.anchor):
        return "the file-system root"
    home = os.environ.get("HOME")
    if home and real == Path(home).resolve():
        return "the home directory"
    cwd = Path.cwd().resolve()
    if real == cwd or real in cwd.parents:
        return "the working directory or one of its parents"
    return None


def writer_alive(info: dict) -> bool | None:
    """Whether the process that wrote a streaming run's ``partial.json`` (``info``) still runs:
    None when that cannot be told from here (another host's, or no pid)."""
    import socket

    if info.get("host") != socket.gethostname():
        return None
    try:
        pid = int(info["pid"])
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, KeyError, ValueError, TypeError, OverflowError):
        return None
    try:  # Linux: a killed process not yet reaped (a zombie) writes nothing
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rpartition(")")[2].split()[:1] != ["Z"]


def check_output_dir(out: str | Path, force: bool, accept=is_result_dir, kind: str = "an mjquad result",
                     flag: str = "--out") -> None:
    """Refuse an output directory that would overwrite something not ours.

    A missing or empty directory is fine. A non-empty one needs ``force``, and even then only a
    directory that ``accept`` recognises (by default: an earlier mjquad result, whose
    ``summary.json`` has schema ``mjquad.result/1``) may be replaced; anything else, or the root,
    the home directory and the working directory, is refused with a one-line ConfigError and left
    untouched.
    """
    p = Path(out)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{flag} {str(p)!r}: exists and is not a directory")
    if not p.is_dir():
        return
    why = _protected(p)  # even empty: a result is swapped in by renaming, which these must never undergo
    if why:
        raise ConfigError(f"{flag} {str(p)!r}: is {why}; mjquad never replaces it (choose a new directory)")
    try:
        empty = not any(p.iterdir())
    except OSError as exc:
        raise ConfigError(f"{flag} {str(p)!r}: cannot read the directory ({exc.strerror})") from None
    if empty:
        return
    if not force:
        raise ConfigError(f"{flag} {str(p)!r}: directory is not empty; pass --force to replace {kind} there")
    if not accept(p):
        raise ConfigError(f"{flag} {str(p)!r}: directory is not empty and does not hold {kind}; --force replaces "
                          f"only {kind}, so nothing was written or deleted (choose a new or empty directory)")


def _swap_into_place(new: Path, out: Path) -> None:
    """Rename directory ``new`` to ``out``; an existing ``out`` is renamed aside first and removed last."""
    if not os.path.lexists(out):
        os.replace(new, out)
        return
    aside = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
    os.rmdir(aside)  # a unique name on the same file system; rename needs it free
    os.replace(out, aside)
    try:
        os.replace(new, out)
    except BaseException:
        os.replace(aside, out)  # put the old result back
        raise
    if aside.is_symlink():  # --out was a link to a result: drop the link, not its target
        aside.unlink()
    else:
        shutil.rmtree(aside, ignore_errors=True)


def _clean(x: Any) -> Any:
    """JSON-safe: numpy scalars to Python, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items() if not str(k).startswith("_")}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    return x
