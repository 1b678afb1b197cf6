"""The torque map: body torques [N m] that realise commanded Euler-angle accelerations on a rigid
body, for either map of the thesis (``exact`` or ``thesis``, erratum 2). Pure numpy.

Controllers call it on their side with the vehicle's *nominal* inertia and the measured body rates;
the plant only receives the resulting wrench.
"""

from __future__ import annotations

import numpy as np

TORQUE_MAPS = ("exact", "thesis")


def body_torque(
    eta: np.ndarray, eta_dot: np.ndarray, eta_ddot: np.ndarray, nu: np.ndarray, inertia: np.ndarray, torque_map: str
) -> np.ndarray:
    """Body torque [N m] that realises ``eta_ddot`` on a rigid body with diagonal ``inertia`` [kg m^2].

    ``exact``: ``tau_B = I (W eta_dd + Wdot eta_d) + nu x (I nu)``, from ``nu = W eta_d`` and Euler's
    equations. ``thesis``: ``W^T`` times that, which equals ``J eta_dd + C eta_d`` of (3.11)/(3.13)
    with ``J = W^T I W`` -- the generalised torque, used by the thesis as the body torque (erratum 2).
    All arguments ``(..., 3)``; written out per component to keep the per-step path short.
    """
    phi, theta = eta[..., 0], eta[..., 1]
    dphi, dtheta, dpsi = eta_dot[..., 0], eta_dot[..., 1], eta_dot[..., 2]
    a1, a2, a3 = eta_ddot[..., 0], eta_ddot[..., 1], eta_ddot[..., 2]
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    # nu_dot = W eta_dd + Wdot eta_d (W and Wdot of rotation.py written out)
    nd = np.empty(eta.shape)
    nd[..., 0] = a1 - st * a3 - ct * dtheta * dpsi
    nd[..., 1] = cp * a2 + ct * sp * a3 - sp * dphi * dtheta + (ct * cp * dphi - st * sp * dtheta) * dpsi
    nd[..., 2] = -sp * a2 + ct * cp * a3 - cp * dphi * dtheta - (st * cp * dtheta + ct * sp * dphi) * dpsi
    h = inertia * nu  # angular momentum in body axes
    tau = inertia * nd
    tau[..., 0] += nu[..., 1] * h[..., 2] - nu[..., 2] * h[..., 1]  # + nu x (I nu)
    tau[..., 1] += nu[..., 2] * h[..., 0] - nu[..., 0] * h[..., 2]
    tau[..., 2] += nu[..., 0] * h[..., 1] - nu[..., 1] * h[..., 0]
    if torque_map == "exact":
        return tau
    gen = np.empty(tau.shape)  # W^T tau: the generalised torque of the Lagrangian (3.11)
    gen[..., 0] = tau[..., 0]
    gen[..., 1] = cp * tau[..., 1] - sp * tau[..., 2]
    gen[..., 2] = -st * tau[..., 0] + ct * sp * tau[..., 1] + ct * cp * tau[..., 2]
    return gen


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
