"""A user's plug-in (``--plugin tests/data/plugin_two_level.py``): a delay model registered by name,
low in even periods and high in odd ones, on every channel."""

import dataclasses
import numpy as np
from mjquad.network.delays import DELAY_MODELS, DelayModel, param

@dataclasses.dataclass(frozen=True)
class TwoLevel(DelayModel):
    """``low`` in even periods, ``high`` in odd ones, on every channel [s]."""
    low: float = param(0.3, "delay in the even periods", "s")
    high: float = param(0.6, "delay in the odd periods", "s")
    period: float = param(1.0, "switching period", "s")
    @property
    def nominal(self): return float(self.low)
    @property
    def max_delay(self): return float(max(self.low, self.high))
    def sampler(self, n_channels, rng):
        return lambda t: np.full(n_channels, self.high if int(np.floor(t / self.period)) % 2 else self.low)

if "plug-two-level" not in DELAY_MODELS:
    DELAY_MODELS.register("plug-two-level", TwoLevel)
