"""The delayed-message layer between vehicles (4.2), (4.7).

Every agent publishes its state each control tick. Each directed channel ``j -> i`` has a delay
``tau_ij(t)`` given by a delay model; a receiver sees neighbour ``j`` at ``t - tau_ij(t)`` and
itself at ``t - tau`` (the nominal delay) for the network term. Between publish instants values are
interpolated linearly (Simulink's transport delay does the same). Before ``t = 0`` the history holds
the initial state (``initial_history="hold"``: the agents hovered there before the run) or zeros
(``"zero"``, Simulink's default output before ``t = tau``). The ring buffer is sized from the
largest delay the model can produce. This module never imports mujoco.
"""

from __future__ import annotations

import abc
import dataclasses
import math

import numpy as np

from mjquad.errors import ConfigError, require_nonnegative, require_positive

INITIAL_HISTORIES = ("hold", "zero")


class DelayModel(abc.ABC):
    """A per-channel delay ``tau_ij(t)`` [s]. Subclasses are frozen dataclasses (configuration).

    ``nominal`` is the delay the receiver applies to its own state (``tau`` of (4.7));
    ``max_delay`` bounds every ``tau_ij(t)`` and sizes the history buffer.
    """

    @property
    @abc.abstractmethod
    def nominal(self) -> float: ...

    @property
    @abc.abstractmethod
    def max_delay(self) -> float: ...

    @abc.abstractmethod
    def sampler(self, n_channels: int, rng: np.random.Generator):
        """A callable ``f(t) -> (n_channels,)`` delays [s]; draws its randomness from ``rng`` now."""


@dataclasses.dataclass(frozen=True)
class ConstantDelay(DelayModel):
    """The same constant delay ``tau`` [s] on every channel (Theorem 1's setting)."""

    tau: float

    def __post_init__(self):
        require_nonnegative("network.delay.tau", self.tau, "s")

    @property
    def nominal(self) -> float:
        return float(self.tau)

    @property
    def max_delay(self) -> float:
        return float(self.tau)

    def sampler(self, n_channels, rng):
        value = np.full(n_channels, float(self.tau))
        value.setflags(write=False)
        return lambda t: value


@dataclasses.dataclass(frozen=True)
class Delivery:
    """What the receivers see at one instant.

    Attributes:
        stacked: ``(..., N + E, 12)``: the N own states at ``t - tau``, then the E channels' sender
            states as received (one gather serves both).
        n_agents: N.
        delays: ``(E,)`` the channel delays used [s].
    """

    stacked: np.ndarray
    n_agents: int
    delays: np.ndarray

    @property
    def own(self) -> np.ndarray:
        """``(..., N, 12)`` each agent's own state at ``t - tau``."""
        return self.stacked[..., : self.n_agents, :]

    @property
    def neighbours(self) -> np.ndarray:
        """``(..., E, 12)`` each channel's sender state as received by its receiver."""
        return self.stacked[..., self.n_agents :, :]


class History:
    """Ring buffer of states published every ``period`` seconds, read at arbitrary past times.

    Stored as ``(H, N, F)`` with ``F`` the flattened trailing state (batch axes folded in), so a
    read is one gather. ``initial`` fills every sample before ``t = 0``.
    """

    def __init__(self, initial: np.ndarray, period: float, horizon: float):
        self.period = float(period)
        self.size = int(math.ceil(horizon / self.period - 1e-9)) + 2
        self.shape = initial.shape
        flat = _fold(initial)
        self.initial = flat
        self.buffer = np.repeat(flat[None], self.size, axis=0)
        self.latest = -1  # index of the newest published sample

    def write(self, k: int, states: np.ndarray) -> None:
        self.buffer[k % self.size] = _fold(states)
        self.latest = k

    def read(self, times: np.ndarray, agents: np.ndarray) -> np.ndarray:
        """States of ``agents`` (E,) at ``times`` (E,) [s], linearly interpolated -> (..., E, 12)."""
        p = times / self.period
        snapped = np.rint(p)
        p = np.where(np.abs(p - snapped) < 1e-7, snapped, p)  # float noise in t - tau
        k0 = np.floor(p).astype(np.intp)
        if k0.max(initial=-1) > self.latest:
            raise RuntimeError("history read ahead of the newest published sample")
        s0 = self._samples(k0, agents)
        frac = p - k0
        if frac.any():  # between publish instants: interpolate towards the next sample
            s1 = self._samples(np.minimum(k0 + 1, self.latest), agents)
            s0 = s0 + frac[:, None] * (s1 - s0)
        return _unfold(s0, self.shape)

    def _samples(self, k: np.ndarray, agents: np.ndarray) -> np.ndarray:
        """Published samples ``k`` (E,) of ``agents``; the initial fill for k < 0."""
        s = self.buffer[k % self.size, agents]
        if k.min(initial=0) < 0:
            s = np.where((k < 0)[:, None], self.initial[agents], s)
        return s


