"""Loss models: which messages a channel loses (packet semantics). Pure numpy.

:data:`LOSS_MODELS` names every model a scenario can pick (``[network.loss] model = "..."``); an
entry is a frozen dataclass subclassing :class:`LossModel` whose init fields are its parameters
(the other keys of ``[network.loss]``), registered like a delay model (see
:mod:`mjquad.network.delays`). ``none`` (:class:`NoLoss`) builds no loss model at all.
"""

from __future__ import annotations

import abc
import dataclasses

import numpy as np

from mjquad.core.errors import ConfigError, require_probability
from mjquad.core.registry import Registry
from mjquad.network.delays import param

__all__ = ["LOSS_MODELS", "LossModel", "NoLoss", "BernoulliLoss", "GilbertElliottLoss", "param"]


class LossModel(abc.ABC):
    """Which messages are lost. Subclasses are frozen dataclasses (configuration)."""

    @abc.abstractmethod
    def sampler(self, n_channels: int, rng: np.random.Generator):
        """A callable ``f() -> (n_channels,) bool``, True where this round's message is lost."""


@dataclasses.dataclass(frozen=True)
class NoLoss(LossModel):
    """Every message arrives (the network then runs without a loss model)."""

    def sampler(self, n_channels, rng):
        none = np.zeros(n_channels, dtype=bool)
        return lambda: none


@dataclasses.dataclass(frozen=True)
class BernoulliLoss(LossModel):
    """Each message on each channel is lost independently with probability ``p``."""

    p: float

    def __post_init__(self):
        require_probability("network.loss.p", self.p)

    def sampler(self, n_channels, rng):
        return lambda: rng.random(n_channels) < self.p


@dataclasses.dataclass(frozen=True)
class GilbertElliottLoss(LossModel):
    """Bursty loss: a two-state Markov chain per channel, stepped once per message.

    ``p_gb``: probability good -> bad, ``p_bg``: bad -> good; messages are lost with probability
    ``loss_good`` in the good state and ``loss_bad`` in the bad one. Mean burst length ``1 / p_bg``
    messages; stationary loss rate ``(p_gb loss_bad + p_bg loss_good) / (p_gb + p_bg)``.
    """

    p_gb: float
    p_bg: float
    loss_good: float = 0.0
    loss_bad: float = 1.0

    def __post_init__(self):
        for key in ("p_gb", "p_bg", "loss_good", "loss_bad"):
            require_probability(f"network.loss.{key}", getattr(self, key))
        if self.p_gb + self.p_bg == 0:
            raise ConfigError("network.loss: p_gb and p_bg are both 0; the chain would never move")

    @property
    def stationary_loss(self) -> float:
        return (self.p_gb * self.loss_bad + self.p_bg * self.loss_good) / (self.p_gb + self.p_bg)

    def sampler(self, n_channels, rng):
        pi_bad = self.p_gb / (self.p_gb + self.p_bg)
        bad = rng.random(n_channels) < pi_bad  # start in the stationary distribution

        def lost() -> np.ndarray:
            nonlocal bad
            u = rng.random(n_channels)
            bad = np.where(bad, u >= self.p_bg, u < self.p_gb)
            return rng.random(n_channels) < np.where(bad, self.loss_bad, self.loss_good)

        return lost


LOSS_MODELS: Registry[type[LossModel]] = Registry("network.loss.model", "loss model")
LOSS_MODELS.register("none", NoLoss)
LOSS_MODELS.register("bernoulli", BernoulliLoss)
LOSS_MODELS.register("gilbert", GilbertElliottLoss)
