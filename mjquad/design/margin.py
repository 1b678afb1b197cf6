"""Exact delay margin of a gain set (beyond the thesis, which has only the LMI's sufficient bound).

For each eigenvalue lambda of L (4.6) the error dynamics of a subsystem are the single-input loop::

    e' = (A + B l) e + lambda B k e(t - tau)

With ``A + B l`` in companion form its characteristic function is ``d(s) - q(s) exp(-s tau)``,
``d(s) = s^n - l[n-1] s^(n-1) - ... - l[0]`` and ``q(s) = lambda (k[n-1] s^(n-1) + ... + k[0])``.
A root sits on the imaginary axis at ``s = j w`` exactly when ``|d(jw)| = |q(jw)|`` (a crossover of
the loop ``q/d``; real roots of the polynomial ``F(w) = |d(jw)|^2 - |q(jw)|^2``) and
``w tau = arg(q(jw) / d(jw)) mod 2 pi``. The crossing is destabilising when ``w F'(w) > 0``
(Cooke and van den Driessche's criterion, derived for complex coefficients too, so directed graphs
with complex lambda work). If the loop is stable at tau = 0, the smallest such tau is the exact delay
margin. Later crossings are followed to report stability switches (a band of larger delays that is
stable again).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjquad.control.gains import Gains
from mjquad.core.errors import TopologyError
from mjquad.network.topology import Topology

_REAL_TOL = 1e-7  # |imag| / max(1, |w|) under which a root of F counts as real
_SWITCH_EVENTS = 400  # crossing events followed after the margin to look for stability switches
MARGIN_MAX_AGENTS = 1000  # every eigenvalue (dense eigvals of the N-1 square L) and 2 loops each


@dataclasses.dataclass(frozen=True)
class EigenMargin:
    """Delay margin of one loop (one eigenvalue lambda of L).

    Attributes:
        eigenvalue: lambda (complex when L is not symmetric).
        margin: smallest delay [s] putting a root on the imaginary axis; 0.0 when unstable at
            tau = 0; ``inf`` when stable for every delay.
        omega: crossover frequency [rad/s] at the margin (nan if none).
        stable_at_zero: all roots of ``d - q`` in the open left half plane.
        stable_again_at: the smallest delay [s] above the margin at which the loop is stable again
            (a stability switch), or None if none is found among the next crossings.
        crossovers: every crossover frequency [rad/s] of ``|q/d| = 1``.
    """

    eigenvalue: complex
    margin: float
    omega: float
    stable_at_zero: bool
    stable_again_at: float | None
    crossovers: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class SubsystemMargin:
    """The smallest margin over every eigenvalue of L for one subsystem (``"z"`` or ``"xy"``)."""

    subsystem: str
    margin: float
    omega: float
    critical_eigenvalue: complex
    stable_at_zero: bool
    stability_switches: bool
    loops: tuple[EigenMargin, ...]


@dataclasses.dataclass(frozen=True)
class MarginResult:
    """Exact delay margin of a gain set on a fleet [s]: the minimum over z and x, y."""

    topology: str
    gains: str
    z: SubsystemMargin
    xy: SubsystemMargin

    @property
    def margin(self) -> float:
        return min(self.z.margin, self.xy.margin)

    def as_dict(self) -> dict:
        def num(x):
            return None if not math.isfinite(x) else float(x)

        return {
            "margin": num(self.margin),
            "margin_z": num(self.z.margin),
            "margin_xy": num(self.xy.margin),
            "omega_z": num(self.z.omega),
            "omega_xy": num(self.xy.omega),
            "stable_at_zero": self.z.stable_at_zero and self.xy.stable_at_zero,
            "stability_switches": self.z.stability_switches or self.xy.stability_switches,
            "topology": self.topology,
            "gains": self.gains,
        }


def _polys(local_gain, k, lam) -> tuple[np.ndarray, np.ndarray]:
    """(d, q) coefficient arrays in s, highest power first."""
    d = np.concatenate([[1.0], -np.asarray(local_gain, dtype=float)[::-1]]).astype(complex)
    q = lam * np.asarray(k, dtype=float)[::-1].astype(complex)
    return d, q


def _in_jw(p: np.ndarray) -> np.ndarray:
    """Coefficients in w of p(jw) (highest first)."""
    deg = len(p) - 1
    return p * (1j ** np.arange(deg, -1, -1))


def _crossovers(d: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Real w != 0 with |d(jw)| = |q(jw)|, polished by Newton steps on F(w)."""
    dw, qw = _in_jw(d), _in_jw(q)
    f = np.real(np.polysub(np.polymul(dw, np.conj(dw)), np.polymul(qw, np.conj(qw))))
    df = np.polyder(f)
    out = []
    for r in np.roots(f):
        if abs(r.imag) > _REAL_TOL * max(1.0, abs(r)) or abs(r.real) < 1e-12:
            continue
        w = r.real
        for _ in range(3):  # Newton polish: np.roots is only accurate to ~sqrt(eps) on double roots
            slope = np.polyval(df, w)
            if slope == 0:
                break
            w -= np.polyval(f, w) / slope
        out.append(w)
    return np.array(sorted(set(out)))


