"""The delayed-message layer of B fleets at once: one graph, each fleet its own delays, losses and RNG.

:class:`BatchNetwork` is B copies of :class:`mjquad.network.layer.Network` on the same channels
(``senders[e] -> receivers[e]``), publish period, semantics, message rate and initial-history
rule, with arrays ``(B, ...)`` in place of ``(...)``: states ``(B, N, 12)``, delays, counters and
ages ``(B, E)``. Each fleet's delay model, loss model and generator are its own, and each fleet's
numbers are bit-identical to its solo :class:`Network` (built the same way: the generator is split
``delay_rng, loss_rng = rng.spawn(2)`` exactly as there).

Why the models are re-expressed here rather than called: a solo sampler is one Python call per
fleet per tick. Here the fleets are grouped by model class at construction and each group is
one vectorised evaluation over ``(b, E)``:

* ``constant``: a fixed ``(b, E)`` block.
* ``sine``: ``tau + d sin(w t)`` with the per-fleet frequencies drawn from each fleet's stream.
* ``random``: the hold segments' draws are taken from each fleet's stream ``BLOCK`` segments at a
  time (``uniform(size=(K, E))`` yields the same doubles as K calls of ``size=E``), so the tick
  path indexes a table; a fleet's table is refilled (a loop over the fleets that ran out, once
  every ``BLOCK`` segments) when its segment index passes the end.
* ``trace``: fleets on the same trace share one ``np.interp`` over their ``(b * E,)`` read times.
* any other (a user's model): its own samplers, called one fleet at a time (documented fallback).

Loss models likewise: ``bernoulli`` and ``gilbert`` draw their uniforms ``BLOCK`` messages ahead
per fleet (the Gilbert-Elliott chain then steps vectorised over ``(b, E)``); another model falls
back to its samplers. Drawing ahead changes no value: each stream serves one purpose only.

The ring buffer and the packet slots are sized for the largest delay of the batch; a larger ring
holds the same samples, so it reads the same values. Pure numpy; never imports mujoco.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from mjquad.core.errors import ConfigError, require_positive
from mjquad.network.delays import ConstantDelay, DelayModel, RandomDelay, SinusoidalDelay, TraceDelay, TraceFileDelay
from mjquad.network.layer import INITIAL_HISTORIES, SEMANTICS, Delivery, _whole_periods
from mjquad.network.loss import BernoulliLoss, GilbertElliottLoss, LossModel

BLOCK = 4096  # segments / messages of random draws taken per fleet at a time


# -- delays ---------------------------------------------------------------------------------------
class _Group:
    """The fleets ``rows`` (indices into the batch) whose model is evaluated together."""

    def __init__(self, rows):
        self.rows = np.asarray(rows, dtype=np.intp)


class _Constant(_Group):
    def __init__(self, rows, models, n_channels, rngs):
        super().__init__(rows)
        self.value = np.array([np.full(n_channels, float(m.tau)) for m in models])

    def __call__(self, t):
        return self.value


class _Sine(_Group):
    def __init__(self, rows, models, n_channels, rngs):
        super().__init__(rows)
        self.w = np.array([2.0 * np.pi * m.channel_frequencies(n_channels, r) for m, r in zip(models, rngs)])
        self.tau = np.array([[float(m.tau)] for m in models])
        self.d = np.array([[float(m.bound)] for m in models])

    def __call__(self, t):
        return self.tau + self.d * np.sin(self.w * t)


class _Random(_Group):
    """Held uniform redraws: ``tau + U(-d, d)`` per segment ``m = floor(t rate + 1e-9)``."""

    def __init__(self, rows, models, n_channels, rngs):
        super().__init__(rows)
        self.models, self.rngs, self.e = list(models), list(rngs), n_channels
        self.rate = np.array([float(m.rate) for m in models])
        self.table = np.empty((len(self.models), BLOCK, n_channels))
        self.base = np.full(len(self.models), -BLOCK, dtype=np.int64)  # first segment in the table
        self._idx = np.arange(len(self.models))

    def _refill(self, i: int, m: int) -> None:
        mod = self.models[i]
        while self.base[i] + BLOCK <= m:  # the solo sampler draws every segment in order: so do we
            self.base[i] += BLOCK
            self.table[i] = mod.tau + self.rngs[i].uniform(-mod.bound, mod.bound, size=(BLOCK, self.e))

    def __call__(self, t):
        m = np.floor(t * self.rate + 1e-9).astype(np.int64)
        for i in np.nonzero(m >= self.base + BLOCK)[0]:  # once every BLOCK segments per fleet
            self._refill(int(i), int(m[i]))
        return self.table[self._idx, m - self.base]


class _Trace(_Group):
    """Fleets on one trace: ``interp(now + offset_ij)``, offsets drawn per fleet as the solo sampler does."""

    def __init__(self, rows, models, n_channels, rngs):
        super().__init__(rows)
        data = [m._data if isinstance(m, TraceFileDelay) else m for m in models]
        self.t, self.v = np.asarray(data[0].times, float), np.asarray(data[0].values, float)
        self.offsets = np.array([
            self.t[0] + r.uniform(0.0, d.spread, size=n_channels) if d.spread > 0 else np.full(n_channels, self.t[0])
            for d, r in zip(data, rngs)])

    def __call__(self, now):
        return np.interp(now + self.offsets, self.t, self.v)


class _Each(_Group):
    """Any other model: its own samplers, one call per fleet (the documented fallback)."""

    def __init__(self, rows, models, n_channels, rngs):
        super().__init__(rows)
        self.samplers = [m.sampler(n_channels, r) for m, r in zip(models, rngs)]

    def __call__(self, t):
        return np.array([f(t) for f in self.samplers])


def _delay_kind(model: DelayModel):
    """The group a model joins: (its evaluator class, what fleets must share to join it)."""
    if type(model) is ConstantDelay:
        return _Constant, "constant"
    if type(model) is SinusoidalDelay:
        return _Sine, "sine"
    if type(model) is RandomDelay:
        return _Random, "random"
    if type(model) in (TraceDelay, TraceFileDelay):
        d = model._data if isinstance(model, TraceFileDelay) else model
        return _Trace, ("trace", tuple(d.times), tuple(d.values))
    return _Each, "each"


class _Grouped:
    """``(B, E)`` values from groups of fleets, each evaluated at once and scattered into its rows."""

    def __init__(self, groups: list[_Group], n_fleets: int, n_channels: int, dtype=float):
        self.groups = groups
        self.out = np.empty((n_fleets, n_channels), dtype=dtype)
        self.single = groups[0] if len(groups) == 1 else None  # the usual case: no scatter

    def __call__(self, *args) -> np.ndarray:
        if self.single is not None:  # read-only use by the callers: no copy
            return self.single(*args)
        out = self.out.copy()
        for g in self.groups:  # one per model class in the batch, not per fleet
            out[g.rows] = g(*args)
        return out


def _group(models, rngs, n_channels, kind_of, dtype=float) -> _Grouped:
    by_kind: dict = {}
    for b, m in enumerate(models):
        cls, key = kind_of(m)
        by_kind.setdefault((cls, key), []).append(b)
    groups = [cls(rows, [models[b] for b in rows], n_channels, [rngs[b] for b in rows])
              for (cls, _), rows in by_kind.items()]
    return _Grouped(groups, len(models), n_channels, dtype)


def batch_delays(models: Sequence[DelayModel], n_channels: int, rngs: Sequence[np.random.Generator]) -> _Grouped:
    """A callable ``f(t) -> (B, E)`` delays [s], fleet b's bit-identical to ``models[b].sampler(E, rngs[b])``."""
    return _group(models, rngs, n_channels, _delay_kind)


