"""The torque map: body torques [N m] that realise commanded Euler-angle accelerations on a rigid
body, for either map of the thesis (``exact`` or ``thesis``, erratum 2). Never imports mujoco.

Controllers call it on their side with the vehicle's *nominal* inertia and the measured body rates;
the plant only receives the resulting wrench.
"""

from __future__ import annotations

import numpy as np

from mjquad.control import stages

TORQUE_MAPS = ("exact", "thesis")


def body_torque(
    eta: np.ndarray, eta_dot: np.ndarray, eta_ddot: np.ndarray, nu: np.ndarray, inertia: np.ndarray, torque_map: str
) -> np.ndarray:
    """Body torque [N m] that realises ``eta_ddot`` on a rigid body with diagonal ``inertia`` [kg m^2].

    ``exact``: ``tau_B = I (W eta_dd + Wdot eta_d) + nu x (I nu)``, from ``nu = W eta_d`` and Euler's
    equations. ``thesis``: ``W^T`` times that, which equals ``J eta_dd + C eta_d`` of (3.11)/(3.13)
    with ``J = W^T I W`` -- the generalised torque, used by the thesis as the body torque (erratum 2).
    All arguments ``(..., 3)``: :func:`mjquad.control.stages.torque_rows`, the law's own, on their rows.
    """
    shape = np.broadcast_shapes(np.shape(eta), np.shape(eta_dot), np.shape(eta_ddot), np.shape(nu))
    rows = int(np.prod(shape[:-1], dtype=np.int64))
    x, u, act = np.zeros((rows, 12)), np.zeros((rows, 4)), np.empty((rows, 4))
    x[:, 3:6] = np.broadcast_to(eta, shape).reshape(rows, 3)
    x[:, 9:12] = np.broadcast_to(eta_dot, shape).reshape(rows, 3)
    u[:, 1:4] = np.broadcast_to(eta_ddot, shape).reshape(rows, 3)
    rates = np.ascontiguousarray(np.broadcast_to(nu, shape).reshape(rows, 3), dtype=float)
    phi, theta = x[:, 3], x[:, 4]
    trig = np.array([np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)])
    stages.form(stages.torque_rows)(x, rates, u, trig, 0.0, np.ascontiguousarray(inertia, dtype=float),
                                    torque_map == "thesis", act)
    return act[:, 1:4].reshape(shape)


def euler_acceleration(eta: np.ndarray, eta_dot: np.ndarray, torque: np.ndarray, nu: np.ndarray,
                       inertia: np.ndarray) -> np.ndarray:
    """The inverse of the ``exact`` map: ``eta_dd`` [rad/s^2] that body torque ``torque`` [N m]
    produces on a rigid body with diagonal ``inertia`` [kg m^2] and body rates ``nu`` [rad/s].

    ``nu_dot = I^-1 (tau - nu x I nu)``, then ``eta_dd = W^-1 (nu_dot - Wdot eta_d)``. ``(..., 3)``.
    """
    phi, theta = eta[..., 0], eta[..., 1]
    dphi, dtheta, dpsi = eta_dot[..., 0], eta_dot[..., 1], eta_dot[..., 2]
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    h = inertia * nu
    nd = torque - np.stack([nu[..., 1] * h[..., 2] - nu[..., 2] * h[..., 1],
                            nu[..., 2] * h[..., 0] - nu[..., 0] * h[..., 2],
                            nu[..., 0] * h[..., 1] - nu[..., 1] * h[..., 0]], axis=-1)
    nd = nd / inertia
    # r = nu_dot - Wdot eta_d, then solve W eta_dd = r (W of rotation.py, inverted by hand)
    r0 = nd[..., 0] + ct * dtheta * dpsi
    r1 = nd[..., 1] + sp * dphi * dtheta - (ct * cp * dphi - st * sp * dtheta) * dpsi
    r2 = nd[..., 2] + cp * dphi * dtheta + (st * cp * dtheta + ct * sp * dphi) * dpsi
    a3 = (sp * r1 + cp * r2) / ct
    a2 = cp * r1 - sp * r2
    a1 = r0 + st * a3
    return np.stack([a1, a2, a3], axis=-1)
