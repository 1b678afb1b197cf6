"""Model mismatch: the compiled fleet's vehicles differ from the nominal vehicle the controller
is built with (``ControllerContext.mass``/``inertia`` keep the spec's values).

For vehicle ``i``, with ``e_i`` drawn from ``N(0, spread^2)`` (one per vehicle for the mass, one
per axis for the inertia) and ``d_i`` from ``N(0, com_spread^2)`` per axis:

    mass_i    = nominal mass (1 + mass + e_i) + payload
    inertia_i = nominal inertia (1 + inertia + e_i,axis)      (payload: a point mass at the CoM)
    com_i     = nominal centre of mass + com_offset + d_i      (body frame [m])

written into ``body_mass``, ``body_inertia`` and ``body_ipos`` of each ``quad_i/<vehicle body>`` of
the compiled MjModel, then ``mj_setConst`` (subtree masses and the rest that depend on them).
Thrust and torques still act where they did (the rotor sites, the ``imu`` site at the nominal
centre of mass), so a centre-of-mass offset gives a torque the controller does not expect.
The draws come from ``default_rng([seed, MISMATCH_STREAM])``, a child stream of the scenario's
seed; factors are held at 0.1 and above.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

MISMATCH_STREAM = 0x6D69736D  # "mism"


@dataclasses.dataclass(frozen=True)
class Applied:
    """What :func:`apply` wrote: ``mass (N,)`` [kg], ``inertia (N, 3)`` [kg m^2], ``com (N, 3)`` [m]."""

    mass: np.ndarray
    inertia: np.ndarray
    com: np.ndarray


def draw(cfg, mass: np.ndarray, inertia: np.ndarray, com: np.ndarray, seed: int) -> Applied:
    """The per-vehicle plant values from nominal ``mass (N,)``, ``inertia (N, 3)``, ``com (N, 3)``."""
    n = mass.shape[0]
    rng = np.random.default_rng([seed, MISMATCH_STREAM])
    e = rng.standard_normal((n, 4)) * cfg.spread  # [mass, Ixx, Iyy, Izz]
    d = rng.standard_normal((n, 3)) * cfg.com_spread
    m = mass * np.maximum(1.0 + cfg.mass + e[:, 0], 0.1) + cfg.payload
    J = inertia * np.maximum(1.0 + np.asarray(cfg.inertia) + e[:, 1:], 0.1)
    c = com + np.asarray(cfg.com_offset) + d
    return Applied(m, J, c)


def apply(model: mujoco.MjModel, body_id: np.ndarray, cfg, seed: int, data: mujoco.MjData | None = None) -> Applied:
    """Edit the compiled ``model`` in place for the vehicles' bodies ``body_id (N,)``; returns the values.

    ``data``: the scratch of ``mj_setConst`` (its state is overwritten; the caller resets it), or
    None for a fresh one (an MjData's arena is megabytes: a run passes its own)."""
    ids = np.asarray(body_id)
    out = draw(cfg, model.body_mass[ids].copy(), model.body_inertia[ids].copy(), model.body_ipos[ids].copy(), seed)
    model.body_mass[ids] = out.mass
    model.body_inertia[ids] = out.inertia
    model.body_ipos[ids] = out.com
    mujoco.mj_setConst(model, mujoco.MjData(model) if data is None else data)
    return out
