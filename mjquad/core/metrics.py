"""Performance measures of a run (thesis (5.5), t_c, the chapter-6 l2-norm) and safety figures.

All functions take recorded arrays: ``times (T,)`` [s], ``states (T, N, 12)`` in thesis order.
Agent 0 is the leader.
"""

from __future__ import annotations

import numpy as np


def consensus_error(states: np.ndarray, formation: dict | None = None) -> np.ndarray:
    """(5.5): mean distance of the followers to the leader [m], shape ``states.shape[:-2]``.

    ``formation`` (``{"offsets": (N, 3) [m], "frame": "world" | "leader"}``, a result's
    ``meta["formation"]``): the formation error instead, each follower's distance from its slot
    ``p_L + R(heading) delta_i`` (:func:`slots`)."""
    pos = states[..., :3]
    if formation is not None:
        d = pos[..., 1:, :] - slots(states, formation["offsets"], formation.get("frame", "world"))[..., 1:, :]
    else:
        d = pos[..., 1:, :] - pos[..., :1, :]
    return np.sqrt(np.einsum("...ij,...ij->...i", d, d)).mean(axis=-1)


def formation_heading(leader_states: np.ndarray, frame: str) -> np.ndarray:
    """The formation frame's yaw [rad] from leader states ``(..., 12)``: 0 for ``world``; for
    ``leader`` the horizontal velocity direction, or the yaw where the leader is (nearly) still."""
    if frame == "world":
        return np.zeros(leader_states.shape[:-1])
    vx, vy = leader_states[..., 6], leader_states[..., 7]
    moving = np.hypot(vx, vy) > 1e-6
    return np.where(moving, np.arctan2(vy, vx), leader_states[..., 5])


def rotate_offsets(offsets: np.ndarray, yaw) -> np.ndarray:
    """Offsets ``(N, 3)`` turned by yaw ``(...,)`` [rad] about world z -> ``(..., N, 3)``."""
    offsets = np.asarray(offsets, dtype=float)
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    out = np.empty(np.shape(yaw) + offsets.shape)
    out[..., 0] = c * offsets[:, 0] - s * offsets[:, 1]
    out[..., 1] = s * offsets[:, 0] + c * offsets[:, 1]
    out[..., 2] = offsets[:, 2]
    return out


def slots(states: np.ndarray, offsets, frame: str = "world") -> np.ndarray:
    """Each agent's desired position ``p_L + R(heading) delta_i`` ``(..., N, 3)`` [m] from states
    ``(..., N, 12)`` (offsets None: the leader's position for every agent)."""
    lead = states[..., 0, :]
    if offsets is None:
        return np.broadcast_to(lead[..., None, :3], states.shape[:-1] + (3,))
    return lead[..., None, :3] + rotate_offsets(offsets, formation_heading(lead, frame))


def consensus_time(times: np.ndarray, error: np.ndarray, cutoff: float) -> float | None:
    """Time after which ``error`` stays at or below ``cutoff`` [s]; None if it never settles.

    The crossing after the last sample above the cutoff is interpolated linearly between samples,
    so the result does not snap to the recording grid. 0.0 if the error never exceeds the cutoff.
    """
    above = np.nonzero(error > cutoff)[0]
    if above.size == 0:
        return 0.0
    k = int(above[-1])
    if k == error.size - 1:
        return None
    e0, e1 = error[k], error[k + 1]
    frac = (e0 - cutoff) / (e0 - e1) if e0 != e1 else 0.0
    return float(times[k] + frac * (times[k + 1] - times[k]))


def l2_norm(times: np.ndarray, error: np.ndarray) -> float:
    """``sqrt(integral e_c(t)^2 dt)`` [m s^0.5], trapezoidal. The thesis (chapter 6) names an
    "l2-norm of the consensus error" without defining it; this is the standard signal 2-norm."""
    if times.size < 2:
        return 0.0
    return float(np.sqrt(np.sum(l2_terms(times, error))))


def l2_terms(times: np.ndarray, error: np.ndarray) -> np.ndarray:
    """The (T-1,) trapezoid terms of :func:`l2_norm` [m^2 s] (also summed block by block for a
    memory-mapped result, with the same operations)."""
    e2 = error * error
    return 0.5 * (e2[1:] + e2[:-1]) * np.diff(times)


def separation_chunk(n: int) -> int:
    """Frames per chunk of :func:`min_separation`'s all-pairs route: about 32 MB of differences."""
    return max(1, 2**22 // (n * n * 3))


def tilt(states: np.ndarray) -> np.ndarray:
    """Angle between body z and world z [rad], ``cos(tilt) = cos(phi) cos(theta)``."""
    return np.arccos(np.clip(np.cos(states[..., 3]) * np.cos(states[..., 4]), -1.0, 1.0))


DENSE_SEPARATION_MAX = 512  # vehicles: above this, nearest neighbours from a k-d tree, not all N^2 pairs


def min_separation(states: np.ndarray) -> float:
    """Smallest distance between any two vehicles over the run [m] (inf for one vehicle)."""
    n = states.shape[-2]
    if n < 2:
        return float("inf")
    if n > DENSE_SEPARATION_MAX:
        return _min_separation_tree(states)
    chunk = separation_chunk(n)
    iu = np.triu_indices(n, 1)
    best = np.inf
    for start in range(0, states.shape[0], chunk):  # chunks bound the (T, N, N) memory
        pos = states[start : start + chunk, :, :3]
        d = pos[:, :, None, :] - pos[:, None, :, :]
        dist = np.sqrt(np.einsum("tijk,tijk->tij", d, d))[:, iu[0], iu[1]]
        best = min(best, float(dist.min()))
    return best


def _min_separation_tree(states: np.ndarray) -> float:
    """The same minimum for a large fleet in O(T N log N): each frame's nearest pairs from a k-d
    tree (exact); a frame with non-finite positions (a diverged tick) is skipped."""
    from scipy.spatial import cKDTree

    best = np.inf
    for pos in states[..., :3]:
        if not np.isfinite(pos).all():
            continue
        d, _ = cKDTree(pos).query(pos, k=2)  # column 0 is each point itself
        best = min(best, float(d[:, 1].min()))
    return best


def summarize(times, states, controls, cutoff: float, formation: dict | None = None) -> dict:
    """The scalar metrics of a run, JSON-ready (None for undefined values); ``formation``: the
    errors are formation errors (:func:`consensus_error`)."""
    err = consensus_error(states, formation)
    finite = np.isfinite(err)
    tc = consensus_time(times[finite], err[finite], cutoff) if finite.any() else None
    out = {
        "cutoff": float(cutoff),
        "t_c": tc,
        "l2_norm": l2_norm(times[finite], err[finite]) if finite.any() else None,
        "final_error": float(err[finite][-1]) if finite.any() else None,
        "max_error": float(err[finite].max()) if finite.any() else None,
        "max_tilt_deg": float(np.degrees(np.nanmax(tilt(states)))) if states.size else None,
        # steady-state attitude: the largest tilt over the second half of the run (6.4.2's check)
        "late_max_tilt_deg": float(np.degrees(np.nanmax(tilt(states[times >= 0.5 * times[-1]])))) if states.size else None,
        "min_separation": min_separation(states),
    }
    if controls is not None and controls.size:
        out["peak_thrust"] = float(np.nanmax(controls[..., 0]))
        out["peak_torque"] = [float(v) for v in np.nanmax(np.abs(controls[..., 1:4]), axis=(0, 1))]
    return out
