"""The consensus-error bound of Theorem 2, (4.27), evaluated on a recorded run.

(4.27): ``||e(t)|| <= sqrt(gamma^-1 lambda_max(L~^T L~) ||Delta||^2 / lambda_min(S))`` with
``L~ = L0 kron (-B k)`` and ``S = s I``. ``Delta`` stacks ``Delta_ij = x_j(t - tau) -
x_j(t - tau_ij(t))`` over the channels: what the delay's time-varying part hides. Since row i of
``L0`` holds ``-a_ij`` in block i only, ``L0 L0^T`` is diagonal and ``lambda_max(L0^T L0) =
max_i sum_j a_ij^2``; with ``B = e_n``, ``lambda_max((Bk)^T Bk) = ||k||^2``.

``Delta`` is rebuilt from the recording by linear interpolation (the recorder's rate must resolve
the delay's variation: at 100 Hz and d = 10 ms the interpolation error is O(dt^2 x'')). Pure numpy.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.control.thesis import chain_coordinates
from mjquad.control.gains import Gains
from mjquad.core.result import Result
from mjquad.network.topology import Topology

CHAINS = {"z": ([0, 1], "k2"), "x": ([2, 3, 4, 5], "k4"), "y": ([6, 7, 8, 9], "k4")}


@dataclasses.dataclass(frozen=True)
class BoundTrace:
    """Per chain: the observed ``||e(t)||`` and the bound (4.27) at each recording instant."""

    times: np.ndarray
    observed: dict
    bound: dict

    def summary(self, after: float = 0.0) -> dict:
        """Sup of observed and bound over ``t >= after``, and the fraction of instants where the
        observed error is within the bound (the bound is a sufficient condition for V' <= 0, not
        a pointwise guarantee while the error is still large)."""
        m = self.times >= after
        out = {}
        for c in self.observed:
            o, b = self.observed[c][m], self.bound[c][m]
            ratio = o / np.where(b > 0, b, np.nan)
            out[c] = {"observed_max": float(o.max()), "bound_max": float(b.max()),
                      "within_fraction": float(np.mean(o <= b + 1e-12)),
                      "median_observed_over_bound": float(np.nanmedian(ratio)) if np.isfinite(ratio).any() else None}
        return out


def _interp_agents(times: np.ndarray, values: np.ndarray, query: np.ndarray, agents: np.ndarray) -> np.ndarray:
    """values (T, N, F) of ``agents[e]`` at ``query[t, e]`` -> (T, E, F), linear in time."""
    out = np.empty(query.shape + values.shape[-1:])
    for e, j in enumerate(agents):  # E channels: a loop over channels, post-processing only
        for f in range(values.shape[-1]):
            out[:, e, f] = np.interp(query[:, e], times, values[:, j, f])
    return out


def theorem2_bound(result: Result, topology: Topology, gains: Gains, gamma: float, s: float, g: float = 9.8) -> BoundTrace:
    """Observed follower error norm and the (4.27) bound over a run with recorded channel delays."""
    tau = float(result.meta.get("delay", gains.provenance.get("tau", 0.0)))
    delays = np.asarray(result.extra["delays"])  # (T, E)
    chains = chain_coordinates(result.states, g)  # (T, N, 10)
    t = result.times
    deg2 = float(np.bincount(topology.receivers, topology.weights**2, minlength=topology.n_agents)[1:].max())
    senders = topology.senders
    nominal = _interp_agents(t, chains, np.clip(np.broadcast_to(t[:, None] - tau, delays.shape), t[0], None), senders)
    actual = _interp_agents(t, chains, np.clip(t[:, None] - delays, t[0], None), senders)
    delta = nominal - actual  # (T, E, 10)
    err = chains[:, 1:, :] - chains[:, :1, :]  # followers minus leader (T, N-1, 10)
    observed, bound = {}, {}
    for name, (cols, kname) in CHAINS.items():
        k2 = float(np.sum(np.square(getattr(gains, kname))))
        d2 = np.sum(delta[:, :, cols] ** 2, axis=(1, 2))
        observed[name] = np.sqrt(np.sum(err[:, :, cols] ** 2, axis=(1, 2)))
        bound[name] = np.sqrt(deg2 * k2 * d2 / (gamma * s))
    return BoundTrace(t, observed, bound)