def _events(d, q, omegas) -> list[tuple[float, int, float]]:
    """(tau, direction, w): the delays at which a root crosses at jw, direction +1 rightwards."""
    dw, qw = _in_jw(d), _in_jw(q)
    fprime = np.polyder(np.real(np.polysub(np.polymul(dw, np.conj(dw)), np.polymul(qw, np.conj(qw)))))
    events = []
    for w in omegas:
        phase = np.angle(np.polyval(q, 1j * w) / np.polyval(d, 1j * w)) * np.sign(w)
        tau0 = (phase % (2 * math.pi)) / abs(w)
        period = 2 * math.pi / abs(w)
        direction = 1 if w * np.polyval(fprime, w) > 0 else -1
        events += [(tau0 + m * period, direction, abs(w)) for m in range(_SWITCH_EVENTS)]
    return sorted(events)


def loop_margin(local_gain, k, lam: complex) -> EigenMargin:
    """Exact delay margin [s] of ``e' = (A + B l) e + lam B k e(t - tau)``."""
    d, q = _polys(local_gain, k, lam)
    roots0 = np.roots(np.polysub(d, q))
    unstable0 = int(np.sum(roots0.real >= 0))
    omegas = _crossovers(d, q)
    events = _events(d, q, omegas)
    cross = tuple(float(abs(w)) for w in omegas)
    if unstable0:
        return EigenMargin(complex(lam), 0.0, math.nan, False, _first_stable(events, unstable0), cross)
    if not events:
        return EigenMargin(complex(lam), math.inf, math.nan, True, None, cross)
    tau_c, _, w_c = events[0]
    return EigenMargin(complex(lam), float(tau_c), float(w_c), True, _first_stable(events, 0), cross)


def _first_stable(events, unstable: int) -> float | None:
    """First delay after the loop has lost stability at which no root is in the right half plane."""
    lost = unstable > 0
    for tau, direction, _ in events:
        unstable += direction
        if unstable > 0:
            lost = True
        elif lost and unstable <= 0:
            return float(tau)
    return None


def subsystem_margin(name: str, local_gain, k, eigenvalues) -> SubsystemMargin:
    """Minimum over all eigenvalues of L of the loop margins of one subsystem."""
    loops = tuple(loop_margin(local_gain, k, lam) for lam in eigenvalues)
    worst = min(loops, key=lambda m: m.margin)
    return SubsystemMargin(
        name,
        worst.margin,
        worst.omega,
        worst.eigenvalue,
        all(m.stable_at_zero for m in loops),
        any(m.stable_again_at is not None for m in loops),
        loops,
    )


def delay_margin(topology: Topology, gains: Gains) -> MarginResult:
    """Exact delay margin [s] of ``gains`` on ``topology`` (every eigenvalue of L, not only extremes).

    Unlike the LMIs (affine in lambda, so the two extremes suffice), the loop margin is not monotone
    in lambda: the minimum needs every eigenvalue, here from a dense eigensolver, and one loop
    analysis per eigenvalue and subsystem. Refused above :data:`MARGIN_MAX_AGENTS` agents with a
    one-line error (``mjquad taumax``, extreme eigenvalues only, has no such limit).
    """
    if topology.n_agents > MARGIN_MAX_AGENTS:
        raise TopologyError(
            f"topology {topology.name}: {topology.n_agents} agents; the exact delay margin needs every eigenvalue "
            f"of L (dense, one loop each) and is computed only up to {MARGIN_MAX_AGENTS} agents; "
            "use 'mjquad taumax' (extreme eigenvalues only) for larger fleets"
        )
    lam = np.linalg.eigvals(topology.thesis_L)
    lam = np.where(np.abs(lam.imag) < 1e-12, lam.real, lam)
    lam = lam[np.lexsort((lam.imag, lam.real))]  # a fixed order: same input, same bits
    z = subsystem_margin("z", gains.l2, gains.k2, lam)
    xy = subsystem_margin("xy", gains.l4, gains.k4, lam)
    return MarginResult(topology.name, gains.name, z, xy)
