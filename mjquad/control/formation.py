"""Formation offsets in the consensus law (thesis (2.5)-(2.6), lifted to the decoupled chains).

Agent i has a desired offset ``delta_i`` from the leader (row 0, the leader's, is zero). The law
acts on ``s_i - D_i`` instead of ``s_i``, where ``D_i`` is the offset lifted to the chain
coordinates ``[z zd, x xd v vd, y yd w wd]``: the offset and its time derivatives (``v`` and ``w``
are the chain accelerations x'' and y''), so the attitude coordinates are untouched. With the
followers' error ``e_i = s_i - s_L - D_i`` the error dynamics stay those of (4.5) when the
offset's highest derivative (``D'''' `` for x and y, ``D''`` for z) is fed forward, as a virtual
leader's input is (6.4.2).

Frames: ``world`` (constant offsets: only the position coordinates of the network sum change, and
no feedforward is needed) or ``leader``: the offsets turn with the leader's heading, i.e. a
virtual leader's horizontal velocity direction (its yaw when it stands still) or a physical
leader's yaw. A virtual leader's motion is known to every follower already (its input is given
undelayed, 6.4.2), so the turned offsets and their derivatives are evaluated from its motion at
the time each delivered state was sampled; a physical leader's offsets are taken as quasi-static
(its yaw from its own state delayed by the nominal delay, derivatives zero: the thesis leader
holds yaw 0). This module never imports mujoco.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjquad.core.errors import ConfigError
from mjquad.core.metrics import formation_heading as heading, rotate_offsets as rotate, slots  # noqa: F401

SHAPES = ("line", "v", "circle", "grid", "explicit")
FRAMES = ("world", "leader")
V_HALF_ANGLE = math.radians(45.0)  # each wing of the V at 45 deg from the leader's backward axis
FD_STEP = 0.05  # s: step of the 5-point stencils differentiating a turning offset (error ~ (w h)^2)


def shape_offsets(shape: str, n_agents: int, spacing: float) -> np.ndarray:
    """``(N, 3)`` offsets [m] in the formation frame (x forward, y left, z up), leader row zero.

    ``line``: a file behind the leader, ``spacing`` apart. ``v``: followers alternately on the
    left and right wings, ``spacing`` apart along each wing, wings 45 deg off the backward axis.
    ``circle``: followers evenly on a circle of radius ``spacing`` around the leader. ``grid``: a
    square grid of pitch ``spacing``, ``ceil(sqrt(N))`` columns, the leader at the middle of the
    front row.
    """
    n = int(n_agents)
    k = np.arange(1, n, dtype=float)
    out = np.zeros((n, 3))
    if shape == "line":
        out[1:, 0] = -spacing * k
    elif shape == "v":
        rank, side = np.ceil(k / 2.0), np.where(k % 2 == 1, 1.0, -1.0)
        out[1:, 0] = -spacing * rank * math.cos(V_HALF_ANGLE)
        out[1:, 1] = side * spacing * rank * math.sin(V_HALF_ANGLE)
    elif shape == "circle":
        az = 2.0 * math.pi * (k - 1.0) / max(n - 1, 1)
        out[1:, 0], out[1:, 1] = spacing * np.cos(az), spacing * np.sin(az)
    elif shape == "grid":
        cols = math.ceil(math.sqrt(n))
        slot = np.arange(n + 1)  # slot (cols - 1) // 2 is the leader's; the followers take the others
        lead = (cols - 1) // 2
        slot = np.delete(slot, lead)[: n - 1]
        row, col = slot // cols, slot % cols
        out[1:, 0], out[1:, 1] = -spacing * row, spacing * (col - lead)
    else:  # pragma: no cover - FormationConfig checks the shape
        raise ConfigError(f"formation.shape = {shape!r}: expected one of {', '.join(SHAPES)}")
    return out


def check_offsets(offsets, n_agents: int, key: str = "formation.offsets") -> np.ndarray:
    """``(N, 3)`` finite offsets with a zero leader row, else a one-line ConfigError naming ``key``."""
    try:
        a = np.asarray(offsets, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{key}: expected {n_agents} rows of [x, y, z] numbers (leader first, its row zeros)") from None
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] != n_agents:
        raise ConfigError(f"{key}: shape {a.shape}; expected ({n_agents}, 3): one [x, y, z] row per agent, leader first")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{key}: a value is not finite; expected finite numbers [m]")
    if np.any(a[0] != 0.0):
        raise ConfigError(f"{key}[0] = {a[0].tolist()}: the leader's row must be [0, 0, 0] (offsets are from the leader)")
    return a


# 5-point central stencils, rows: derivative 0..4 (times h^-d), columns: samples at t + (-2..2) h.
_STENCIL = np.array([
    [0.0, 0.0, 1.0, 0.0, 0.0],
    [1.0, -8.0, 0.0, 8.0, -1.0],  # / 12 h
    [-1.0, 16.0, -30.0, 16.0, -1.0],  # / 12 h^2
    [-1.0, 2.0, 0.0, -2.0, 1.0],  # / 2 h^3
    [1.0, -4.0, 6.0, -4.0, 1.0],  # / h^4
]) / np.array([1.0, 12.0, 12.0, 2.0, 1.0])[:, None]


@dataclasses.dataclass(frozen=True)
class Formation:
    """Offsets for the law: ``offsets`` ``(N, 3)`` [m] in ``frame`` (``world`` or ``leader``)."""

    offsets: np.ndarray
    frame: str = "world"

    def __post_init__(self):
        if self.frame not in FRAMES:
            raise ConfigError(f"formation.frame = {self.frame!r}: expected one of {', '.join(FRAMES)}")
        object.__setattr__(self, "offsets", check_offsets(self.offsets, len(np.asarray(self.offsets))))

    @property
    def n_agents(self) -> int:
        return len(self.offsets)

    def meta(self) -> dict:
        """What a saved result keeps so its summary and plots use the formation error."""
        return {"offsets": self.offsets.tolist(), "frame": self.frame}

    def derivatives(self, times: np.ndarray, leader=None, leader_yaw: float = 0.0) -> np.ndarray:
        """Turned offsets and their time derivatives 0..4 at ``times`` ``(R,)`` -> ``(R, 5, N, 3)``.

        ``world``, or ``leader`` with a physical leader (``leader`` None: yaw ``leader_yaw``, held):
        derivatives 1..4 are zero. A virtual leader's heading is differentiated by 5-point stencils.
        """
        times = np.asarray(times, dtype=float)
        out = np.zeros((times.size, 5) + self.offsets.shape)
        if self.frame == "world" or leader is None:
            yaw = 0.0 if self.frame == "world" else leader_yaw
            out[:, 0] = rotate(self.offsets, np.asarray(yaw))
            return out
        grid = times[:, None] + FD_STEP * np.arange(-2, 3)  # (R, 5) sample times
        yaw = heading(leader.state(grid.ravel()), "leader").reshape(grid.shape)
        turned = rotate(self.offsets, yaw)  # (R, 5, N, 3)
        scale = FD_STEP ** -np.arange(5.0)
        return np.einsum("dk,rknc->rdnc", _STENCIL * scale[:, None], turned)


def chain_offsets(deriv: np.ndarray) -> np.ndarray:
    """``(..., 5, N, 3)`` offset derivatives -> ``(..., N, 10)`` chain offsets
    ``[z zd, x xd v vd, y yd w wd]`` (v = x'', w = y'' in the decoupled chains)."""
    d = np.moveaxis(deriv, -3, -2)  # (..., N, 5, 3)
    out = np.empty(d.shape[:-2] + (10,))
    out[..., 0:2] = d[..., 0:2, 2]
    out[..., 2:6] = d[..., 0:4, 0]
    out[..., 6:10] = d[..., 0:4, 1]
    return out


def chain_feedforward(deriv: np.ndarray) -> np.ndarray:
    """The offsets' highest chain derivative, ``(..., N, 3)`` [z'', y'''', x''''] (virtual-input order)."""
    out = np.empty(deriv.shape[:-3] + deriv.shape[-2:])
    out[..., 0] = deriv[..., 2, :, 2]
    out[..., 1] = deriv[..., 4, :, 1]
    out[..., 2] = deriv[..., 4, :, 0]
    return out