# -- losses ---------------------------------------------------------------------------------------
class _NoLoss(_Group):
    def __init__(self, rows, models, n_channels, rngs):
        super().__init__(rows)
        self.none = np.zeros((len(self.rows), n_channels), dtype=bool)

    def __call__(self):
        return self.none


class _Blocked(_Group):
    """Uniforms drawn ``BLOCK`` messages ahead per fleet: ``(b, BLOCK, per_message, E)``."""

    per_message = 1

    def __init__(self, rows, models, n_channels, rngs):
        super().__init__(rows)
        self.models, self.rngs, self.e = list(models), list(rngs), n_channels
        self.table = np.empty((len(self.models), BLOCK, self.per_message, n_channels))
        self.next = BLOCK  # index of the next message's draws in the table

    def draws(self) -> np.ndarray:
        if self.next == BLOCK:  # every fleet of the group sends every message: refill together
            for i, r in enumerate(self.rngs):
                self.table[i] = r.random((BLOCK, self.per_message, self.e))
            self.next = 0
        u = self.table[:, self.next]
        self.next += 1
        return u


class _Bernoulli(_Blocked):
    def __init__(self, rows, models, n_channels, rngs):
        super().__init__(rows, models, n_channels, rngs)
        self.p = np.array([[float(m.p)] for m in models])

    def __call__(self):
        return self.draws()[:, 0] < self.p


