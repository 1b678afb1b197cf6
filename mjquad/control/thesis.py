"""The thesis's consensus controller (5.1)-(5.4), on ``(..., N, 12)`` states.

State per agent, thesis order (Appendix A.2): ``[x y z, phi theta psi, xd yd zd, phid thetad psid]``.
Each vehicle is decoupled (3.30)-(3.34) into a z chain ``[z, zd]``, an x chain ``[x, xd, v, vd]``
with ``v = g tan(theta)``, a y chain ``[y, yd, w, wd]`` with ``w = -g tan(phi)``, and a local yaw
double integrator. The law (4.2)/(4.7) for chain c of agent i is

    u'_i = l_c s_i(t) - k_c sum_j a_ij (s_i(t - tau) - s_j(t - tau_ij(t)))

and (5.2)-(5.4) map the virtual inputs back to ``u1 = T/m`` and ``eta_dd = (u2, u3, u4)``.
The torque map (:mod:`mjquad.control.torque`) turns ``eta_dd`` into body torques for a rigid
body; :class:`ThesisController` combines both into the wrench the plant receives.

Each step of the law is written once, in loop form over one fleet's rows
(:mod:`mjquad.control.stages`): the compiled tick composes those functions, and this module calls
the same ones (their compiled forms where the kernel is loaded) on each fleet of its arguments.
This module never imports mujoco.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.core.errors import ConfigError
from mjquad.control.gains import Gains
from mjquad.network.layer import Delivery
from mjquad.control import stages
from mjquad.control.flight import SP_COLS, Setpoints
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


def _tangents(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """tan phi, tan theta, cos phi, cos theta (R,) of state rows ``x`` (R, 12)."""
    phi, theta = x[:, 3], x[:, 4]
    return np.tan(phi), np.tan(theta), np.cos(phi), np.cos(theta)


def _trig(x: np.ndarray) -> np.ndarray:
    """(4, R) cos phi, sin phi, cos theta, sin theta of state rows ``x`` (R, 12)."""
    phi, theta = x[:, 3], x[:, 4]
    return np.array([np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)])


def _rows(a, width: int) -> np.ndarray:
    """``a`` (..., width) as contiguous float rows (R, width)."""
    return np.ascontiguousarray(a, dtype=float).reshape(-1, width)


def chain_coordinates(state: np.ndarray, g: float, rates_from: np.ndarray | None = None) -> np.ndarray:
    """(..., 12) states -> (..., 10) chain coordinates ``[z zd, x xd v vd, y yd w wd]``
    (:func:`mjquad.control.stages.chain_rows`).

    ``rates_from`` (same shape as ``state``) supplies the pitch/roll and their rates used for
    ``vd``/``wd`` (erratum 1's thesis mode); by default ``state`` itself.
    """
    x = _rows(state, 12)
    out = np.empty((x.shape[0], 10))
    stages.form(stages.chain_rows)(x, *_tangents(x), float(g), out, 0)
    if rates_from is not None:
        src = chain_coordinates(rates_from, g).reshape(-1, 10)
        out[:, VD], out[:, WD] = src[:, VD], src[:, WD]
    return out.reshape(np.shape(state)[:-1] + (10,))


def _fleets(shape: tuple) -> list[tuple]:
    """The indices of each fleet of a leading batch ``shape`` (``[()]`` for one fleet)."""
    return list(np.ndindex(*shape)) if shape else [()]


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
        c = chain_coordinates(state, self.config.g).reshape(-1, 10)
        zeros, out = np.zeros_like(c), np.empty((c.shape[0], 3))
        stages.form(stages.virtual_rows)(c, zeros, zeros, self._L, self._K, False, np.zeros_like(out), out)
        return out.reshape(np.shape(state)[:-1] + (3,))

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

    def _network_sum(self, c: np.ndarray, offsets: np.ndarray | None = None) -> np.ndarray:
        """The graph sum (:func:`mjquad.control.stages.graph_rows`) from (..., N + E, 10) delayed
        chain coordinates (own rows, then channels), less the offsets of those rows ``(N + E, 10)``."""
        n, e = self.n_agents, self.receivers.size
        lead = np.shape(c)[:-2]
        out, graph = np.empty(lead + (n, 10)), stages.form(stages.graph_rows)
        full, off, diff = np.zeros((2 * n + e, 10)), np.zeros((2 * n + e, 10)), np.empty((e, 10))
        if offsets is not None:
            off[n:] = offsets
        net = np.empty((n, 10))
        for b in _fleets(lead):
            full[n:] = c[b]
            graph(full, off, n, self.receivers, self.weights[:, 0], self._starts, self._has_in, diff, net)
            out[b] = net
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
        n = self.n_agents
        s = chain_coordinates(state, self.config.g)
        c = self._delayed_chains(delivered, state)
        if offsets is None:
            return s, self._network_sum(c), None
        return s, self._network_sum(c, offsets[..., n:, :]), s - offsets[..., :n, :]

    def decouple(self, state: np.ndarray, s: np.ndarray, net: np.ndarray, s_law: np.ndarray | None,
                 feedforward: np.ndarray | None, extra: np.ndarray | None = None) -> Command:
        """The virtual inputs ``l s - k net`` (:func:`mjquad.control.stages.virtual_rows`) and
        (5.1)-(5.4) (:func:`~mjquad.control.stages.inverse_rows`) from current chain coordinates
        ``s`` ``(..., N, 10)`` and the graph sum ``net`` ``(..., N, 10)``; ``s_law`` (formation:
        ``s - offsets``) replaces ``s`` in the local law, never in the inverse maps (5.2)-(5.4).
        ``extra`` ``(..., N, 3)``: added to every agent's virtual inputs (:mod:`mjquad.control.options`)."""
        g, n = self.config.g, self.n_agents
        kp, kd = self.config.gains.yaw_pd
        lead = np.shape(state)[:-2]
        virtual, u = np.empty(lead + (n, 3)), np.empty(lead + (n, 4))
        ff, zeros = np.zeros((n, 3)), np.zeros((n, 10))
        if feedforward is not None:
            ff[1:] = feedforward
        local = s if s_law is None else s_law
        v, w = np.empty((n, 3)), np.empty((n, 4))
        for b in _fleets(lead):
            x = _rows(state[b], 12)
            stages.form(stages.virtual_rows)(_rows(local[b], 10), zeros, _rows(net[b], 10), self._L, self._K,
                                             feedforward is not None, ff, v)
            if extra is not None:
                v += extra[b]
            stages.form(stages.inverse_rows)(x, _rows(s[b], 10), v, _trig(x), g, float(kp), float(kd), w)
            virtual[b], u[b] = v, w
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
        act = np.empty(np.shape(u))
        thesis_map, out = self.law.config.torque_map == "thesis", np.empty((self.law.n_agents, 4))
        for b in _fleets(np.shape(u)[:-2]):
            x = _rows(state[b], 12)
            stages.form(stages.torque_rows)(x, _rows(body_rates[b], 3), _rows(u[b], 4), _trig(x), self.mass,
                                            self.inertia, thesis_map, out)
            act[b] = out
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
        s, net, _ = self.law.terms(state, delivery.stacked, offsets)
        n = self.law.n_agents
        off = np.zeros((n, 10)) if offsets is None else _rows(offsets[:n], 10)
        station = getattr(self.ctx, "station", None)
        rows = np.empty((n, SP_COLS))
        stages.form(stages.setpoint_rows)(_rows(s, 10), _rows(net, 10), off, self.law._L, self.law._K,
                                          _rows(state, 12), np.zeros((n, 9)), False,
                                          np.asarray(position_gain, dtype=float), np.zeros(3) if station is None
                                          else np.asarray(station, dtype=float), station is not None, rows)
        return Setpoints(rows[:, 0:3], rows[:, 3:6], rows[:, 6:9], rows[:, 9], rows[:, 10] != 0.0)


def _copy(a) -> np.ndarray | None:
    return None if a is None else np.array(a, dtype=float)


def _plus(a: np.ndarray | None, b: np.ndarray | None) -> np.ndarray | None:
    return b if a is None else a if b is None else a + b
