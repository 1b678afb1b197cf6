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
        """Write ``trajectory.npz`` and ``summary.json`` into ``out_dir`` atomically."""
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
            for name, text in self.meta.get("_files", {}).items():
                (tmp / name).write_text(text)
            if out.exists():
                shutil.rmtree(out)
            os.replace(tmp, out)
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


def check_output_dir(out: str | Path, force: bool) -> None:
    """Refuse to overwrite a non-empty directory (or a file) unless ``force``."""
    p = Path(out)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"--out {str(p)!r}: exists and is not a directory")
    if p.is_dir() and any(p.iterdir()) and not force:
        raise ConfigError(f"--out {str(p)!r}: directory is not empty; pass --force to overwrite it")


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
