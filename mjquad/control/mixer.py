"""The mixer: rotor thrusts that realise a commanded wrench, within the rotor limits. Pure numpy.

A quadrotor's wrench is linear in its rotor thrusts, ``w = [T, tau_x, tau_y, tau_z] = A f``,
with the allocation matrix ``A`` of the rotor positions, axes and moment constant (the inverse
of the map behind the thesis's (3.5); :meth:`mjquad.vehicles.spec.RotorParams.allocation`). The
mixer returns ``f = A^-1 w`` when that lies in the box ``[0, f_max]`` of every rotor, and
otherwise follows an allocation policy (``fleet.allocation``):

``yaw-first`` (default): give up yaw first, then roll/pitch, never the thrust while it is
    feasible. ``f = f_T + b f_rp + a f_yaw`` with ``f_T = A^-1 [T, 0, 0, 0]``, ``f_rp = A^-1
    [0, tau_x, tau_y, 0]``, ``f_yaw = A^-1 [0, 0, 0, tau_z]``: T is first clipped to the range
    that equal rotors can give (``[0, 4 f_max]``), then ``b`` in [0, 1] is the largest feasible
    roll/pitch fraction (the torque direction is kept), then ``a`` in [0, 1] the largest feasible
    yaw fraction. The realised wrench is ``[T, b tau_x, b tau_y, a tau_z]``: thrust exact, roll
    and pitch exact whenever they are feasible at zero yaw, yaw reduced as little as possible.
    Why this order: thrust holds altitude and roll/pitch steer position (the consensus), while
    a yaw error is harmless for the translational chains (thrust acts along body z whatever psi).
``clip``: every rotor clamped to its box on its own (what a naive firmware does): simple, but it
    changes thrust and roll/pitch torque together with yaw.

Without limits (``fleet.actuator_limits = false``) the mixer is the exact inverse (rotor
thrusts may be negative or beyond f_max); :meth:`Mixer.at_limit` still flags such commands
against the vehicle's physical box. Everything is vectorised over leading axes ``(..., 4)``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

ALLOCATIONS = ("yaw-first", "clip")
AT_LIMIT_RTOL = 1e-9  # a rotor within this fraction of f_max of a bound counts as at it


def _largest_step(base: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``(...,)`` the largest s in [0, 1] with ``lo <= base + s d <= hi`` in every rotor (last axis);
    ``base`` is feasible (0 when round-off makes it slightly not)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(d > 0, (hi - base) / d, np.where(d < 0, (lo - base) / d, np.inf))
    return np.clip(s.min(axis=-1), 0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class Mixer:
    """Rotor thrusts ``(..., R)`` [N] for wrenches ``(..., 4)`` ``[T (N), tau (N m)]``.

    Attributes:
        allocation: ``(4, R)`` A, ``w = A f`` (R = 4 rotors: A is inverted exactly).
        f_max: ``(R,)`` rotor thrust limits [N] (lower limit 0).
        limited: enforce ``[0, f_max]`` (``fleet.actuator_limits``); else the exact inverse.
        policy: one of ``ALLOCATIONS``, for infeasible wrenches.
    """

    allocation: np.ndarray
    f_max: np.ndarray
    limited: bool = True
    policy: str = "yaw-first"

    def __post_init__(self):
        a = np.array(self.allocation, dtype=float)
        if a.shape != (4, 4) or not np.isfinite(a).all():
            raise ValueError(f"allocation matrix of shape {a.shape}: expected a finite 4 x 4 (four rotors)")
        if self.policy not in ALLOCATIONS:
            raise ValueError(f"policy {self.policy!r}: expected one of {', '.join(ALLOCATIONS)}")
        inv = np.linalg.inv(a)
        hi = np.broadcast_to(np.asarray(self.f_max, dtype=float), (4,)).copy()
        share = inv[:, 0]  # rotor thrusts per newton of collective thrust (1/4 each when symmetric)
        if not (share > 0).all():
            raise ValueError("allocation: pure collective thrust must load every rotor positively")
        inv_t = np.ascontiguousarray(inv.T)  # f = w . inv^T: np.dot on a contiguous matrix (the fast path)
        for name, arr in (("allocation", a), ("_inv", inv), ("_inv_t", inv_t), ("f_max", hi), ("_share", share)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "_lo", np.zeros(4))
        object.__setattr__(self, "_t_max", float((hi / share).min()))  # largest thrust equal shares reach
        object.__setattr__(self, "_f_low", float(hi.min()))  # every rotor command below it is feasible

    @property
    def inverse(self) -> np.ndarray:
        """``(4, R)`` ``A^-1`` (read-only): rotor thrusts per unit of each wrench component."""
        return self._inv

    @property
    def thrust_max(self) -> float:
        """The largest collective thrust [N] equal rotor shares reach within the box (the
        yaw-first policy clips the thrust to ``[0, thrust_max]``)."""
        return self._t_max

    def exact(self, wrench: np.ndarray) -> np.ndarray:
        """``A^-1 w``: the rotor thrusts that realise ``wrench`` exactly (no limits)."""
        return np.asarray(wrench, dtype=float) @ self._inv.T

    def __call__(self, wrench: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Rotor thrusts for ``wrench`` ``(..., 4)``: exact where feasible, else the policy's.

        ``out``: a C-contiguous float array of the result's shape to write into (the plant
        passes its ``ctrl`` rows), returned."""
        w = np.asarray(wrench, dtype=float)
        f = np.dot(w, self._inv_t) if out is None else np.dot(w, self._inv_t, out=out)
        if not self.limited or (f.min() >= 0.0 and f.max() <= self._f_low):  # the common case: two reductions
            return f
        ok = ((f >= 0.0) & (f <= self.f_max)).all(axis=-1, keepdims=True)
        if ok.all():
            return f
        fixed = np.clip(f, 0.0, self.f_max) if self.policy == "clip" else self._yaw_first(w)
        f[...] = np.where(ok, f, fixed)
        return f

    def _yaw_first(self, w: np.ndarray) -> np.ndarray:
        lo, hi, inv = self._lo, self.f_max, self._inv
        thrust = np.clip(w[..., 0], 0.0, self._t_max)
        base = thrust[..., None] * self._share
        rp = w[..., 1:3] @ inv[:, 1:3].T
        base = base + _largest_step(base, rp, lo, hi)[..., None] * rp
        yaw = w[..., 3:4] * inv[:, 3]
        f = base + _largest_step(base, yaw, lo, hi)[..., None] * yaw
        return np.clip(f, lo, hi)  # round-off only: every step above stays inside the box

    def wrench(self, f: np.ndarray) -> np.ndarray:
        """``A f``: the wrench ``(..., 4)`` that rotor thrusts ``f`` ``(..., 4)`` produce."""
        return np.asarray(f, dtype=float) @ self.allocation.T

    def at_limit(self, f: np.ndarray) -> np.ndarray:
        """``(...,)`` True where any rotor thrust is at or beyond its physical box [0, f_max]
        (within AT_LIMIT_RTOL f_max), enforced or not."""
        tol = AT_LIMIT_RTOL * self.f_max
        return ((f <= tol) | (f >= self.f_max - tol)).any(axis=-1)