class FormationTerms:
    """Per-tick chain offsets for the law's rows: the N current rows and the N + E delivered rows
    (own states at ``t - own_delay``, then each channel's sender at ``t - delay``)."""

    def __init__(self, formation: Formation, senders: np.ndarray, own_delay: float, leader=None):
        self.formation = formation
        self.n = formation.n_agents
        self.rows = np.concatenate([np.arange(self.n), np.arange(self.n), np.asarray(senders, dtype=np.intp)])
        self.own_delay = float(own_delay)
        self.leader = leader
        self.static = formation.frame == "world"
        if self.static:  # constant offsets: computed once
            self._const = chain_offsets(formation.derivatives(np.zeros(1)))[0][self.rows]

    def __call__(self, t: float, delays: np.ndarray, leader_yaw: float = 0.0):
        """(chain offsets ``(2N + E, 10)``, follower feedforward ``(N - 1, 3)`` or None)."""
        if self.static:
            return self._const, None
        offsets, ff = self.block(np.array([t], dtype=float), np.asarray(delays, dtype=float)[None], leader_yaw)
        return offsets[0], None if ff is None else ff[0, 1:]

    def block(self, times: np.ndarray, delays: np.ndarray, leader_yaw: float = 0.0):
        """The offsets of ticks at ``times`` ``(R,)`` whose channels' delays are ``delays`` ``(R, E)``
        [s]: (chain offsets ``(R, 2N + E, 10)``, feedforward ``(R, N, 3)`` (row 0, the leader's,
        unused) or None). A virtual leader's motion does not depend on the flight, so a compiled run
        asks for a chunk of ticks at once."""
        r, n = times.size, self.n
        ages = np.concatenate([np.zeros((r, 1)), np.full((r, 1), self.own_delay), delays], axis=1)
        uniq, inv = np.unique(times[:, None] - ages, return_inverse=True)  # a few distinct times a tick
        inv = inv.reshape(ages.shape)
        deriv = self.formation.derivatives(uniq, self.leader, leader_yaw)  # (U, 5, N, 3)
        which = np.concatenate([np.repeat(inv[:, :1], n, axis=1), np.repeat(inv[:, 1:2], n, axis=1), inv[:, 2:]], axis=1)
        offsets = chain_offsets(deriv)[which, self.rows[None, :]]
        return offsets, None if self.leader is None else chain_feedforward(deriv[inv[:, 0]])