def _fold(states: np.ndarray) -> np.ndarray:
    """(..., N, 12) -> (N, prod(...) * 12)."""
    if states.ndim == 2:
        return states
    return np.moveaxis(states, -2, 0).reshape(states.shape[-2], -1)


def _unfold(flat: np.ndarray, shape: tuple) -> np.ndarray:
    """(E, prod(...) * 12) -> (..., E, 12)."""
    if len(shape) == 2:
        return flat
    e = flat.shape[0]
    return np.moveaxis(flat.reshape((e,) + shape[:-2] + shape[-1:]), 0, -2)


class Network:
    """Channels ``senders[e] -> receivers[e]`` with a delay model, fed every control tick.

    Args:
        receivers, senders: ``(E,)`` agent indices of each directed channel.
        n_agents: N.
        delay: a :class:`DelayModel`.
        period: publish period [s] (the control period).
        initial_state: ``(..., N, 12)`` states at ``t = 0``.
        initial_history: ``"hold"`` or ``"zero"`` (see module docstring).
        rng: the run's generator (random delay models draw from it).
    """

    def __init__(
        self,
        receivers,
        senders,
        n_agents: int,
        delay: DelayModel,
        period: float,
        initial_state: np.ndarray,
        initial_history: str = "hold",
        rng: np.random.Generator | None = None,
    ):
        if initial_history not in INITIAL_HISTORIES:
            raise ConfigError(
                f"network.initial_history = {initial_history!r}: expected one of {', '.join(INITIAL_HISTORIES)}"
            )
        self.period = require_positive("network.period", period, "s")
        self.receivers = np.asarray(receivers, dtype=np.intp)
        self.senders = np.asarray(senders, dtype=np.intp)
        self.n_agents = int(n_agents)
        self.delay = delay
        self.own_delay = float(delay.nominal)
        self._delays = delay.sampler(self.receivers.size, rng if rng is not None else np.random.default_rng(0))
        init = np.asarray(initial_state, dtype=float)
        if init.shape[-2:] != (self.n_agents, 12):
            raise ConfigError(f"initial_state has shape {init.shape}; expected (..., {self.n_agents}, 12)")
        seed = init if initial_history == "hold" else np.zeros_like(init)
        self.history = History(seed, self.period, max(delay.max_delay, self.own_delay))
        self._readers = np.concatenate([np.arange(self.n_agents), self.senders])  # own rows, then channels
        self._times = np.empty(self._readers.size)
        self.sent = np.zeros(self.receivers.size, dtype=np.int64)

    def publish(self, t: float, states: np.ndarray) -> None:
        """Every agent broadcasts ``states`` (..., N, 12) at time ``t`` (a multiple of the period)."""
        k = int(round(t / self.period))
        self.history.write(k, np.asarray(states, dtype=float))
        self.sent += 1

    def deliver(self, t: float) -> Delivery:
        """Own states at ``t - tau`` and each channel's sender at ``t - tau_ij(t)``."""
        d = self._delays(t)
        self._times[: self.n_agents] = t - self.own_delay
        self._times[self.n_agents :] = t - d
        return Delivery(self.history.read(self._times, self._readers), self.n_agents, d)
