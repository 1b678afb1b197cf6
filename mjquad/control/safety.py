"""Collision avoidance on delayed information: a control-barrier-function filter between a
consensus law and the vehicles (a controller wrapper: :class:`SafetyFilter` composes with any
controller whose :class:`~mjquad.control.protocol.Wrench` reports its virtual inputs).

The abstraction (assumptions, stated once):

1. Each follower's position is a double integrator ``p'' = a``. The z chain is one exactly
   (``u'_z = z''``). The x and y chains are fourth order (``x'''' = u'``); their local law
   ``l4 = [0, -l_v, -k_a, -k_j]`` makes the acceleration ``v`` a second-order servo
   ``u' = k_a (a_ref - v) - k_j v'`` (``k_a = 11``, ``k_j = 6`` for the thesis's l4: natural
   frequency 3.3 rad/s, damping 0.9), so the law's *implied* acceleration is
   ``a_nom = v + (u' + k_j v') / k_a`` and a correction ``da`` of it is the input change
   ``k_a da``. The servo's lag is not modelled: the barrier rate ``lambda`` (default 1 1/s) is
   kept below the servo's bandwidth (3.3 rad/s).
2. Pairwise barrier ``h = |p_i - p_j|^2 - D_ij^2`` of relative degree 2, enforced as
   ``h'' + 2 lambda h' + lambda^2 h >= 0`` (an exponential CBF, both poles at ``-lambda``), i.e.
   ``2 p . (a_i - a_j) >= -(2 |v|^2 + 4 lambda p . v + lambda^2 h)``. Responsibility is shared:
   a follower takes half of a follower pair that hears it back, all of a pair with the leader (the
   leader never yields) or with an agent that does not hear it; the other agent's acceleration is
   taken as zero. Each pair's constraint is met by the smallest correction (closed form: the
   projection onto its half-space); the corrections of an agent's pairs are summed and clipped to
   ``accel_limit``: exact with one active pair, an approximation of the small QP otherwise.
3. Information: the agent's own state is current (it measures it); a neighbour's is what the
   network delivered, ``age`` seconds old. ``delay-unaware`` uses it as if current, with
   ``D_ij = D``. ``delay-aware`` inflates the distance by what the neighbour may have moved since:
   ``D_ij = D + v_max age + a_max age^2 / 2`` (``v_max``, ``a_max`` are bounds on any vehicle's
   speed and acceleration, the scenario's ``safety`` table; a run that breaks them voids the
   guarantee, and :attr:`SafetyFilter.violations` counts the ticks where a delivered speed did).

The arithmetic is one function over arrays, :func:`cbf_correction`, written in loops over the P
heard pairs so that the compiled tick (mjquad.sim.kernel) compiles it with numba and the filter
calls that (:attr:`SafetyFilter.solve`); uncompiled, it is plain Python. Never imports mujoco.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjquad.control.protocol import ControllerContext, Wrench
from mjquad.control.thesis import Command, ThesisController
from mjquad.control.torque import body_torque
from mjquad.core.errors import ConfigError, StageFailure

MODES = ("off", "delay-unaware", "delay-aware")


@dataclasses.dataclass(frozen=True)
class SafetySettings:
    """The filter's parameters (from the scenario's ``[safety]`` table).

    Attributes:
        mode: ``delay-unaware`` or ``delay-aware`` (``off`` builds no filter).
        distance: D [m], > 0: the closest the centres of two vehicles may come.
        v_max: speed bound of any vehicle [m/s] (delay-aware margin).
        a_max: acceleration bound [m/s^2] (delay-aware margin).
        rate: barrier rate lambda [1/s].
        accel_limit: largest acceleration correction of one follower [m/s^2].
        damping: on a pair whose constraint is active, the relative velocity across the pair's
            line is damped at this rate [1/s] (the share of it): it does not change ``p . a``, so
            the pair's constraint still holds, and it stops the pairs sliding round each other
            for ever (the consensus pull is not along the line between two blocked vehicles).
        update_rate: how often the correction is recomputed [Hz] (it is held in between and, for
            the thesis controller, applied from the next tick on: 1 ms late at 1 kHz).
        receivers, senders: the ``(P,)`` heard pairs ``j -> i`` (receiver i filters), or None for
            the consensus graph's channels.
        beacons: a network (``publish(t, states)``, ``deliver(t)``) carrying the pairs' states when
            they are not the consensus channels, else None.
    """

    mode: str
    distance: float
    v_max: float = 2.0
    a_max: float = 1.5
    rate: float = 1.0
    accel_limit: float = 4.0
    damping: float = 0.0
    update_rate: float = 100.0
    receivers: np.ndarray | None = None
    senders: np.ndarray | None = None
    beacons: object = None

    def __post_init__(self):
        if self.mode not in MODES[1:]:
            raise ConfigError(f"safety.mode = {self.mode!r}: expected one of {', '.join(MODES)}")
        if not (np.isfinite(self.distance) and self.distance > 0):
            raise ConfigError(f"safety.distance = {self.distance!r}: expected a number > 0 m")

    def margin(self, age: np.ndarray) -> np.ndarray:
        """The distance D_ij [m] for messages ``age`` [s] old (the margin rule)."""
        if self.mode == "delay-unaware":
            return np.full(np.shape(age), self.distance)
        return self.distance + self.v_max * age + 0.5 * self.a_max * age * age


ACTIVE, SPEEDING = 1, 2  # cbf_correction's flags: a pair's constraint is active; a delivered speed broke v_max


def cbf_correction(state, other, dist, virtual, rec, share, params, da):
    """The filter's corrections (module docstring, assumptions 1-2) into ``da`` ``(N, 3)``
    [m/s^2, world x, y, z; the leader's row zero]; returns the flags ``ACTIVE | SPEEDING``.

    ``state`` ``(N, 12)`` the agents' own states, ``other`` ``(P, 12)`` the heard ones, ``dist``
    ``(P,)`` each pair's distance D_ij [m], ``virtual`` ``(N, 3)`` the law's virtual inputs (z, y, x
    chains), ``rec`` ``(P,)`` the receivers, ``share`` ``(P,)`` each pair's share, ``params`` =
    (g, lambda, k_a, k_j, damping, accel_limit, v_max). Where no constraint is active ``da`` is zero."""
    g, lam, k_a, k_j, damping, limit, v_max = (params[0], params[1], params[2], params[3], params[4], params[5],
                                               params[6])
    flags = 0
    for i in range(da.shape[0]):
        for c in range(3):
            da[i, c] = 0.0
    for q in range(rec.size):
        i = rec[q]
        if other[q, 6] ** 2 + other[q, 7] ** 2 + other[q, 8] ** 2 > v_max ** 2:
            flags |= SPEEDING
        # the implied accelerations (assumption 1): z exact, x and y through the servo
        ax = g * math.tan(state[i, 4]) + (virtual[i, 2] + k_j * g * state[i, 10] / math.cos(state[i, 4]) ** 2) / k_a
        ay = -g * math.tan(state[i, 3]) + (virtual[i, 1] - k_j * g * state[i, 9] / math.cos(state[i, 3]) ** 2) / k_a
        az = virtual[i, 0]
        px, py, pz = state[i, 0] - other[q, 0], state[i, 1] - other[q, 1], state[i, 2] - other[q, 2]
        vx, vy, vz = state[i, 6] - other[q, 6], state[i, 7] - other[q, 7], state[i, 8] - other[q, 8]
        pp, pv, vv = px * px + py * py + pz * pz, px * vx + py * vy + pz * vz, vx * vx + vy * vy + vz * vz
        b = 2.0 * vv + 4.0 * lam * pv + lam * lam * (pp - dist[q] * dist[q])
        c = 2.0 * (px * ax + py * ay + pz * az) + share[q] * b  # >= 0 is safe
        if c >= 0.0:
            continue
        flags |= ACTIVE
        k = -0.5 * c / pp  # the projection onto the half-space: da = -c p / (2 |p|^2)
        cx, cy, cz = k * px, k * py, k * pz
        if damping > 0.0:  # across-line damping (p . correction = 0)
            h, w = pv / pp, share[q] * damping
            cx, cy, cz = cx - w * (vx - h * px), cy - w * (vy - h * py), cz - w * (vz - h * pz)
        da[i, 0] += cx
        da[i, 1] += cy
        da[i, 2] += cz
    if flags & ACTIVE:
        for i in range(da.shape[0]):
            norm = math.sqrt(da[i, 0] ** 2 + da[i, 1] ** 2 + da[i, 2] ** 2)
            scale = min(1.0, limit / max(norm, 1e-12))
            for c in range(3):
                da[i, c] = 0.0 if i == 0 else da[i, c] * scale
    return flags


def all_pairs(n_agents: int) -> tuple[np.ndarray, np.ndarray]:
    """Every follower hears every other agent: receiver-sorted ``(receivers, senders)``."""
    rec, snd = np.meshgrid(np.arange(1, n_agents), np.arange(n_agents), indexing="ij")
    keep = rec != snd
    return rec[keep].astype(np.intp), snd[keep].astype(np.intp)


class SafetyFilter:
    """``inner`` (a controller) followed by the CBF filter of the module docstring.

    Built from the context (``ctx.safety`` a :class:`SafetySettings`); call as a controller.
    Attributes after a run: ``ticks`` (filtered ticks), ``active`` (ticks with a correction),
    ``violations`` (updates where a delivered speed exceeded ``v_max``).
    """

    def __init__(self, inner, ctx: ControllerContext):
        cfg: SafetySettings = ctx.safety
        self.inner, self.cfg, self.ctx = inner, cfg, ctx
        topo = ctx.topology
        self.n = topo.n_agents
        if cfg.receivers is None:
            rec, snd = np.asarray(topo.receivers, dtype=np.intp), np.asarray(topo.senders, dtype=np.intp)
        else:
            rec, snd = np.asarray(cfg.receivers, dtype=np.intp), np.asarray(cfg.senders, dtype=np.intp)
        self.rec, self.snd = rec, snd
        heard = set(zip(rec.tolist(), snd.tolist()))
        # Share of the pair's constraint: half when the other one hears back and yields (a follower).
        back = np.array([(j, i) in heard and j != 0 for i, j in zip(rec.tolist(), snd.tolist())], dtype=bool)
        self.share = np.where(back, 0.5, 1.0)
        l4 = np.asarray(ctx.gains.l4, dtype=float)
        self.k_a, self.k_j = -float(l4[2]), -float(l4[3])
        if self.k_a <= 0:
            raise ConfigError(f"gains.l4 = {l4.tolist()}: the safety filter needs a stabilising local law (l4[2] < 0)")
        self.mass, self.inertia = float(ctx.mass), np.asarray(ctx.inertia, dtype=float)
        self.params = np.array([ctx.gravity, cfg.rate, self.k_a, self.k_j, cfg.damping, cfg.accel_limit, cfg.v_max])
        self.solve = cbf_correction  # the compiled tick sets its numba-compiled form
        self._da = np.zeros((self.n, 3))
        # the thesis controller (not a subclass with its own law) is corrected before its torque map
        self.fast = type(inner).__call__ is ThesisController.__call__
        terms = getattr(inner, "terms", None)
        if not self.fast and terms is not None and any(terms.observe):
            raise ConfigError("controller.disturbance_bandwidth: with safety.mode on, only the thesis controller "
                              "tells its observers the filter's correction (they would cancel it as a disturbance)")
        self.ticks = self.active = self.violations = 0
        # the correction is recomputed every `every` ticks and held in between (cfg.update_rate)
        self.every = max(1, int(round(ctx.control_rate / cfg.update_rate)))
        self._k = 0
        self.dv = np.zeros((self.n, 3))  # held virtual-input correction (z, y, x chains)

    def _neighbours(self, t: float, state: np.ndarray, delivery) -> tuple[np.ndarray, np.ndarray]:
        """``(P, 12)`` the heard states and ``(P,)`` their ages [s]."""
        if self.cfg.beacons is None:
            return delivery.neighbours, np.asarray(delivery.delays, dtype=float)
        self.cfg.beacons.publish(t, state)
        d = self.cfg.beacons.deliver(t)
        return d.neighbours, np.asarray(d.delays, dtype=float)

    def correction(self, t: float, state: np.ndarray, delivery, virtual: np.ndarray) -> np.ndarray | None:
        """``(N, 3)`` acceleration corrections da [m/s^2] (world x, y, z; the leader's row zero),
        or None where no pair's constraint is active."""
        other, age = self._neighbours(t, state, delivery)
        flags = self.solve(np.ascontiguousarray(state, dtype=float), np.ascontiguousarray(other, dtype=float),
                           np.asarray(self.cfg.margin(age), dtype=float), np.ascontiguousarray(virtual, dtype=float),
                           self.rec, self.share, self.params, self._da)
        if flags & SPEEDING:  # the margin's speed bound broken
            self.violations += 1
        return self._da if flags & ACTIVE else None

    def __call__(self, t: float, state: np.ndarray, delivery, body_rates: np.ndarray) -> Wrench:
        self.ticks += 1
        update = self._k % self.every == 0
        self._k += 1
        if self.fast:  # the thesis controller adds the held correction to its virtual inputs itself
            w = self.inner(t, state, delivery, body_rates)
            if update:
                self._update(t, state, delivery, w.virtual - self.dv)  # the law's own virtual inputs
                self.inner.safety_feedforward = self.dv[1:] if self.dv.any() else None
            self.active += bool(self.dv.any())
            return w
        w = self.inner(t, state, delivery, body_rates)
        if w.virtual is None or w.u is None:
            raise ConfigError("safety.mode: the controller reports no virtual inputs; the safety filter needs "
                              "a decoupling controller (thesis, predictor)")
        if update:
            self._update(t, state, delivery, w.virtual)
        if not self.dv.any():
            return w
        self.active += 1
        cmd = self._corrected(Command(w.u, w.virtual), self.dv, state)
        act = np.empty_like(cmd.u)
        act[:, 0] = self.mass * cmd.u[:, 0]
        act[:, 1:4] = body_torque(state[:, 3:6], state[:, 9:12], cmd.u[:, 1:4], body_rates, self.inertia,
                                  self.ctx.torque_map)
        return Wrench(act, cmd.u, cmd.virtual)

    def _update(self, t: float, state: np.ndarray, delivery, virtual: np.ndarray) -> None:
        """A new held correction ``dv`` [virtual-input units] from this tick's states."""
        da = self.correction(t, state, delivery, virtual)
        if da is None:
            self.dv[:] = 0.0
        else:
            self.dv[:, 0], self.dv[:, 1], self.dv[:, 2] = da[:, 2], self.k_a * da[:, 1], self.k_a * da[:, 0]
        StageFailure.check("the safety filter ([safety])", self.dv, t)

    def _corrected(self, cmd: Command, dv: np.ndarray, state: np.ndarray) -> Command:
        """Virtual inputs ``+ dv`` and (5.2)-(5.4), which are linear in them."""
        g = self.ctx.gravity
        tan = np.tan(state[:, 3:5])
        u = cmd.u.copy()
        u[:, 0] += dv[:, 0] / np.prod(np.cos(state[:, 3:5]), axis=1)  # (5.2)
        u[:, 1] += dv[:, 1] / -(g + g * tan[:, 0] ** 2)  # (5.3): w = -g tan(phi)
        u[:, 2] += dv[:, 2] / (g + g * tan[:, 1] ** 2)  # (5.4): v = g tan(theta)
        return Command(u, cmd.virtual + dv)
