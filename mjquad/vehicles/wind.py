"""Wind at each vehicle: a constant mean plus Dryden turbulence (MIL-F-8785C).

The gust of each vehicle is an independent, stationary Dryden process (the vehicles are metres
to tens of metres apart, comparable to the length scales; their gusts are taken uncorrelated).
Along-wind ``u`` (world x here: the gust axes are the world axes), lateral ``v`` and vertical ``w``:

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u / V) s)
    H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v / V) s) / (1 + (L_v / V) s)^2   (w alike)

MIL-F-8785C's low-altitude model (h < 1000 ft, h in ft): ``L_w = h``,
``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``;
``sigma`` is ``sigma_w`` (0.1 W_20 in the standard). At the default 10 m (32.8 ft): L_u = 67 m,
L_w = 10 m, sigma_u = 1.89 sigma_w. ``V`` is the speed at which the frozen turbulence passes the
vehicle (Taylor's hypothesis): a hovering vehicle sees the mean wind carry it, so
``V = max(|mean|, 1 m/s)`` unless ``airspeed`` is given.

Each filter is discretised exactly (the matrix exponential, and the noise covariance by Van
Loan's method) and started from its stationary distribution, so the gust's variance is sigma^2
at every step, for any step. The loop draws the gusts at :data:`UPDATE_RATE` (the control rate
if that is lower) and holds them: the Dryden corners are far below it (V / L = 0.03 rad/s for u,
0.2 rad/s for w at 10 m and 2 m/s), so a 100 Hz update keeps the spectrum, and a gust moves by
about sigma sqrt(2 dt V / L), 2-6 % of sigma, per update.
The random numbers come from ``default_rng([seed, WIND_STREAM])``: a child stream of the
scenario's seed that no other consumer draws from (the network's delays keep their bits).
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.linalg

from mjquad.core.compiled import form

WIND_STREAM = 0x77696E64  # "wind": the child stream's tag next to the scenario seed
FT = 0.3048  # m
MIN_SPEED = 1.0  # m/s: the passing speed of the turbulence when the mean wind is calmer
UPDATE_RATE = 100.0  # Hz: how often the closed loop draws new gusts (held in between)
_BLOCK = 256  # ticks of noise drawn at once


def mil_8785c(sigma_w: float, altitude: float) -> tuple[np.ndarray, np.ndarray]:
    """(sigma ``(3,)`` [m/s], length scales ``(3,)`` [m]) of u, v, w at ``altitude`` [m] (>= 10 ft)."""
    h = max(altitude / FT, 10.0)
    k = 0.177 + 0.000823 * h
    L_uv = h / k**1.2 * FT
    s_uv = sigma_w / k**0.4
    return np.array([s_uv, s_uv, sigma_w]), np.array([L_uv, L_uv, h * FT])


def _first_order(T: float):
    """x' = -x / T + n, y = x (unit gain; scaled to sigma later)."""
    return np.array([[-1.0 / T]]), np.array([[1.0]]), np.array([[1.0]])


def _second_order(T: float):
    """(1 + sqrt(3) T s) / (1 + T s)^2 in controllable canonical form."""
    A = np.array([[0.0, 1.0], [-1.0 / T**2, -2.0 / T]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0 / T**2, np.sqrt(3.0) / T]])
    return A, B, C


def _expm(M: np.ndarray) -> np.ndarray:
    """exp(M) of a small matrix: scaling and squaring of a Taylor series, in numpy products
    (scipy.linalg.expm starts OpenBLAS's threads, which then spin for about 0.4 s: measured, a
    core's CPU time taken from the runs that share it)."""
    norm = float(np.abs(M).sum(axis=0).max())
    s = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0.0 else 0
    X = M / 2.0**s  # norm <= 1/2: 20 terms leave under 1e-24
    E, term = np.eye(len(M)), np.eye(len(M))
    for k in range(1, 21):
        term = term @ X / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


def _discretise(A, B, C, sigma: float, dt: float):
    """(Ad, chol(Qd), C scaled so that the stationary output variance is sigma^2, chol(P))."""
    n = A.shape[0]
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)  # stationary state covariance
    C = C * (sigma / np.sqrt((C @ P @ C.T)[0, 0]))
    M = np.zeros((2 * n, 2 * n))  # Van Loan: expm([[-A, B B^T], [0, A^T]] dt)
    M[:n, :n], M[:n, n:], M[n:, n:] = -A, B @ B.T, A.T
    E = _expm(M * dt)
    Ad = E[n:, n:].T
    Qd = Ad @ E[:n, n:]
    return Ad, np.linalg.cholesky(0.5 * (Qd + Qd.T)), C, np.linalg.cholesky(P)


