"""Delay models: the delay ``tau_ij(t)`` [s] of each directed channel (4.7). Pure numpy.

:data:`DELAY_MODELS` names every model a scenario can pick (``[network.delay] model = "..."``).
An entry is a frozen dataclass subclassing :class:`DelayModel`; its init fields are the model's
parameters, i.e. the other keys of ``[network.delay]`` (validated in ``__post_init__`` with
one-line :class:`ConfigError` naming ``network.delay.<key>``). A user adds one before the run::

    @DELAY_MODELS.register("two-level")
    @dataclasses.dataclass(frozen=True)
    class TwoLevel(DelayModel):
        low: float = param(0.1, "delay in the first half of each period", "s")
        high: float = param(0.3, "delay in the second half", "s")
        ...
"""

from __future__ import annotations

import abc
import dataclasses
import math

import numpy as np

from mjquad.core.errors import ConfigError, read_user_text, require_nonnegative, require_positive
from mjquad.core.registry import Registry


def param(default=dataclasses.MISSING, doc: str = "", unit: str = "", **meta):
    """A model parameter: a dataclass field whose ``doc`` and ``unit`` the scenario file's comments
    and ``mjquad scenario show`` print (``meta``: ``file=True`` marks a path to a file)."""
    return dataclasses.field(default=default, metadata={"doc": doc, "unit": unit, **meta})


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


class _BoundedDelay(DelayModel):
    """``tau + delta_ij(t)`` with ``|delta_ij| <= bound`` (4.7): ``tau`` is the nominal delay."""

    tau: float
    bound: float

    @property
    def nominal(self) -> float:
        return float(self.tau)

    @property
    def max_delay(self) -> float:
        return float(self.tau + self.bound)


@dataclasses.dataclass(frozen=True)
class SinusoidalDelay(_BoundedDelay):
    """``tau + d sin(2 pi f_ij t)`` per channel (section 6.2.1) [s].

    ``frequencies`` [Hz], one per channel in channel order, or None: drawn uniformly from
    ``frequency_range`` with the run's RNG (the thesis gives each channel its own frequency but
    does not list them).
    """

    tau: float
    bound: float
    frequencies: tuple | None = None
    frequency_range: tuple = (0.1, 1.0)

    def __post_init__(self):
        _check_bounded(self.tau, self.bound)
        lo, hi = (require_positive(f"network.delay.frequency_range[{k}]", v, "Hz") for k, v in enumerate(self.frequency_range))
        if hi < lo:
            raise ConfigError(f"network.delay.frequency_range = {list(self.frequency_range)}: expected [low, high] with low <= high")
        if self.frequencies is not None:
            for k, f in enumerate(self.frequencies):
                require_positive(f"network.delay.frequencies[{k}]", f, "Hz")

    def channel_frequencies(self, n_channels: int, rng: np.random.Generator) -> np.ndarray:
        if self.frequencies is None:
            return rng.uniform(*self.frequency_range, size=n_channels)
        if len(self.frequencies) != n_channels:
            raise ConfigError(
                f"network.delay.frequencies has {len(self.frequencies)} values; the topology has {n_channels} channels"
            )
        return np.asarray(self.frequencies, dtype=float)

    def sampler(self, n_channels, rng):
        w = 2.0 * np.pi * self.channel_frequencies(n_channels, rng)
        tau, d = float(self.tau), float(self.bound)
        return lambda t: tau + d * np.sin(w * t)


@dataclasses.dataclass(frozen=True)
class RandomDelay(_BoundedDelay):
    """Bounded random delay ``tau + delta``, ``|delta| <= d``, redrawn uniformly ``rate`` times a
    second on each channel and held in between (Fig. 6.7) [s]."""

    tau: float
    bound: float
    rate: float = 10.0

    def __post_init__(self):
        _check_bounded(self.tau, self.bound)
        require_positive("network.delay.rate", self.rate, "Hz")

    def sampler(self, n_channels, rng):
        draws: list[np.ndarray] = []  # hold segment m -> its delays, drawn in segment order

        def delays(t: float) -> np.ndarray:
            m = math.floor(t * self.rate + 1e-9)  # exact, as np.floor (a tick's Python call: no numpy scalar)
            while len(draws) <= m:
                draws.append(self.tau + rng.uniform(-self.bound, self.bound, size=n_channels))
            return draws[m]

        def block(times: np.ndarray, out: np.ndarray) -> None:
            """``out[j] = delays(times[j])`` for increasing ``times``: the same draws, in the same
            order (a chunk of compiled ticks fills its delays in one call)."""
            ms = np.floor(times * self.rate + 1e-9).astype(np.int64)  # elementwise as in delays(): exact
            delays(float(times[-1]))  # draws up to the last segment, in segment order
            if ms[0] == ms[-1]:  # the usual chunk: one hold segment
                out[:] = draws[ms[0]]
                return
            for m in range(ms[0], ms[-1] + 1):
                out[ms == m] = draws[m]

        delays.block = block
        return delays


