"""A delay-compensating baseline: the thesis law on states *predicted* over their message age.

Each delivered state (the own rows at ``t - tau`` and every channel's at ``t - tau_ij``) is mapped
to chain coordinates and propagated over its age through the chain's *local* closed loop
``s' = A_cl s`` (the integrator chain with the local feedback ``u' = l s``; the network term is not
known to the receiver and is left out), ``s_hat = expm(A_cl age) s``. The consensus law of
:mod:`mjquad.control.thesis` then runs on the predicted states::

    u'_i = l s_i(t) - k sum_j a_ij (s_hat_i - s_hat_j)

The transition matrices are cached while the ages repeat (a constant delay: computed once) and
otherwise computed for all rows at once (``scipy.linalg.expm`` on a stack). Registered as
``"predictor"``. Pure numpy/scipy; never imports mujoco.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from mjquad.control.protocol import ControllerContext, Wrench
from mjquad.control.thesis import Command, ConsensusController, ThesisController, chain_coordinates
from mjquad.network.layer import Delivery


def closed_loop_matrix(l) -> np.ndarray:
    """Companion matrix of an integrator chain under local feedback ``u' = l s``: ``(n, n)``."""
    n = len(l)
    a = np.eye(n, k=1)
    a[-1] = l
    return a


class PredictorLaw(ConsensusController):
    """:class:`ConsensusController` whose network term uses age-propagated delayed states."""

    def __init__(self, config, receivers, senders, weights, n_agents: int):
        super().__init__(config, receivers, senders, weights, n_agents)
        self._a2 = closed_loop_matrix(config.gains.l2)
        self._a4 = closed_loop_matrix(config.gains.l4)
        self._ages: np.ndarray | None = None
        self._phi2 = self._phi4 = None

    def transitions(self, ages: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(R, 2, 2)`` and ``(R, 4, 4)`` transition matrices for ``(R,)`` ages [s] (cached)."""
        if self._ages is None or not np.array_equal(ages, self._ages):
            self._phi2 = expm(ages[:, None, None] * self._a2)
            self._phi4 = expm(ages[:, None, None] * self._a4)
            self._ages = ages.copy()
        return self._phi2, self._phi4

    def predict(self, c: np.ndarray, ages: np.ndarray) -> np.ndarray:
        """``(..., R, 10)`` chain coordinates ``[z zd, x xd v vd, y yd w wd]`` propagated by ``(R,)`` ages."""
        phi2, phi4 = self.transitions(ages)
        out = np.empty_like(c)
        out[..., 0:2] = np.einsum("rij,...rj->...ri", phi2, c[..., 0:2])
        out[..., 2:6] = np.einsum("rij,...rj->...ri", phi4, c[..., 2:6])
        out[..., 6:10] = np.einsum("rij,...rj->...ri", phi4, c[..., 6:10])
        return out

    def predicted(self, state: np.ndarray, delivered: np.ndarray, ages: np.ndarray,
                  feedforward: np.ndarray | None = None, terms=None) -> Command:
        """Thesis inputs from ``(..., N, 12)`` current states, the delivered rows ``(..., N + E, 12)``
        and their ages ``(N + E,)`` [s]; ``terms``: the options' terms (:class:`mjquad.control.options.LawTerms`)
        on the predicted graph sum, or None."""
        s = chain_coordinates(state, self.config.g)
        c = self._delayed_chains(delivered, state if self.config.derivative_source == "current" else None)
        net = self._network_sum(self.predict(c, ages))
        if terms is None:
            return self.decouple(state, s, net, None, feedforward)
        cmd = self.decouple(state, s, net, None, feedforward, terms(s, s, net))
        terms.applied(cmd.virtual)
        return cmd


class PredictorController(ThesisController):
    """The predictor as a :class:`~mjquad.control.protocol.Controller` (thrust ``m u1`` and the
    torque map exactly as the thesis controller)."""

    setpoints = None  # no setpoint form yet: its prediction is written for the torque-level chains

    def __init__(self, ctx: ControllerContext):
        super().__init__(ctx)
        base = self.law
        self.law = PredictorLaw(base.config, base.receivers, base.senders, base.weights[:, 0], base.n_agents)
        self._own = np.full(base.n_agents, float(ctx.own_delay))

    def __call__(self, t: float, state: np.ndarray, delivery: Delivery, body_rates: np.ndarray) -> Wrench:
        ages = np.concatenate([self._own, np.asarray(delivery.delays, dtype=float)])
        cmd = self.law.predicted(state, delivery.stacked, ages, self.feedforward(t), self.terms)
        return self.wrench(cmd, state, body_rates)
