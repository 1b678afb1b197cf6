"""The thesis's consensus controller (5.1)-(5.4), vectorised over agents and any batch axis.

State per agent, thesis order (Appendix A.2): ``[x y z, phi theta psi, xd yd zd, phid thetad psid]``.
Each vehicle is decoupled (3.30)-(3.34) into a z chain ``[z, zd]``, an x chain ``[x, xd, v, vd]``
with ``v = g tan(theta)``, a y chain ``[y, yd, w, wd]`` with ``w = -g tan(phi)``, and a local yaw
double integrator. The law (4.2)/(4.7) for chain c of agent i is

    u'_i = l_c s_i(t) - k_c sum_j a_ij (s_i(t - tau) - s_j(t - tau_ij(t)))

and (5.2)-(5.4) map the virtual inputs back to ``u1 = T/m`` and ``eta_dd = (u2, u3, u4)``.
The torque map turns ``eta_dd`` into body torques for a rigid body (see :func:`body_torque`).
This module never imports mujoco.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.core.errors import ConfigError
from mjquad.control.gains import Gains

TORQUE_MAPS = ("exact", "thesis")
DERIVATIVE_SOURCES = ("delayed", "current")
G_THESIS = 9.8  # m/s^2, the thesis code's gravity (erratum 6)

# Column order of the 10 chain coordinates computed by chain_coordinates().
Z, ZD, X, XD, V, VD, Y, YD, W_, WD = range(10)


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
    """How the consensus law is evaluated.

    Attributes:
        gains: network and local gains.
        g: gravity used by the decoupling [m/s^2].
        torque_map: ``"exact"`` (default) ``tau_B = I (W eta_dd + Wdot eta_d) + nu x I nu``, or
            ``"thesis"``: (3.13) as printed, ``J eta_dd + C eta_d``, i.e. the generalised torque
            ``W^T tau_B`` used as if it were the body torque (erratum 2).
        derivative_source: ``"delayed"`` (default) computes the delayed ``vd, wd`` from the delayed
            pitch/roll and rates; ``"current"`` reproduces Appendix A.3, which uses every agent's
            current pitch/roll and rates there (erratum 1; not realisable over a real network).
    """

    gains: Gains
    g: float = G_THESIS
    torque_map: str = "exact"
    derivative_source: str = "delayed"

    def __post_init__(self):
        if self.torque_map not in TORQUE_MAPS:
            raise ConfigError(f"torque_map = {self.torque_map!r}: expected one of {', '.join(TORQUE_MAPS)}")
        if self.derivative_source not in DERIVATIVE_SOURCES:
            raise ConfigError(
                f"derivative_source = {self.derivative_source!r}: expected one of {', '.join(DERIVATIVE_SOURCES)}"
            )
        if not (np.isfinite(self.g) and self.g > 0):
            raise ConfigError(f"g = {self.g!r}: expected a finite number > 0 m/s^2")


@dataclasses.dataclass(frozen=True)
class Command:
    """Controller output for ``(..., N)`` agents.

    Attributes:
        u: ``(..., N, 4)`` thesis inputs ``[u1 = T/m (m/s^2), u2 = phi_dd, u3 = theta_dd, u4 = psi_dd (rad/s^2)]``.
        virtual: ``(..., N, 3)`` decoupled virtual inputs ``(u'_1, u'_2, u'_3)`` of (5.2)-(5.4).
    """

    u: np.ndarray
    virtual: np.ndarray


def chain_coordinates(state: np.ndarray, g: float, rates_from: np.ndarray | None = None) -> np.ndarray:
    """(..., 12) states -> (..., 10) chain coordinates ``[z zd, x xd v vd, y yd w wd]``.

    ``rates_from`` (same shape as ``state``) supplies the pitch/roll and their rates used for
    ``vd``/``wd`` (erratum 1's thesis mode); by default ``state`` itself.
    """
    src = state if rates_from is None else rates_from
    phi, theta = state[..., 3], state[..., 4]
    out = np.empty(state.shape[:-1] + (10,))
    out[..., Z] = state[..., 2]
    out[..., ZD] = state[..., 8]
    out[..., X] = state[..., 0]
    out[..., XD] = state[..., 6]
    out[..., V] = g * np.tan(theta)
    out[..., Y] = state[..., 1]
    out[..., YD] = state[..., 7]
    out[..., W_] = -g * np.tan(phi)
    ct, cp = np.cos(src[..., 4]), np.cos(src[..., 3])
    out[..., VD] = g * src[..., 10] / (ct * ct)
    out[..., WD] = -g * src[..., 9] / (cp * cp)
    return out


class ConsensusController:
    """(5.1)-(5.4) for a fixed graph, gains and config; call :meth:`__call__` every control tick.

    Args:
        config: gains and options.
        receivers, senders, weights: the directed channels ``j -> i`` (``a_ij``), receiver-sorted.
        n_agents: N.
    """

    def __init__(self, config: ControllerConfig, receivers, senders, weights, n_agents: int):
        self.config = config
        self.n_agents = int(n_agents)
        self.receivers = np.asarray(receivers, dtype=np.intp)
        self.senders = np.asarray(senders, dtype=np.intp)
        self.weights = np.asarray(weights, dtype=float)[:, None]
        if self.receivers.size and np.any(np.diff(self.receivers) < 0):
            raise ValueError("channels must be sorted by receiver")
        # Segment sums over receiver-sorted channels (np.add.reduceat), no dense N x N per step.
        self._has_in, self._starts = np.unique(self.receivers, return_index=True)
        k = config.gains
        # Rows of a (10,) chain vector -> the three virtual inputs, for local (l) and network (k).
        self._L = np.zeros((10, 3))
        self._K = np.zeros((10, 3))
        self._L[[Z, ZD], 0], self._K[[Z, ZD], 0] = k.l2, k.k2
        self._L[[Y, YD, W_, WD], 1], self._K[[Y, YD, W_, WD], 1] = k.l4, k.k4
        self._L[[X, XD, V, VD], 2], self._K[[X, XD, V, VD], 2] = k.l4, k.k4

    def local_law(self, state: np.ndarray) -> np.ndarray:
        """``l s`` per chain for ``(..., 12)`` states -> ``(..., 3)`` [z, y, x]."""
        return chain_coordinates(state, self.config.g) @ self._L

    def network_sum(self, delivered: np.ndarray, current: np.ndarray | None = None) -> np.ndarray:
        """``sum_j a_ij (s_i(t - tau) - s_j(t - tau_ij))`` in chain coordinates, ``(..., N, 10)``.

        Args:
            delivered: ``(..., N + E, 12)``: own states at ``t - tau`` (N rows), then the sender's
                state as received on each channel (E rows) -- :attr:`network.Delivery.stacked`.
            current: ``(..., N, 12)`` current states, only for ``derivative_source="current"``.
        """
        return self._network_sum(self._delayed_chains(delivered, current))

    def _delayed_chains(self, delivered: np.ndarray, current: np.ndarray | None) -> np.ndarray:
        rates = None
        if self.config.derivative_source == "current":
            rates = np.concatenate([current, current[..., self.senders, :]], axis=-2)
        return chain_coordinates(delivered, self.config.g, rates)

    def _network_sum(self, c: np.ndarray) -> np.ndarray:
        """The graph sum from (..., N + E, 10) delayed chain coordinates (own rows, then channels)."""
        n = self.n_agents
        out = np.zeros(c.shape[:-2] + (n, 10))
        if self.receivers.size:
            diff = (c[..., self.receivers, :] - c[..., n:, :]) * self.weights
            out[..., self._has_in, :] = np.add.reduceat(diff, self._starts, axis=-2)
        return out

    def __call__(self, state: np.ndarray, delivered: np.ndarray, feedforward: np.ndarray | None = None) -> Command:
        """Thesis inputs for ``(..., N, 12)`` current states and the delivered delayed states.

        ``feedforward`` (3,) [z, y, x chain inputs] is a virtual leader's input beyond its local
        law, added undelayed to every follower's virtual input (6.4.2).
        """
        g, n = self.config.g, self.n_agents
        if self.config.derivative_source == "delayed":
            # one pass over current and delayed rows: numpy's per-call cost dominates at small N
            both = chain_coordinates(np.concatenate([state, delivered], axis=-2), g)
            s, net = both[..., :n, :], self._network_sum(both[..., n:, :])
        else:
            s, net = chain_coordinates(state, g), self.network_sum(delivered, state)
        virtual = s @ self._L - net @ self._K  # (..., N, 3): u'_1 (z), u'_2 (y), u'_3 (x)
        if feedforward is not None:
            virtual[..., 1:, :] += feedforward
        phi, theta = state[..., 3], state[..., 4]
        v, vd, w, wd = s[..., V], s[..., VD], s[..., W_], s[..., WD]
        u = np.empty(state.shape[:-1] + (4,))
        u[..., 0] = (virtual[..., 0] + g) / (np.cos(phi) * np.cos(theta))  # (5.2)
        u[..., 1] = (virtual[..., 1] - 2.0 * wd * wd * w / (g * g + w * w)) / -(g + w * w / g)  # (5.3)
        u[..., 2] = (virtual[..., 2] - 2.0 * vd * vd * v / (g * g + v * v)) / (g + v * v / g)  # (5.4)
        kp, kd = self.config.gains.yaw_pd
        u[..., 3] = -kp * state[..., 5] - kd * state[..., 11]  # (5.1)
        return Command(u=u, virtual=virtual)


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
