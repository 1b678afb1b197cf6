"""Design under packet loss (beyond the thesis: its future-work item 5): the loss model and its bound.

The model is mjquad's packet semantics (:mod:`mjquad.network.layer`): every ``1 / message_rate``
seconds each channel sends a message, lost independently with probability p (Bernoulli); the
receiver **holds** the newest message that arrived. After K lost messages in a row the value a
receiver holds is ``a = K / message_rate`` older than the one Theorem 1 assumes, so the network term
sees ``x_j(t - tau - a(t))`` instead of ``x_j(t - tau)``. (The sample-and-hold's own age, under one
message period, is outside Theorem 1 and outside this bound alike, as in :mod:`mjquad.design.margin`.)

The certificate is for every loss pattern whose runs are at most ``delta`` long (the classical
treatment of dropouts as extra delay, Yue, Han and Lam, Automatica 41 (2005) 999-1007), with
the probability that a Bernoulli run of the scenario exceeds it stated beside it: with E channels
and M messages each, ``P(some run > delta) <= E M p^(delta + 1)`` (a union bound), and ``delta``
is the smallest run length for which that is at most ``1 - confidence``. A mean-square bound
over unbounded runs would need the age process independent of the state it delays, which fails
for runs longer than the delay itself; the bounded-run statement holds for each realisation.

Why the LMI stays Theorem 1's plus one block (:func:`mjquad.design.lmi.problem` with ``loss``):
the staleness ``w_ij = x_j(t - tau) - x_j(t - tau - a)`` obeys, for any constant weight M > 0 and
any ``0 <= a(t) <= a_bar``, ``int |w_ij|_M^2 <= a_bar^2 int |x_j'|_M^2`` (Cauchy-Schwarz on
``w = int x'``, each instant counted in windows of length a_bar). Receiver i's perturbation
``Delta_i = sum_j a_ij w_ij`` then has ``int sum_i |Delta_i|_M^2 <= a_bar^2 c int sum_j |e_j'|_M^2``
with ``c = max_j sum_i a_ij d_i`` over follower senders j (``d_i = sum_j a_ij``; the leader's
channels add nothing while the leader is at rest: a moving leader's held messages are a bounded
disturbance, not a loss of stability). Both sides are invariant under the orthonormal change to
L's eigenvectors, so an S-procedure multiplier mu shared by the decomposed LMIs adds
``+ mu a_bar^2 c I`` on the derivative block and a block row ``[theta_i (B Y)^T ..., -mu I]`` for
``Delta`` (with ``M = mu X^-1 X^-T``, linear in the transformed unknowns). The LMI stays affine in
lambda, so the two extreme eigenvalues still suffice. At p = 0 the run bound is 0, a_bar is 0 and
the problem posed is Theorem 1's itself.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjquad.core.errors import ConfigError, require_positive, require_probability
from mjquad.network.topology import Topology

MESSAGE_RATE = 1000.0  # Hz, default: a message every control tick at the presets' 1 kHz
CONFIDENCE = 0.99  # default: a 1 % chance that a run of the scenario's length holds a longer loss run
DURATION = 120.0  # s, the thesis runs' length
MAX_RUN = 10**6  # messages: beyond this the certified age covers any delay worth designing for


def follower_coupling(top: Topology) -> float:
    """``c = max_j sum_i a_ij d_i`` over follower senders j (module docstring); 0 without follower links."""
    recv, send, w = (np.asarray(x) for x in (top.receivers, top.senders, top.weights))
    indeg = np.zeros(top.n_agents)
    np.add.at(indeg, recv, w)
    fol = send != 0  # channels sent by followers (agent 0 is the leader)
    if not fol.any():
        return 0.0
    out = np.zeros(top.n_agents)
    np.add.at(out, send[fol], w[fol] * indeg[recv[fol]])
    return float(out.max())


@dataclasses.dataclass(frozen=True)
class LossBound:
    """The loss-run bound a design certifies, and the age it adds.

    Attributes:
        p: per-message loss probability; message_rate [Hz]; duration [s] of the runs it covers;
        confidence: the probability that no run in ``duration`` is longer than ``run``;
        channels: follower-to-follower channels (E); run: delta, the longest loss run certified;
        coupling: c of the module docstring.
    """

    p: float
    message_rate: float
    duration: float
    confidence: float
    channels: int
    run: int
    coupling: float

    @property
    def age(self) -> float:
        """a_bar [s]: the most a lost run adds to a held message's age."""
        return self.run / self.message_rate

    @property
    def gain(self) -> float:
        """``a_bar^2 c`` [s^2], the LMI's parameter."""
        return self.age * self.age * self.coupling

    def as_dict(self) -> dict:
        return {"p": self.p, "message_rate": self.message_rate, "duration": self.duration,
                "confidence": self.confidence, "channels": self.channels, "run": self.run, "age": self.age,
                "coupling": self.coupling}


def loss_bound(top: Topology, p: float, message_rate: float, duration: float = DURATION,
               confidence: float = CONFIDENCE) -> LossBound:
    """The run length certified at loss ``p`` for ``duration`` [s] of messages at ``message_rate`` [Hz]."""
    p = require_probability("--loss", p)
    if p >= 1.0:
        raise ConfigError(f"--loss = {p!r}: expected a loss probability in [0, 1): at 1 nothing arrives")
    rate = require_positive("--message-rate", message_rate, "Hz")
    duration = require_positive("--duration", duration, "s")
    confidence = float(confidence)
    if not 0.0 < confidence < 1.0:
        raise ConfigError(f"--confidence = {confidence!r}: expected a probability in (0, 1)")
    fol = int(np.count_nonzero(np.asarray(top.senders) != 0))
    messages = max(1, math.ceil(duration * rate))
    run = 0
    if p > 0 and fol:
        # smallest delta with E M p^(delta + 1) <= 1 - confidence
        run = max(0, math.ceil(math.log((1.0 - confidence) / (fol * messages)) / math.log(p)) - 1)
        run = min(run, MAX_RUN)
    return LossBound(p, rate, duration, confidence, fol, run, follower_coupling(top))
