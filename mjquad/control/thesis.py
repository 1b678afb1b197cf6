"""The thesis's consensus controller (5.1)-(5.4), vectorised over agents and any batch axis.

State per agent, thesis order (Appendix A.2): ``[x y z, phi theta psi, xd yd zd, phid thetad psid]``.
Each vehicle is decoupled (3.30)-(3.34) into a z chain ``[z, zd]``, an x chain ``[x, xd, v, vd]``
with ``v = g tan(theta)``, a y chain ``[y, yd, w, wd]`` with ``w = -g tan(phi)``, and a local yaw
double integrator. The law (4.2)/(4.7) for chain c of agent i is

    u'_i = l_c s_i(t) - k_c sum_j a_ij (s_i(t - tau) - s_j(t - tau_ij(t)))

and (5.2)-(5.4) map the virtual inputs back to ``u1 = T/m`` and ``eta_dd = (u2, u3, u4)``.
The torque map (:mod:`mjquad.control.torque`) turns ``eta_dd`` into body torques for a rigid
body; :class:`ThesisController` combines both into the wrench the plant receives.
This module never imports mujoco.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.core.errors import ConfigError
from mjquad.control.gains import Gains
from mjquad.network.layer import Delivery
from mjquad.control.flight import Setpoints
from mjquad.control.options import LawTerms, ThesisOptions
from mjquad.control.protocol import ControllerContext, Wrench
from mjquad.control.torque import TORQUE_MAPS, body_torque  # noqa: F401  (body_torque: re-exported)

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


@dataclasses.dataclass(frozen=True)
class LawArrays:
    """The thesis law as arrays, for a compiled tick (:meth:`ThesisController.arrays`).

    Attributes:
        L, K: (10, 3) chain coordinates -> [u'_1 (z), u'_2 (y), u'_3 (x)], local and network gains.
        receivers, weights: (E,) the channels' receivers (sorted) and weights a_ij.
        has_in, starts: (H,) the agents that receive, and where their channels start.
        g: gravity [m/s^2]; yaw_pd: (kp, kd) of the yaw loop (5.1); mass [kg]; inertia (3,) [kg m^2].
        thesis_map: the torque map as printed, (3.13) (erratum 2), instead of the exact one.
        derivative_source: ``"delayed"`` or ``"current"`` (erratum 1).
        offsets: ``(2N + E, 10)`` constant formation offsets of the current then the delivered rows
            (a formation in the world frame), zeros without a formation; None for a formation
            whose offsets turn with the leader (computed per tick and delay).
        station: ``(3,)`` the leader's station [m] (:meth:`ThesisController.setpoints`), or None.
    """

    L: np.ndarray
    K: np.ndarray
    receivers: np.ndarray
    weights: np.ndarray
    has_in: np.ndarray
    starts: np.ndarray
    g: float
    yaw_pd: tuple
    mass: float
    inertia: np.ndarray
    thesis_map: bool
    derivative_source: str
    offsets: np.ndarray | None
    station: np.ndarray | None = None

    @classmethod
    def inert(cls, topology, g: float, mass: float, inertia) -> "LawArrays":
        """No law: the graph's channels and the vehicle's figures, zero gains (a compiled tick
        whose controller stage is Python's still delivers on the graph)."""
        r = np.array(topology.receivers, dtype=np.intp)
        has_in, starts = np.unique(r, return_index=True)
        return cls(np.zeros((10, 3)), np.zeros((10, 3)), r, np.array(topology.weights, dtype=float), has_in, starts,
                   float(g), (0.0, 0.0), float(mass), np.array(inertia, dtype=float), False, "delayed",
                   np.zeros((2 * topology.n_agents + r.size, 10)))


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

    def __call__(self, state: np.ndarray, delivered: np.ndarray, feedforward: np.ndarray | None = None,
                 offsets: np.ndarray | None = None) -> Command:
        """Thesis inputs for ``(..., N, 12)`` current states and the delivered delayed states.

        ``feedforward`` (3,) [z, y, x chain inputs] is a virtual leader's input beyond its local
        law, added undelayed to every follower's virtual input (6.4.2) (or ``(N - 1, 3)``, one per
        follower). ``offsets`` ``(2N + E, 10)``: formation offsets in chain coordinates of the
        current rows, then the delivered rows (:mod:`mjquad.control.formation`); the law acts on
        ``s - offsets`` (None: no formation, the thesis law as it is).
        """
        return self.decouple(state, *self.terms(state, delivered, offsets), feedforward)

    def terms(self, state: np.ndarray, delivered: np.ndarray, offsets: np.ndarray | None = None):
        """``(s, net, s_law)``: the current chain coordinates ``(..., N, 10)``, the graph sum and
        what the local law acts on (``s - offsets``; None without a formation: ``s``)."""
        g, n = self.config.g, self.n_agents
        if self.config.derivative_source == "delayed":
            # one pass over current and delayed rows: numpy's per-call cost dominates at small N
            both = chain_coordinates(np.concatenate([state, delivered], axis=-2), g)
            if offsets is None:
                return both[..., :n, :], self._network_sum(both[..., n:, :]), None
            rel = both - offsets
            return both[..., :n, :], self._network_sum(rel[..., n:, :]), rel[..., :n, :]
        s = chain_coordinates(state, g)
        if offsets is None:
            return s, self.network_sum(delivered, state), None
        net = self._network_sum(self._delayed_chains(delivered, state) - offsets[..., n:, :])
        return s, net, s - offsets[..., :n, :]

    def decouple(self, state: np.ndarray, s: np.ndarray, net: np.ndarray, s_law: np.ndarray | None,
                 feedforward: np.ndarray | None, extra: np.ndarray | None = None) -> Command:
        """The virtual inputs ``l s - k net`` and (5.1)-(5.4) from current chain coordinates ``s``
        ``(..., N, 10)`` and the graph sum ``net`` ``(..., N, 10)``; ``s_law`` (formation:
        ``s - offsets``) replaces ``s`` in the local law, never in the inverse maps (5.2)-(5.4).
        ``extra`` ``(..., N, 3)``: added to every agent's virtual inputs (:mod:`mjquad.control.options`)."""
        g = self.config.g
        virtual = (s if s_law is None else s_law) @ self._L - net @ self._K  # (..., N, 3): u'_1 (z), u'_2 (y), u'_3 (x)
        if feedforward is not None:
            virtual[..., 1:, :] += feedforward
        if extra is not None:
            virtual += extra
        phi, theta = state[..., 3], state[..., 4]
        v, vd, w, wd = s[..., V], s[..., VD], s[..., W_], s[..., WD]
        u = np.empty(state.shape[:-1] + (4,))
        u[..., 0] = (virtual[..., 0] + g) / (np.cos(phi) * np.cos(theta))  # (5.2)
        u[..., 1] = (virtual[..., 1] - 2.0 * wd * wd * w / (g * g + w * w)) / -(g + w * w / g)  # (5.3)
        u[..., 2] = (virtual[..., 2] - 2.0 * vd * vd * v / (g * g + v * v)) / (g + v * v / g)  # (5.4)
        kp, kd = self.config.gains.yaw_pd
        u[..., 3] = -kp * state[..., 5] - kd * state[..., 11]  # (5.1)
        return Command(u=u, virtual=virtual)


class ThesisController:
    """The thesis law as a :class:`~mjquad.control.protocol.Controller`: (5.1)-(5.4) on the
    delivered delayed states, then ``T = m u1`` and the torque map with the nominal inertia.

    Built from a :class:`~mjquad.control.protocol.ControllerContext` (registered as ``"thesis"``);
    its options (the ``[controller]`` table's keys) are :class:`ThesisOptions`.
    """

    Options = ThesisOptions

    def __init__(self, ctx: ControllerContext):
        topo = ctx.topology
        self.ctx = ctx
        self.law = ConsensusController(
            ControllerConfig(ctx.gains, ctx.gravity, ctx.torque_map, ctx.derivative_source),
            topo.receivers, topo.senders, topo.weights, topo.n_agents,
        )
        self.mass = float(ctx.mass)
        self.inertia = np.asarray(ctx.inertia, dtype=float)
        self.formation = None  # formation offsets (ctx.formation), else the thesis law untouched
        # (N - 1, 3) virtual-input correction a safety filter holds (control/safety.py), else None
        self.safety_feedforward = None
        if getattr(ctx, "formation", None) is not None:
            from mjquad.control.formation import FormationTerms

            self.formation = FormationTerms(ctx.formation, topo.senders, ctx.own_delay, ctx.leader)
        self.options = getattr(ctx, "options", None) or ThesisOptions()
        self.terms = None  # station-keeping and integral action (control/options.py), else the thesis law
        if self.options.active:
            station = getattr(ctx, "station", None)
            self.terms = LawTerms(self.options, ctx.gains.l2, ctx.gains.l4, topo.n_agents, 1.0 / ctx.control_rate,
                                  np.zeros(3) if station is None else station)

    def arrays(self) -> LawArrays:
        """The law's gains, graph and vehicle figures as arrays (copies), for a compiled tick."""
        lw = self.law
        c = lw.config
        return LawArrays(lw._L.copy(), lw._K.copy(), lw.receivers.copy(), lw.weights[:, 0].copy(), lw._has_in.copy(),
                         lw._starts.copy(), float(c.g), tuple(map(float, c.gains.yaw_pd)), self.mass,
                         self.inertia.copy(), c.torque_map == "thesis", c.derivative_source, self._static_offsets(),
                         _copy(getattr(self.ctx, "station", None)))

    def _static_offsets(self) -> np.ndarray | None:
        n, e = self.law.n_agents, self.law.receivers.size
        if self.formation is None:
            return np.zeros((2 * n + e, 10))
        if not self.formation.static:
            return None
        offsets, _ = self.formation(0.0, np.zeros(e), 0.0)
        return np.array(offsets, dtype=float)

    def feedforward(self, t: float) -> np.ndarray | None:
        """A virtual leader's input beyond its local law, ``r = u_L - l x_L`` (6.4.2), or None."""
        leader = self.ctx.leader
        if leader is None:
            return None
        return leader.chain_input(t) - self.law.local_law(leader.state(t))

    def wrench(self, cmd: Command, state: np.ndarray, body_rates: np.ndarray) -> Wrench:
        """Thrust ``m u1`` [N] and the body torques [N m] realising ``eta_dd = u[1:4]``."""
        u = cmd.u
        act = np.empty_like(u)
        act[..., 0] = self.mass * u[..., 0]
        act[..., 1:4] = body_torque(state[..., 3:6], state[..., 9:12], u[..., 1:4], body_rates, self.inertia,
                                    self.law.config.torque_map)
        return Wrench(act, u, cmd.virtual)

    def __call__(self, t: float, state: np.ndarray, delivery: Delivery, body_rates: np.ndarray) -> Wrench:
        return self.wrench(self.command(t, state, delivery), state, body_rates)

    def command(self, t: float, state: np.ndarray, delivery: Delivery) -> Command:
        """The thesis inputs and virtual inputs of this tick, before the torque map: the law on
        ``s - D`` with formation offsets (fed forward when they turn), a virtual leader's and a
        safety filter's feedforward, and the options' terms where any is on."""
        offsets, ff = None, self.feedforward(t)
        if self.formation is not None:
            offsets, ff_formation = self.formation(t, delivery.delays, float(delivery.own[..., 0, 5]))
            ff = _plus(ff, ff_formation)
        ff = _plus(ff, self.safety_feedforward)
        if self.terms is None:
            return self.law(state, delivery.stacked, ff, offsets)
        s, net, s_law = self.law.terms(state, delivery.stacked, offsets)
        cmd = self.law.decouple(state, s, net, s_law, ff, self.terms(s, s if s_law is None else s_law, net))
        self.terms.applied(cmd.virtual)
        return cmd

    def setpoints(self, t: float, state: np.ndarray, delivery: Delivery, position_gain: np.ndarray) -> Setpoints:
        """The law as an outer loop over an onboard stack (:mod:`mjquad.control.flight`) whose
        position gain is ``position_gain`` (3,) [1/s^2]. Each follower's acceleration demand is the
        z chain's law (the double-integrator chain whose gains the LMI designed at this delay)
        applied on x, y and z alike,

            a_i = l_2 [p_i, v_i] - k_2 sum_j a_ij ([p_i, v_i](t - tau) - [p_j, v_j](t - tau_ij)),

        sent as the position setpoint ``p_i + a_i / K_p`` with its own velocity (the stack's
        position loop then demands a_i, and its integral integrates the consensus demand: a steady
        disturbance, wind or a mass error, leaves no consensus error), yaw 0 as (5.1). The leader,
        with no incoming channel and no position feedback in the thesis (l2[0] = 0), holds its
        station (its initial position). Formation offsets apply."""
        offsets = None
        if self.formation is not None:
            offsets, _ = self.formation(t, delivery.delays, float(delivery.own[..., 0, 5]))
        s, net, s_law = self.law.terms(state, delivery.stacked, offsets)
        local = s if s_law is None else s_law
        lz, lzd, kz, kzd = (self.law._L[Z, 0], self.law._L[ZD, 0], self.law._K[Z, 0], self.law._K[ZD, 0])
        acc = np.stack([lz * local[..., c] + lzd * local[..., cd] - kz * net[..., c] - kzd * net[..., cd]
                        for c, cd in ((X, XD), (Y, YD), (Z, ZD))], axis=-1)
        pos, vel = state[..., 0:3] + acc / np.asarray(position_gain, dtype=float), state[..., 6:9].copy()
        station = getattr(self.ctx, "station", None)
        pos[..., 0, :] = state[..., 0, 0:3] if station is None else station
        vel[..., 0, :] = 0.0
        n = state.shape[:-1]
        return Setpoints(pos, vel, np.zeros(n + (3,)), np.zeros(n), np.ones(n, dtype=bool))


def _copy(a) -> np.ndarray | None:
    return None if a is None else np.array(a, dtype=float)


def _plus(a: np.ndarray | None, b: np.ndarray | None) -> np.ndarray | None:
    return b if a is None else a if b is None else a + b