class _Gilbert(_Blocked):
    """The two-state chain of :class:`GilbertElliottLoss`, stepped over ``(b, E)``."""

    per_message = 2  # u (the chain's step), then the loss draw: the solo sampler's order

    def __init__(self, rows, models, n_channels, rngs):
        col = lambda key: np.array([[float(getattr(m, key))] for m in models])  # noqa: E731
        self.p_gb, self.p_bg, self.lg, self.lb = col("p_gb"), col("p_bg"), col("loss_good"), col("loss_bad")
        # the solo sampler's first draw, at construction: the stationary start
        self.bad = np.array([r.random(n_channels) < m.p_gb / (m.p_gb + m.p_bg) for m, r in zip(models, rngs)])
        super().__init__(rows, models, n_channels, rngs)

    def __call__(self):
        d = self.draws()
        u = d[:, 0]
        self.bad = np.where(self.bad, u >= self.p_bg, u < self.p_gb)
        return d[:, 1] < np.where(self.bad, self.lb, self.lg)


class _EachLoss(_Each):
    def __call__(self):
        return np.array([f() for f in self.samplers])


def _loss_kind(model: LossModel | None):
    if model is None:
        return _NoLoss, "none"
    if type(model) is BernoulliLoss:
        return _Bernoulli, "bernoulli"
    if type(model) is GilbertElliottLoss:
        return _Gilbert, "gilbert"
    return _EachLoss, "each"


def batch_losses(models: Sequence[LossModel | None], n_channels: int, rngs) -> _Grouped:
    """A callable ``f() -> (B, E)`` bool, True where a message is lost; fleet b's bit-identical to
    ``models[b].sampler(E, rngs[b])`` (None: never lost)."""
    return _group(models, rngs, n_channels, _loss_kind, dtype=bool)