@dataclasses.dataclass(frozen=True)
class TraceDelay(DelayModel):
    """Delays sampled from a measured trace: rows ``time [s], delay [s]`` (linear interpolation).

    Each channel reads the trace from its own start offset, drawn uniformly in ``[0, spread]`` s,
    so channels are asynchronous. ``tau`` (the own-state delay) defaults to the trace's mean.
    """

    times: tuple
    values: tuple
    spread: float = 0.0
    tau: float | None = None
    source: str = "trace"

    def __post_init__(self):
        t, v = np.asarray(self.times, float), np.asarray(self.values, float)
        if t.size < 2 or t.shape != v.shape:
            raise ConfigError(f"network.delay.trace {self.source!r}: expected at least 2 rows of time, delay")
        if np.any(np.diff(t) <= 0):
            raise ConfigError(f"network.delay.trace {self.source!r}: times must increase strictly")
        if np.any(v < 0) or not np.all(np.isfinite(v)):
            raise ConfigError(f"network.delay.trace {self.source!r}: delays must be finite and >= 0 s")
        require_nonnegative("network.delay.spread", self.spread, "s")
        if self.tau is not None:
            require_nonnegative("network.delay.tau", self.tau, "s")

    @property
    def nominal(self) -> float:
        return float(np.mean(self.values) if self.tau is None else self.tau)

    @property
    def max_delay(self) -> float:
        return float(max(np.max(self.values), self.nominal))

    def check_covers(self, duration: float) -> None:
        """Raise if the trace is too short for a run of ``duration`` seconds."""
        span = self.times[-1] - self.times[0]
        if span < duration + self.spread:
            raise ConfigError(
                f"network.delay.trace {self.source!r}: covers {span:g} s; the run needs "
                f"{duration + self.spread:g} s (duration {duration:g} s + spread {self.spread:g} s)"
            )

    def sampler(self, n_channels, rng):
        t, v = np.asarray(self.times, float), np.asarray(self.values, float)
        offsets = t[0] + rng.uniform(0.0, self.spread, size=n_channels) if self.spread > 0 else np.full(n_channels, t[0])
        return lambda now: np.interp(now + offsets, t, v)

    @classmethod
    def from_csv(cls, path: str, spread: float = 0.0, tau: float | None = None) -> "TraceDelay":
        """Read ``time, delay`` rows (a header line and ``#`` comments are allowed)."""
        text = read_user_text(path, "network.delay.trace")
        rows = []
        for lineno, line in enumerate(text.splitlines(), 1):
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            parts = [p.strip() for p in line.replace(";", ",").split(",")]
            try:
                values = [float(p) for p in parts]
            except ValueError:
                if not rows and lineno == 1 or not rows and all(not _is_number(p) for p in parts):
                    continue  # a header
                raise ConfigError(f"network.delay.trace {path!r} line {lineno}: {line!r} is not 'time, delay'") from None
            if len(values) != 2:
                raise ConfigError(f"network.delay.trace {path!r} line {lineno}: expected 2 columns (time, delay)")
            rows.append(values)
        if len(rows) < 2:
            raise ConfigError(f"network.delay.trace {path!r}: expected at least 2 rows of time, delay")
        arr = np.array(rows)
        return cls(tuple(arr[:, 0]), tuple(arr[:, 1]), spread, tau, source=str(path))


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def _check_bounded(tau: float, bound: float) -> None:
    require_nonnegative("network.delay.tau", tau, "s")
    require_nonnegative("network.delay.bound", bound, "s")
    if bound > tau:
        raise ConfigError(
            f"network.delay.bound = {bound:g} s exceeds network.delay.tau = {tau:g} s: the delay would go negative"
        )


@dataclasses.dataclass(frozen=True)
class TraceFileDelay(DelayModel):
    """:class:`TraceDelay` read from the CSV file ``trace`` (the scenario's ``trace`` model):
    ``spread`` [s] start offsets, ``tau`` [s] the own-state delay (None: the trace's mean)."""

    trace: str = param(doc="CSV file of time [s], delay [s] rows", file=True)
    spread: float = 0.0
    tau: float | None = None
    _data: TraceDelay = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if not self.trace:
            raise ConfigError("network.delay.trace: missing; the trace model needs a CSV file of time, delay")
        object.__setattr__(self, "_data", TraceDelay.from_csv(self.trace, self.spread, self.tau))

    @property
    def nominal(self) -> float:
        return self._data.nominal

    @property
    def max_delay(self) -> float:
        return self._data.max_delay

    def check_covers(self, duration: float) -> None:
        self._data.check_covers(duration)

    def sampler(self, n_channels, rng):
        return self._data.sampler(n_channels, rng)


DELAY_MODELS: Registry[type[DelayModel]] = Registry("network.delay.model", "delay model")
DELAY_MODELS.register("constant", ConstantDelay)
DELAY_MODELS.register("sine", SinusoidalDelay)
DELAY_MODELS.register("random", RandomDelay)
DELAY_MODELS.register("trace", TraceFileDelay)