@functools.lru_cache(maxsize=32)
def _system(t_u: float, t_v: float, t_w: float, s_u: float, s_v: float, s_w: float, dt: float) -> tuple:
    """(Ad, chol(Qd), C, chol(P)) of the block-diagonal 5-state system, states [u | v1 v2 | w1 w2],
    read-only: memoised, since every run of a sweep discretises the same filters (about 1 ms)."""
    blocks = [_discretise(*_first_order(t_u), s_u, dt), _discretise(*_second_order(t_v), s_v, dt),
              _discretise(*_second_order(t_w), s_w, dt)]
    out = tuple(scipy.linalg.block_diag(*[b[j] for b in blocks]) for j in range(4))
    for a in out:
        a.setflags(write=False)
    return out


class Wind:
    """The wind ``(N, 3)`` [m/s] at N vehicles, advanced one control tick per :meth:`step`."""

    def __init__(self, cfg, n_agents: int, dt: float, seed: int):
        self.mean = np.asarray(cfg.mean, dtype=float)
        self.n, self.dt = n_agents, dt
        self._out = np.broadcast_to(self.mean, (n_agents, 3)).copy()
        self.turbulent = cfg.sigma > 0
        if not self.turbulent:
            return
        sig, L = mil_8785c(cfg.sigma, cfg.altitude)
        if cfg.length_scale is not None:
            L = np.asarray(cfg.length_scale, dtype=float)
        V = cfg.airspeed if cfg.airspeed is not None else max(float(np.linalg.norm(self.mean)), MIN_SPEED)
        self.sigma, self.length_scale, self.speed = sig, L, V
        T = L / V
        self._Ad, self._Lq, self._C, Lp = _system(float(T[0]), float(T[1]), float(T[2]), float(sig[0]), float(sig[1]),
                                                  float(sig[2]), float(dt))
        self._rng = np.random.default_rng([seed, WIND_STREAM])
        self._x = self._rng.standard_normal((n_agents, 5)) @ Lp.T  # stationary start
        self._noise = np.empty((0, n_agents, 5))
        self._k = 0
        self._out[:] = self.mean + self._x @ self._C.T

    def current(self) -> np.ndarray:
        """The wind now (a view, changed by the next :meth:`step`)."""
        return self._out

    def step(self) -> np.ndarray:
        """Advance one tick and return the new wind (a view)."""
        self.advance(self._out[None])
        return self._out

    def advance(self, out: np.ndarray) -> None:
        """Advance ``len(out)`` ticks: ``out[j]`` (N, 3) the wind after the ``j + 1``-th (the
        gusts' recursion in loop form, :func:`gust_rows`; the noise drawn in blocks, in order)."""
        if not self.turbulent:
            out[:] = self._out
            return
        done = 0
        while done < len(out):
            if self._k == len(self._noise):
                self._noise = self._rng.standard_normal((_BLOCK, self.n, 5)) @ self._Lq.T
                self._k = 0
            take = min(len(out) - done, len(self._noise) - self._k)
            form(gust_rows)(self._x, self._Ad, self._C, self.mean, self._noise[self._k:self._k + take],
                            out[done:done + take])
            self._k += take
            done += take
        if len(out):
            self._out[:] = out[-1]


def gust_rows(x, ad, c, mean, noise, out):
    """The filters' states ``x`` (N, 5) stepped in place once for each row of ``noise`` (S, N, 5),
    ``x <- x Ad^T + noise[j]``, and the wind after each step, ``out[j] = mean + x C^T`` (S, N, 3).
    Loops only: the kernel compiles it (:func:`mjquad.core.compiled.form`)."""
    tmp = np.empty(5)
    for j in range(noise.shape[0]):
        for i in range(x.shape[0]):
            for a in range(5):
                acc = 0.0
                for b in range(5):
                    acc += x[i, b] * ad[a, b]
                tmp[a] = acc + noise[j, i, a]
            for a in range(5):
                x[i, a] = tmp[a]
            for a in range(3):
                acc = 0.0
                for b in range(5):
                    acc += x[i, b] * c[a, b]
                out[j, i, a] = mean[a] + acc