# -- the network ----------------------------------------------------------------------------------
class BatchHistory:
    """B fleets' published states ``(H, B, N, 12)``, read at per-fleet, per-row past times.

    The reads of :class:`mjquad.network.layer.History` (snap within 1e-7 of a publish instant,
    floor, interpolate towards the next sample) done elementwise over ``(B, R)``; a fleet
    interpolates (``s0 + frac (s1 - s0)`` on all its rows) exactly when its solo read would.
    """

    def __init__(self, initial: np.ndarray, period: float, horizon: float):
        self.period = float(period)
        self.size = int(math.ceil(horizon / self.period - 1e-9)) + 2
        self.initial = np.array(initial, dtype=float)
        b, n = self.initial.shape[:2]
        self.buffer = np.repeat(self.initial[None], self.size, axis=0)
        self.latest = -1
        # reads are one take of flat rows (slot, fleet, agent): far cheaper than a three-array gather
        self._flat, self._flat_initial = self.buffer.reshape(-1, 12), self.initial.reshape(-1, 12)
        self._fleet_row, self._slot_rows = (np.arange(b) * n)[:, None], b * n
        self._out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.start = np.zeros((b, 1), dtype=np.intp)  # per fleet: samples before this one read the initial fill

    def write(self, k: int, states: np.ndarray) -> None:
        self.buffer[k % self.size] = states
        self.latest = k

    def _buffers(self, r: int) -> tuple[np.ndarray, np.ndarray]:
        """Two (B, r, 12) output arrays for reads of r rows, reused every tick. Why: at a few
        hundred fleets a fresh temporary of this size is mmap'd and page-faulted per tick by glibc
        (an interpolation of 256 x 12 rows: 300-550 us with temporaries, 45-62 us into buffers)."""
        if r not in self._out:
            self._out[r] = (np.empty((self.initial.shape[0], r, 12)), np.empty((self.initial.shape[0], r, 12)))
        return self._out[r]

    def _samples(self, k: np.ndarray, agents: np.ndarray, rows: np.ndarray | None = None,
                 out: np.ndarray | None = None) -> np.ndarray:
        """Published samples ``k`` (B, R) (or (B, 1)) of ``agents`` (R,) -> (B, R, 12); the initial fill for k < 0.
        ``rows``: ``agents``' flat rows per fleet (B, R), when the caller has them; ``out``: where to write."""
        rows = self._fleet_row + agents if rows is None else rows
        s = self._flat.take((k % self.size) * self._slot_rows + rows, axis=0, out=out, mode="clip")  # indices valid
        early = k < self.start  # k < 0 until a fleet restarts
        if early.any():
            np.copyto(s, self._flat_initial.take(rows, axis=0), where=early[..., None])
        return s

    def restart(self, fleets: np.ndarray, k: int) -> None:
        """``fleets`` read their initial fill for every sample before ``k``, as a fresh history."""
        self.start[fleets] = k

    def read(self, times: np.ndarray, agents: np.ndarray) -> np.ndarray:
        """States of ``agents`` (R,) at ``times`` (B, R) [s] -> (B, R, 12), in a buffer valid until the next read."""
        p = times / self.period
        snapped = np.rint(p)
        p = np.where(np.abs(p - snapped) < 1e-7, snapped, p)
        k0 = np.floor(p).astype(np.intp)
        if k0.max(initial=-1) > self.latest:
            raise RuntimeError("history read ahead of the newest published sample")
        rows = self._fleet_row + agents
        b0, b1 = self._buffers(agents.size)
        s0 = self._samples(k0, agents, rows, b0)
        frac = p - k0
        lerp = frac.any(axis=-1)  # per fleet: its solo read interpolates all rows or none
        if not lerp.any():
            return s0
        s1 = self._samples(np.minimum(k0 + 1, self.latest), agents, rows, b1)
        np.subtract(s1, s0, out=s1)  # s0 + frac (s1 - s0), the solo read's operations in place
        np.multiply(frac[..., None], s1, out=s1)
        np.add(s0, s1, out=s1)
        if not lerp.all():
            np.copyto(s1, s0, where=~lerp[:, None, None])
        return s1


