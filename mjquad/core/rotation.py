"""Attitude conversions for the thesis's ZYX Euler angles (3.1)-(3.2).

``eta = (phi, theta, psi)`` = (roll, pitch, yaw) with ``R = Rz(psi) Ry(theta) Rx(phi)`` (body to
world). Quaternions are in MuJoCo order ``(w, x, y, z)``. ``nu = W(eta) eta_dot`` is the body
angular velocity. All functions take any leading batch shape ``(..., 3)`` / ``(..., 4)``.
"""

from __future__ import annotations

import numpy as np


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (w, x, y, z) -> (..., 3) ZYX Euler angles [rad]."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3,))
    np.arctan2(2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y), out=out[..., 0])
    np.arcsin(np.clip(2.0 * (w * y - x * z), -1.0, 1.0), out=out[..., 1])  # theta = -asin(R31)
    np.arctan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z), out=out[..., 2])
    return out


def euler_to_quat(eta: np.ndarray) -> np.ndarray:
    """(..., 3) ZYX Euler angles [rad] -> (..., 4) unit quaternions (w, x, y, z), w >= 0."""
    eta = np.asarray(eta, dtype=float)
    c = np.cos(0.5 * eta)
    s = np.sin(0.5 * eta)
    cp, ct, cs = c[..., 0], c[..., 1], c[..., 2]
    sp, st, ss = s[..., 0], s[..., 1], s[..., 2]
    q = np.stack(
        [
            cs * ct * cp + ss * st * sp,
            cs * ct * sp - ss * st * cp,
            cs * st * cp + ss * ct * sp,
            ss * ct * cp - cs * st * sp,
        ],
        axis=-1,
    )
    return np.where(q[..., :1] < 0, -q, q)


def euler_to_matrix(eta: np.ndarray) -> np.ndarray:
    """(..., 3) ZYX Euler angles -> (..., 3, 3) rotation matrices R (body to world), thesis 3.1."""
    eta = np.asarray(eta, dtype=float)
    cp, ct, cs = np.cos(eta[..., 0]), np.cos(eta[..., 1]), np.cos(eta[..., 2])
    sp, st, ss = np.sin(eta[..., 0]), np.sin(eta[..., 1]), np.sin(eta[..., 2])
    rows = [
        [cs * ct, cs * st * sp - ss * cp, cs * st * cp + ss * sp],
        [ss * ct, ss * st * sp + cs * cp, ss * st * cp - cs * sp],
        [-st, ct * sp, ct * cp],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def W(eta: np.ndarray) -> np.ndarray:
    """(..., 3, 3) matrix with ``nu = W eta_dot`` (3.1)."""
    phi, theta = eta[..., 0], eta[..., 1]
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    one, zero = np.ones_like(phi), np.zeros_like(phi)
    return np.stack(
        [
            np.stack([one, zero, -st], axis=-1),
            np.stack([zero, cp, ct * sp], axis=-1),
            np.stack([zero, -sp, ct * cp], axis=-1),
        ],
        axis=-2,
    )


def W_inv(eta: np.ndarray) -> np.ndarray:
    """(..., 3, 3) matrix with ``eta_dot = W^-1 nu`` (3.2); singular at theta = +-pi/2."""
    phi, theta = eta[..., 0], eta[..., 1]
    cp, sp, ct, tt = np.cos(phi), np.sin(phi), np.cos(theta), np.tan(theta)
    one, zero = np.ones_like(phi), np.zeros_like(phi)
    return np.stack(
        [
            np.stack([one, sp * tt, cp * tt], axis=-1),
            np.stack([zero, cp, -sp], axis=-1),
            np.stack([zero, sp / ct, cp / ct], axis=-1),
        ],
        axis=-2,
    )


def W_dot(eta: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) time derivative of W along ``eta_dot``."""
    phi, theta = eta[..., 0], eta[..., 1]
    dphi, dtheta = eta_dot[..., 0], eta_dot[..., 1]
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    zero = np.zeros_like(phi)
    return np.stack(
        [
            np.stack([zero, zero, -ct * dtheta], axis=-1),
            np.stack([zero, -sp * dphi, -st * sp * dtheta + ct * cp * dphi], axis=-1),
            np.stack([zero, -cp * dphi, -st * cp * dtheta - ct * sp * dphi], axis=-1),
        ],
        axis=-2,
    )


def body_rate_to_euler_rate(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """``eta_dot = W^-1(eta) nu`` written out, for the per-step path (no 3x3 matrices built)."""
    phi, theta = eta[..., 0], eta[..., 1]
    cp, sp = np.cos(phi), np.sin(phi)
    p, q, r = nu[..., 0], nu[..., 1], nu[..., 2]
    a = sp * q + cp * r
    out = np.empty(nu.shape)
    out[..., 0] = p + np.tan(theta) * a
    out[..., 1] = cp * q - sp * r
    out[..., 2] = a / np.cos(theta)
    return out


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (w, x, y, z), normalised first as MuJoCo's kinematics does -> (..., 3, 3)
    rotation matrices (body to world)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)
