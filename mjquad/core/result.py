"""The result of one run: recorded trajectories, status, channel counters and metrics.

Saved as a directory holding ``trajectory.npz`` (arrays) and ``summary.json`` (status, metrics,
provenance). A save writes into a temporary sibling directory and renames it into place, so a
reader never sees half a result.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from mjquad.core import metrics
from mjquad.core.errors import ConfigError

SCHEMA = "mjquad.result/1"
STATUSES = ("completed", "diverged", "interrupted")


@dataclasses.dataclass
class Result:
    """One run.

    Attributes:
        times: ``(T,)`` recording instants [s].
        states: ``(T, N, 12)`` thesis-order states [m, rad, m/s, rad/s].
        inputs: ``(T, N, 4)`` thesis inputs ``[T/m, phi_dd, theta_dd, psi_dd]`` held at each instant.
        actuators: ``(T, N, 4)`` thrust [N] and body torques [N m] sent to the plant.
        status: ``completed``, ``diverged`` or ``interrupted``.
        status_time: simulated time at which a run diverged or was interrupted [s], else None.
        reason: why it diverged (empty otherwise).
        plant: ``mujoco`` or ``reference``.
        cutoff: consensus cutoff for t_c [m].
        channels: per-channel arrays (receivers, senders, counters), each ``(E,)``.
        meta: provenance: scenario name, seed, versions, wall time, etc.
        extra: further recorded arrays (e.g. per-channel delays ``(T, E)``).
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

    @property
    def consensus_error(self) -> np.ndarray:
        """e_c(t) of (5.5) at each recording instant [m]."""
        return metrics.consensus_error(self.states)

    def metrics(self) -> dict:
        return metrics.summarize(self.times, self.states, self.actuators, self.cutoff)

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

    def save(self, out_dir: str | Path, force: bool = False) -> Path:
        """Write ``trajectory.npz`` and ``summary.json`` into ``out_dir`` atomically.

        The files go into a temporary sibling directory first. With ``force``, an earlier result at
        ``out_dir`` (and only a result: see :func:`check_output_dir`) is renamed aside, the new one
        renamed into place, and the old one removed only then; a failure at any point leaves the
        old result where it was and no temporary directory behind.
        """
        out = Path(out_dir)
        check_output_dir(out, force)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
        try:
            arrays = {
                "times": self.times,
                "states": self.states,
                "inputs": self.inputs,
                "actuators": self.actuators,
                **{f"channel_{k}": np.asarray(v) for k, v in self.channels.items()},
                **{f"extra_{k}": np.asarray(v) for k, v in self.extra.items()},
            }
            np.savez_compressed(tmp / "trajectory.npz", **arrays)
            (tmp / "summary.json").write_text(json.dumps(self.summary(), indent=2) + "\n")
            for name, content in self.meta.get("_files", {}).items():  # relative paths: str or bytes
                dest = tmp / name
                if dest.resolve().parent != tmp.resolve() and tmp.resolve() not in dest.resolve().parents:
                    raise ValueError(f"result file {name!r}: expected a path inside the result directory")
                dest.parent.mkdir(parents=True, exist_ok=True)
                dest.write_bytes(content) if isinstance(content, bytes) else dest.write_text(content)
            _swap_into_place(tmp, out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return out

    @classmethod
    def load(cls, out_dir: str | Path) -> "Result":
        """Read a saved result directory."""
        d = Path(out_dir)
        if not (d / "summary.json").is_file() or not (d / "trajectory.npz").is_file():
            raise ConfigError(f"result {str(d)!r}: expected a directory with summary.json and trajectory.npz")
        summary = json.loads((d / "summary.json").read_text())
        with np.load(d / "trajectory.npz") as z:
            arr = {k: z[k] for k in z.files}
        channels = {k[8:]: v for k, v in arr.items() if k.startswith("channel_")}
        extra = {k[6:]: v for k, v in arr.items() if k.startswith("extra_")}
        known = set(metrics.summarize(arr["times"][:2], arr["states"][:2], None, 1.0)) | {
            "schema", "status", "status_time", "reason", "plant", "sim_time", "n_agents", "channels",
            "peak_thrust", "peak_torque",
        }
        meta = {k: v for k, v in summary.items() if k not in known}
        return cls(
            times=arr["times"], states=arr["states"], inputs=arr["inputs"], actuators=arr["actuators"],
            status=summary["status"], status_time=summary.get("status_time"), reason=summary.get("reason", ""),
            plant=summary.get("plant", ""), cutoff=summary["cutoff"], channels=channels, meta=meta, extra=extra,
        )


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