class BatchNetwork:
    """B fleets' :class:`~mjquad.network.layer.Network` on one graph (module docstring).

    Args:
        receivers, senders, n_agents, period, initial_history, semantics, message_period,
            duration: shared by every fleet, as for :class:`Network`.
        delays: B delay models; ``losses``: B loss models or None; ``rngs``: B generators (each
            fleet's run RNG, ``np.random.default_rng(seed)``).
        initial_state: ``(B, N, 12)``.
    """

    def __init__(self, receivers, senders, n_agents: int, delays: Sequence[DelayModel], period: float,
                 initial_state: np.ndarray, initial_history: str, rngs: Sequence[np.random.Generator],
                 losses: Sequence[LossModel | None], semantics: str = "signal", message_period: float | None = None,
                 duration: float | None = None):
        if initial_history not in INITIAL_HISTORIES:
            raise ConfigError(f"network.initial_history = {initial_history!r}: expected one of {', '.join(INITIAL_HISTORIES)}")
        if semantics not in SEMANTICS:
            raise ConfigError(f"network.semantics = {semantics!r}: expected one of {', '.join(SEMANTICS)}")
        if semantics == "signal" and any(x is not None for x in losses):
            raise ConfigError("network.loss needs network.semantics = 'packet': a continuous signal has no packets to lose")
        self.period = require_positive("network.period", period, "s")
        self.receivers = np.asarray(receivers, dtype=np.intp)
        self.senders = np.asarray(senders, dtype=np.intp)
        self.n_agents, self.n_channels = int(n_agents), self.receivers.size
        self.n_fleets = len(delays)
        self.semantics = semantics
        self.delay_models = list(delays)
        self.own_delay = np.array([float(d.nominal) for d in delays])  # (B,)
        self.max_delay = np.array([float(d.max_delay) for d in delays])  # (B,)
        streams = [r.spawn(2) for r in rngs]  # as Network: delay_rng, loss_rng = rng.spawn(2)
        self._delays = batch_delays(delays, self.n_channels, [s[0] for s in streams])
        self._lost = batch_losses(losses, self.n_channels, [s[1] for s in streams]) if semantics == "packet" else None
        init = np.asarray(initial_state, dtype=float)
        if init.shape != (self.n_fleets, self.n_agents, 12):
            raise ConfigError(f"initial_state has shape {init.shape}; expected ({self.n_fleets}, {self.n_agents}, 12)")
        seed = init if initial_history == "hold" else np.zeros_like(init)
        self.duration = math.inf if duration is None else require_positive("duration", duration, "s")
        own = float(self.own_delay.max())
        horizon = own if semantics == "packet" else max(float(self.max_delay.max()), own)
        self.history = BatchHistory(seed, self.period, min(horizon, self.duration))
        self._readers = np.concatenate([np.arange(self.n_agents), self.senders])
        self._own_rows = self._readers[: self.n_agents]
        self._times = np.empty((self.n_fleets, self._readers.size))  # read times, refilled every tick
        # every fleet a constant delay of whole periods (each its own): one indexed read, as Network's
        lags = [_whole_periods(d, self.period) for d in delays] if semantics == "signal" else [None]
        self._lag = None if None in lags else np.array(lags, dtype=np.int64)[:, None]
        shape = (self.n_fleets, self.n_channels)
        self.counters = {k: np.zeros(shape, dtype=np.int64) for k in ("sent", "delivered", "dropped", "reordered")}
        self.age = np.zeros(shape)
        self._last_read = np.full(shape, -np.inf)
        self._t0 = np.zeros((self.n_fleets, 1))  # each fleet's start [s] (restart moves it)
        if semantics == "packet":
            self._init_packets(seed, message_period, min(float(self.max_delay.max()), self.duration))

    # -- packets ---------------------------------------------------------------------------------
    def _init_packets(self, seed: np.ndarray, message_period: float | None, max_delay: float) -> None:
        mp = self.period if message_period is None else require_positive("network.message_rate (period)", message_period, "s")
        ratio = mp / self.period
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(
                f"network.message_rate = {1 / mp:g} Hz: must divide the control rate {1 / self.period:g} Hz by a whole number")
        self.message_every, self.message_period = int(round(ratio)), mp
        slots = int(math.ceil(max_delay / mp - 1e-9)) + 2
        b, e = self.n_fleets, self.n_channels
        self._content = np.repeat(seed[None], slots, axis=0)  # (S, B, N, 12) states as sent
        self._stamp = np.full(slots, -1, dtype=np.int64)
        self._arrival = np.full((slots, b, e), np.inf)
        self._pending = np.zeros((slots, b, e), dtype=bool)
        self._newest = np.full((b, e), -1, dtype=np.int64)
        self._held = seed[:, self.senders].copy()  # (B, E, 12)
        self._bcol = np.arange(b)[:, None]

    def _send(self, t: float, k: int, states: np.ndarray) -> None:
        m = k // self.message_every
        slot = m % self._stamp.size
        self._content[slot] = states
        self._stamp[slot] = m
        lost = self._lost()
        self._arrival[slot] = np.where(lost, np.inf, t + self._delays(t))
        self._pending[slot] = ~lost
        self.counters["sent"] += 1
        self.counters["dropped"] += lost

    def _receive(self, t: float) -> np.ndarray:
        arrived = self._pending & (self._arrival <= t + 1e-9)
        self._pending &= ~arrived
        stamp = self._stamp[:, None, None]
        best = np.where(arrived, stamp, -1).max(axis=0)
        self.counters["delivered"] += arrived.sum(axis=0)
        self.counters["reordered"] += (arrived & (stamp < self._newest)).sum(axis=0)
        fb, fe = np.nonzero(best > self._newest)
        if fb.size:
            slot = best[fb, fe] % self._stamp.size
            self._held[fb, fe] = self._content[slot, fb, self.senders[fe]]
            self._newest[fb, fe] = best[fb, fe]
        self.age = t - np.where(self._newest >= 0, self._newest * self.message_period, self._t0)
        return self._held  # the caller concatenates it (a copy)

    # -- public ----------------------------------------------------------------------------------
    def restart(self, fleets: np.ndarray, t: float) -> None:
        """``fleets`` start over at time ``t`` [s], as fresh networks would at 0: what they
        published before reads as the initial history, no packet is in flight or held, counters are
        zero, the packets' ages count from ``t``. Their delay and loss models go on from their present draws."""
        k = int(round(t / self.period))
        self.history.restart(fleets, k)
        for c in self.counters.values():
            c[fleets] = 0
        self._last_read[fleets] = -np.inf  # (the ages are the next delivery's: self.age may be a delay model's table)
        self._t0[fleets] = t
        if self.semantics == "packet":
            self._pending[:, fleets] = False
            self._newest[fleets] = -1
            self._held[fleets] = self.history.initial[fleets][:, self.senders]

    def publish(self, t: float, states: np.ndarray) -> None:
        """Every fleet's agents broadcast ``states`` (B, N, 12) at time ``t``."""
        k = int(round(t / self.period))
        self.history.write(k, states)
        if self.semantics == "packet":
            if k % self.message_every == 0:
                self._send(t, k, states)
        else:
            self.counters["sent"] += 1

    def _own_times(self, t: float) -> np.ndarray:
        return np.repeat((t - self.own_delay)[:, None], self.n_agents, axis=1)

    def _read_times(self, t: float, read: np.ndarray) -> np.ndarray:
        """(B, N + E): each fleet's own rows at ``t - tau``, then its channels at ``read``."""
        times = self._times
        times[:, : self.n_agents] = (t - self.own_delay)[:, None]
        times[:, self.n_agents :] = read
        return times

    def deliver(self, t: float) -> Delivery:
        """Per fleet: own states at ``t - tau`` and each channel's sender as received: ``stacked`` (B, N + E, 12),
        which may be a buffer of the network's: valid until the next ``deliver``."""
        if self.semantics == "packet":
            own = self.history.read(self._own_times(t), self._own_rows)
            return Delivery(np.concatenate([own, self._receive(t)], axis=-2), self.n_agents, self.age)
        d = self._delays(t)
        self.counters["delivered"] += 1
        self.age = d
        if self._lag is not None:
            return Delivery(self._lagged(int(round(t / self.period))), self.n_agents, d)
        read = t - d
        self.counters["reordered"] += read < self._last_read
        self._last_read = read
        return Delivery(self.history.read(self._read_times(t, read), self._readers), self.n_agents, d)

    def _lagged(self, k: int) -> np.ndarray:
        """Sample ``k - lag`` of every reader, per fleet (Network's whole-period read) -> (B, N + E, 12)."""
        return self.history._samples(k - self._lag, self._readers)

    def channel_report(self, b: int) -> dict:
        """Fleet b's per-channel arrays, as :meth:`Network.channel_report`."""
        return {"receivers": self.receivers, "senders": self.senders,
                **{k: v[b].copy() for k, v in self.counters.items()}, "age": self.age[b].copy()}
