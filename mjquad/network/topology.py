"""Communication graphs of a leader-follower fleet (thesis chapter 2.1 and (4.6)).

Convention (THESIS.md): ``a[i, j] != 0`` when agent ``i`` receives from agent ``j``. Agent 0 in
code (agent 1 in the thesis) is the leader and receives nothing. Followers' links are undirected in
every thesis theorem; directed follower links are accepted here and flagged by
:attr:`Topology.followers_undirected` (only the full-size LMI handles them).

The catalog holds the eleven 4-agent cases ``a``-``k`` of Figs 5.1-5.3 (reconstructed in
THESIS.md, since the figures are missing) and the ring of Fig 5.10 (``ring:N``).

Storage is sparse: a :class:`Topology` holds its directed channels as an edge list
(:attr:`~Topology.receivers`, :attr:`~Topology.senders`, :attr:`~Topology.weights`, sorted by
receiver then sender) and ``n_agents``; nothing here is N x N unless asked for. The dense
:attr:`~Topology.adjacency` and :attr:`~Topology.thesis_L` are conveniences for small graphs,
refused above :data:`DENSE_MAX_AGENTS` (use :meth:`~Topology.thesis_L_sparse` there).

Eigenvalues of L (4.6). :meth:`~Topology.eigenvalues` (all N - 1) is dense and limited to
:data:`DENSE_MAX_AGENTS`. :meth:`~Topology.extreme_eigenvalues` (the two the decomposed LMIs need)
is dense up to :data:`EIG_DENSE_MAX_AGENTS` (the same bits as ever for the catalogue and small
fleets); above, rings use the closed form of :func:`ring_extreme_eigenvalues` and other symmetric
graphs ``scipy.sparse.linalg.eigsh`` (largest by Lanczos, smallest by shift-invert at 0, L being
definite); a directed (non-symmetric) L above that size is refused.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from mjquad.core.errors import ConfigError, TopologyError, read_user_text

# Cases a-k, agents numbered as in the thesis (1 = leader): (undirected follower links, leader's
# receivers). Reconstructed from Tables 5.2-5.4 in THESIS.md.
_CASES: dict[str, tuple[tuple[tuple[int, int], ...], tuple[int, ...]]] = {
    "a": (((2, 3), (3, 4)), (2,)),
    "b": (((2, 3), (3, 4)), (2, 3)),
    "c": (((2, 3), (3, 4)), (2, 3, 4)),
    "d": ((), (2, 3, 4)),
    "e": (((2, 3), (3, 4), (2, 4)), (2,)),
    "f": (((2, 3), (3, 4), (2, 4)), (2, 3)),
    "g": (((2, 3), (3, 4), (2, 4)), (2, 3, 4)),
    "h": (((2, 3), (3, 4)), (3,)),
    "i": (((2, 3), (3, 4)), (2, 4)),
    "j": (((2, 3),), (2, 3, 4)),
    "k": (((2, 3),), (2, 4)),
}
CATALOG_CASES: tuple[str, ...] = tuple(_CASES)
RING_MIN_AGENTS = 3
# The largest graphs built at all (counted before anything is allocated, :func:`size`); the
# pre-flight (mjquad.sim.preflight) refuses far smaller ones where memory is short.
MAX_AGENTS = 1_000_000  # a million vehicles: past any fleet flown or simulated
# directed channels: rgg:60000:0.1 (11.4 million) takes 8.5 s and 1.1 GB at its peak to build here
MAX_CHANNELS = 10_000_000
MAX_FILE_BYTES = 64 << 20  # an adjacency text file: a dense DENSE_MAX_AGENTS^2 matrix is ~8 MB
DENSE_MAX_AGENTS = 2000  # adjacency, thesis_L, eigenvalues(): N x N doubles (32 MB at 2000)
EIG_DENSE_MAX_AGENTS = 400  # extreme_eigenvalues(): dense eigvalsh up to here, closed form / eigsh above
_EIGSH_MIN_SIZE = 64  # sparse_extreme_eigenvalues() on smaller L: dense eigvalsh


@dataclasses.dataclass(frozen=True, eq=False)
class Topology:
    """A validated leader-follower communication graph, held as an edge list.

    Attributes:
        name: catalog name (``"f"``, ``"ring:6"``) or a description of where it came from.
        n_agents: N (agent 0 is the leader).
        receivers: receiver index of each directed channel ``j -> i``, sorted by receiver then sender.
        senders: sender index of each channel (same order).
        weights: ``a_ij`` > 0 of each channel.
        structure: ``"ring"`` for :func:`ring` (closed-form eigenvalues), else ``""``.
    """

    name: str
    n_agents: int
    receivers: np.ndarray
    senders: np.ndarray
    weights: np.ndarray
    structure: str = ""

    def __post_init__(self):
        n = self.n_agents
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise TopologyError(f"topology {self.name}: {n!r} agent(s); expected at least 2 (a leader and a follower)")
        r, s, w = (np.asarray(x).ravel() for x in (self.receivers, self.senders, self.weights))
        if not (r.size == s.size == w.size):
            raise TopologyError(f"topology {self.name}: {r.size} receivers, {s.size} senders, {w.size} weights; "
                                "expected one of each per channel")
        try:
            w = w.astype(float)
        except (TypeError, ValueError):
            raise TopologyError(f"topology {self.name}: weights must be numbers") from None
        if r.size and (not np.all(np.isfinite(w)) or np.any(w <= 0)):
            raise TopologyError(f"topology {self.name}: channel weights must be finite and > 0")
        for what, x in (("receiver", r), ("sender", s)):
            if x.size and (not np.issubdtype(x.dtype, np.integer) or x.min() < 0 or x.max() >= n):
                raise TopologyError(f"topology {self.name}: a {what} index outside 0..{n - 1}")
        r, s = r.astype(np.intp), s.astype(np.intp)
        order = np.lexsort((s, r))
        r, s, w = r[order], s[order], w[order]
        key = r.astype(np.int64) * n + s
        if key.size > 1 and np.any(key[1:] == key[:-1]):
            k = int(np.nonzero(key[1:] == key[:-1])[0][0])
            raise TopologyError(f"topology {self.name}: channel [{r[k]}, {s[k]}] given twice")
        n = int(n)
        _validate_edges(n, r, s, self.name)
        for x in (r, s, w):
            x.setflags(write=False)
        for k, v in (("n_agents", n), ("receivers", r), ("senders", s), ("weights", w)):
            object.__setattr__(self, k, v)
        object.__setattr__(self, "_cache", {})

    @classmethod
    def from_dense(cls, name: str, adjacency) -> "Topology":
        """From an ``(N, N)`` matrix (small graphs; what adjacency files and inline tables give)."""
        a = np.array(adjacency, dtype=float)
        _validate_dense(a, name)
        r, s = np.nonzero(a)
        return cls(name, a.shape[0], r, s, a[r, s])

    @property
    def n_channels(self) -> int:
        return int(self.receivers.size)

    @property
    def followers_undirected(self) -> bool:
        """Every follower link ``j -> i`` (j, i >= 1) has its reverse ``i -> j`` with the same weight."""
        if "undirected" not in self._cache:
            f = self.senders > 0
            r, s, w = self.receivers[f], self.senders[f], self.weights[f]
            back = np.lexsort((r, s))  # the transposed list, sorted the same way
            self._cache["undirected"] = bool(
                np.array_equal(r, s[back]) and np.array_equal(s, r[back]) and np.array_equal(w, w[back]))
        return self._cache["undirected"]

    def _refuse_dense(self, what: str, alternative: str) -> None:
        if self.n_agents > DENSE_MAX_AGENTS:
            raise TopologyError(
                f"topology {self.name}: {self.n_agents} agents; the dense {what} is formed only up to "
                f"{DENSE_MAX_AGENTS} agents; use {alternative}"
            )

    @property
    def adjacency(self) -> np.ndarray:
        """Dense ``(N, N)`` weights, ``adjacency[i, j]`` > 0 when ``i`` receives from ``j`` (small graphs only)."""
        self._refuse_dense("N x N adjacency", "the edge list (receivers, senders, weights)")
        a = np.zeros((self.n_agents, self.n_agents))
        a[self.receivers, self.senders] = self.weights
        a.setflags(write=False)
        return a

    @property
    def thesis_L(self) -> np.ndarray:
        """The dense ``(N-1, N-1)`` matrix L of (4.6) over followers 2..N (small graphs only).

        ``L = A_ff - diag(sum_j a_ij)``, i.e. ``-(Laplacian of the followers + diag(leader links))``;
        negative definite when the leader reaches every follower and L is symmetric.
        """
        self._refuse_dense("(N-1) x (N-1) L", "thesis_L_sparse()")
        a = self.adjacency
        return a[1:, 1:] - np.diag(a[1:, :].sum(axis=1))

    def in_degrees(self) -> np.ndarray:
        """``sum_j a_ij`` of every agent (N,), from the edge list."""
        return np.bincount(self.receivers, self.weights, minlength=self.n_agents)

    def thesis_L_sparse(self) -> sp.csr_matrix:
        """L of (4.6) as a ``scipy.sparse`` CSR matrix, O(N + E) memory."""
        f = self.senders > 0
        m = self.n_agents - 1
        rows = np.concatenate([self.receivers[f] - 1, np.arange(m)])
        cols = np.concatenate([self.senders[f] - 1, np.arange(m)])
        vals = np.concatenate([self.weights[f], -self.in_degrees()[1:]])
        return sp.csr_matrix((vals, (rows, cols)), shape=(m, m))

    def eigenvalues(self) -> np.ndarray:
        """All eigenvalues of :attr:`thesis_L` in ascending order (real parts if L is not symmetric).

        Dense, so only up to :data:`DENSE_MAX_AGENTS` agents; :meth:`extreme_eigenvalues` has no limit
        for symmetric L.
        """
        self._refuse_dense("eigendecomposition of L", "extreme_eigenvalues() (the two the LMIs need)")
        L = self.thesis_L
        if self.followers_undirected:
            return np.linalg.eigvalsh(L)
        return np.sort(np.linalg.eigvals(L).real)

    def extreme_eigenvalues(self) -> tuple[float, float]:
        """(lambda_1, lambda_{N-1}): the two the decomposed LMIs need (remark after Theorem 1).

        Dense up to :data:`EIG_DENSE_MAX_AGENTS` agents; above, the ring's closed form or a sparse
        eigensolver for symmetric L (a directed L is refused there). Computed once per topology.
        """
        if "extremes" not in self._cache:
            self._cache["extremes"] = self._extremes()
        return self._cache["extremes"]

    def _extremes(self) -> tuple[float, float]:
        if self.n_agents <= EIG_DENSE_MAX_AGENTS:
            lam = self.eigenvalues()
            return float(lam[0]), float(lam[-1])
        if self.structure == "ring":
            return ring_extreme_eigenvalues(self.n_agents)
        if not self.followers_undirected:
            raise TopologyError(
                f"topology {self.name}: {self.n_agents} agents with directed follower links (L not symmetric); "
                f"its eigenvalues are computed densely, only up to {EIG_DENSE_MAX_AGENTS} agents"
            )
        return sparse_extreme_eigenvalues(self.thesis_L_sparse())


def sparse_extreme_eigenvalues(L: sp.spmatrix) -> tuple[float, float]:
    """(lambda_1, lambda_{N-1}) of a symmetric negative definite sparse L (4.6).

    ``M = -L`` is positive definite (the leader reaches every follower): its largest eigenvalue by
    Lanczos, its smallest as the one nearest 0 by shift-invert (a sparse LU of M), O(N + E) memory.
    """
    from scipy.sparse.linalg import eigsh

    if L.shape[0] <= _EIGSH_MIN_SIZE:  # ARPACK wants room for its Krylov space: dense is cheaper here
        lam = np.linalg.eigvalsh(L.toarray())
        return float(lam[0]), float(lam[-1])
    M = (-L).tocsc()
    v0 = np.ones(M.shape[0])  # a fixed start vector: same input, same bits
    big = eigsh(M, k=1, which="LA", v0=v0, return_eigenvectors=False, tol=1e-12)
    small = eigsh(M, k=1, sigma=0.0, which="LM", v0=v0, return_eigenvectors=False, tol=1e-12)
    return -float(big[0]), -float(small[0])


def ring_extreme_eigenvalues(n_agents: int) -> tuple[float, float]:
    """(lambda_1, lambda_{N-1}) of L (4.6) for :func:`ring` ``(N)``, in closed form (O(1)).

    With m = N - 1 followers on a cycle and the leader sending to the first, ``-L = C + e_1 e_1^T``
    (C the cycle's Laplacian). Its eigenvectors symmetric about follower 1 are
    ``v_k = cos((k - 1 - m/2) theta)`` (k = 1..m), which satisfy every row but the first for
    ``lambda = 4 sin^2(theta/2)``; the first row (the leader's extra 1) then reads
    ``cos(m theta/2) = 2 sin(theta) sin(m theta/2)``. The eigenvector of the smallest eigenvalue
    is one of these (Perron), with theta in (0, pi/m):

        lambda_{N-1} = -4 sin^2(theta/2),  cos(m theta/2) = 2 sin(theta) sin(m theta/2).

    The largest sits above 4 (theta = pi + i phi): ``lambda_1 = -(2 + 2 cosh(phi))`` with
    ``2 sinh(phi) tanh(m phi/2) = 1`` for even m, ``2 sinh(phi) = tanh(m phi/2)`` for odd m >= 5;
    m = 3 (ring:4, case e) gives ``-(2 + sqrt 3)`` and ``-(2 - sqrt 3)``. Each root is one bracketed
    scalar equation (Brent, to machine precision). As m grows, lambda_1 -> -(2 + sqrt 5) and
    lambda_{N-1} ~ -pi^2 / m^2 -> 0. Checked against dense eigenvalues in tests/test_topology.py.
    """
    from scipy.optimize import brentq

    n = int(n_agents)
    if n < RING_MIN_AGENTS:
        raise ConfigError(f"ring:{n}: expected an integer number of agents >= {RING_MIN_AGENTS}")
    m = n - 1
    if m == 2:  # ring:3 is a single follower link, not a cycle
        return -(3.0 + math.sqrt(5.0)) / 2.0, -(3.0 - math.sqrt(5.0)) / 2.0
    if m == 3:
        return -(2.0 + math.sqrt(3.0)), -(2.0 - math.sqrt(3.0))
    tol = dict(xtol=1e-300, rtol=4.5 * np.finfo(float).eps, maxiter=400)
    theta = brentq(lambda t: math.cos(m * t / 2) - 2.0 * math.sin(t) * math.sin(m * t / 2), 0.0, math.pi / m, **tol)
    if m % 2 == 0:
        phi = brentq(lambda p: 2.0 * math.sinh(p) * math.tanh(m * p / 2) - 1.0, math.asinh(0.5), math.asinh(1.0), **tol)
    else:
        phi = brentq(lambda p: math.tanh(m * p / 2) - 2.0 * math.sinh(p), 1.0 / m, math.asinh(0.5), **tol)
    return -(2.0 + 2.0 * math.cosh(phi)), -4.0 * math.sin(theta / 2) ** 2


def _validate_dense(a: np.ndarray, name: str) -> None:
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise TopologyError(f"topology {name}: adjacency has shape {a.shape}; expected a square N x N matrix")
    n = a.shape[0]
    if n < 2:
        raise TopologyError(f"topology {name}: {n} agent(s); expected at least 2 (a leader and a follower)")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise TopologyError(f"topology {name}: adjacency entries must be finite and >= 0")


def _validate_edges(n: int, r: np.ndarray, s: np.ndarray, name: str) -> None:
    """Self-loops, a leader that receives, followers the leader does not reach (O(N + E))."""
    loops = np.unique(r[r == s])
    if loops.size:
        raise TopologyError(
            f"topology {name}: self-loop at agent(s) {', '.join(str(i + 1) for i in loops)}; the diagonal must be 0"
        )
    if r.size and r[0] == 0:  # receiver-sorted: the leader's channels come first
        senders = ", ".join(str(j + 1) for j in s[r == 0])
        raise TopologyError(
            f"topology {name}: the leader (agent 1) receives from agent(s) {senders}; its row must be all zeros"
        )
    unreachable = _unreachable(n, r, s)
    if unreachable:
        shown = ", ".join(str(i + 1) for i in unreachable[:20]) + (f" (and {len(unreachable) - 20} more)" if len(unreachable) > 20 else "")
        raise TopologyError(
            f"topology {name}: the leader (agent 1) does not reach agent(s) {shown}; "
            "every follower needs a path of links from the leader"
        )


def _unreachable(n: int, r: np.ndarray, s: np.ndarray) -> list[int]:
    """Agents (0-based) no chain of channels from the leader reaches: BFS over sender -> receiver."""
    g = sp.csr_matrix((np.ones(r.size, dtype=np.int8), (s, r)), shape=(n, n))
    seen = np.zeros(n, dtype=bool)
    seen[csgraph.breadth_first_order(g, 0, directed=True, return_predecessors=False)] = True
    return [int(i) for i in np.nonzero(~seen)[0]]


def unreachable_followers(adjacency: np.ndarray) -> list[int]:
    """Indices (0-based) of the agents no chain of channels from the leader reaches (dense input)."""
    a = np.asarray(adjacency)
    r, s = np.nonzero(a)
    return _unreachable(a.shape[0], r, s)


def _from_links(name: str, n: int, links, leader_to, structure: str = "") -> Topology:
    """Undirected follower links and the leader's receivers, thesis numbering (1 = leader), as edges."""
    p = np.asarray(links, dtype=np.intp).reshape(-1, 2) - 1
    lead = np.asarray(leader_to, dtype=np.intp) - 1
    r = np.concatenate([p[:, 0], p[:, 1], lead])
    s = np.concatenate([p[:, 1], p[:, 0], np.zeros_like(lead)])
    return Topology(name, n, r, s, np.ones(r.size), structure)


def case(name: str) -> Topology:
    """One of the eleven 4-agent topologies of Figs 5.1-5.3 (``"a"`` ... ``"k"``)."""
    if name not in _CASES:
        raise ConfigError(f"topology {name!r}: unknown case; expected one of {', '.join(CATALOG_CASES)}")
    links, leader_to = _CASES[name]
    return _from_links(name, 4, links, leader_to)


def ring_channels(n_agents: int) -> int:
    """Directed channels of :func:`ring` (each follower link both ways, and the leader's one)."""
    m = int(n_agents) - 1
    return 2 * (m if m > 2 else m - 1) + 1


def rgg_channels(n_agents: int, radius: float) -> int:
    """Directed channels of :func:`rgg`, counted from its layout without building it: followers
    ``k`` places apart on the circle of radius 10 m are ``20 sin(pi k / m)`` m apart, so the
    ``m = N - 1`` followers have ``m K`` links within ``radius`` (``K`` the largest such k; half as
    many at ``k = m / 2``), and the leader, 10 sqrt 2 m from each, sends to all or to one. Equal to
    the built graph's count but where a distance equals ``radius`` to rounding."""
    m = int(n_agents) - 1
    half = m // 2
    k = half if radius >= 20.0 else min(half, int(math.floor(m * math.asin(radius / 20.0) / math.pi)))
    pairs = m * k - (m // 2 if m % 2 == 0 and k == half and half > 0 else 0)
    return 2 * pairs + (m if radius >= 10.0 * math.sqrt(2.0) else 1)


def _check_size(spec: str, n: int, channels: int, knob: str) -> None:
    """Refuse, before anything is allocated, a graph beyond MAX_AGENTS or MAX_CHANNELS."""
    if n > MAX_AGENTS:
        raise ConfigError(f"topology {spec!r}: {n:,} agents, over the {MAX_AGENTS:,} a graph may have "
                          "(a million vehicles: past any fleet)")
    if channels > MAX_CHANNELS:
        raise ConfigError(f"topology {spec!r}: {channels:,} channels, over the {MAX_CHANNELS:,} a graph may have "
                          f"(~{24 * channels / 2**30:.3g} GiB of edges); {knob}")


def ring(n_agents: int) -> Topology:
    """Fig 5.10: followers 2..N in an undirected ring, the leader sends to agent 2 only (O(N) edges)."""
    if isinstance(n_agents, bool) or not isinstance(n_agents, (int, np.integer)) or n_agents < RING_MIN_AGENTS:
        raise ConfigError(f"ring:{n_agents}: expected an integer number of agents >= {RING_MIN_AGENTS}")
    n = int(n_agents)
    _check_size(f"ring:{n}", n, ring_channels(n), "use fewer agents")
    f = np.arange(2, n + 1)  # thesis numbering
    nxt = np.roll(f, -1)
    links = np.stack([np.minimum(f, nxt), np.maximum(f, nxt)], axis=1)
    links = np.unique(links[links[:, 0] != links[:, 1]], axis=0)  # ring:3: the one link 2-3, once
    return _from_links(f"ring:{n}", n, links, (2,), "ring")


def sphere_layout(n_agents: int) -> np.ndarray:
    """(N, 3) positions [m] of (5.6), the scenario's ``sphere-5.6`` preset: the leader at the
    origin, the followers on a circle of radius 10 m at z = 10 m, azimuth 360 i / (N - 1) deg."""
    rho, polar = 10.0 * math.sqrt(2.0), math.radians(45.0)
    i = np.arange(1, n_agents)
    az = np.radians(360.0 / (n_agents - 1) * i)
    pos = np.zeros((n_agents, 3))
    pos[1:] = np.stack([rho * math.sin(polar) * np.cos(az), rho * math.sin(polar) * np.sin(az),
                        np.full(i.size, rho * math.cos(polar))], axis=-1)
    return pos


def rgg(n_agents: int, radius: float) -> Topology:
    """``rgg:N:R``, a geometric graph on the initial positions of :func:`sphere_layout` (the
    ``sphere-5.6`` preset every N != 4 scenario starts from): an undirected link between two
    followers within ``radius`` [m] of each other; the leader sends to every follower within
    ``radius`` of it and, when none is (they all sit 10 sqrt 2 m away), to agent 2 (0-based 1),
    so that it reaches at least one. Deterministic: the layout has no randomness. Pairs are found
    with a k-d tree (O(N log N + E)); a follower no path reaches is refused (TopologyError).
    """
    from scipy.spatial import cKDTree

    n = int(n_agents)
    if n < 2:
        raise ConfigError(f"rgg:{n_agents}: expected an integer number of agents >= 2")
    if not (math.isfinite(radius) and radius > 0):
        raise ConfigError(f"rgg:{n}:{radius}: expected a radius R > 0 m")
    _check_size(f"rgg:{n}:{radius:g}", n, rgg_channels(n, radius) if n <= MAX_AGENTS else 0,
                "lower the radius or the agents")
    pos = sphere_layout(n)
    pairs = cKDTree(pos[1:]).query_pairs(radius, output_type="ndarray") + 2  # thesis numbering
    near = np.nonzero(np.linalg.norm(pos[1:], axis=1) <= radius)[0] + 2
    return _from_links(f"rgg:{n}:{radius:g}", n, pairs, near if near.size else (2,))


def _rgg_spec(spec: str) -> Topology:
    parts = spec.split(":")
    try:
        n, radius = int(parts[1]), float(parts[2])
        if len(parts) != 3:
            raise ValueError
    except (ValueError, IndexError):
        raise ConfigError(f"topology {spec!r}: expected rgg:N:R with an integer N >= 2 and a radius R > 0 m") from None
    return rgg(n, radius)


def from_adjacency(adjacency, name: str = "adjacency") -> Topology:
    """A topology from an explicit ``(N, N)`` matrix (row i lists what agent i receives)."""
    return Topology.from_dense(name, adjacency)


def from_edges(n_agents: int, edges, name: str = "edges") -> Topology:
    """A topology from directed channels ``(receiver, sender)``, 0-based (leader = 0), weight 1."""
    rows = []
    for e in edges:
        if len(e) != 2:
            raise ConfigError(f"topology {name}: edge {e!r}; expected [receiver, sender]")
        i, j = int(e[0]), int(e[1])
        if not (0 <= i < n_agents and 0 <= j < n_agents):
            raise ConfigError(f"topology {name}: edge {list(e)} names an agent outside 0..{n_agents - 1}")
        rows.append((i, j))
    e = np.unique(np.asarray(rows, dtype=np.intp).reshape(-1, 2), axis=0)  # a repeated edge counts once
    return Topology(name, int(n_agents), e[:, 0], e[:, 1], np.ones(len(e)))


def load_adjacency_file(path: str | Path) -> Topology:
    """Read an adjacency matrix from text: one row per line, entries separated by spaces or commas.

    Row i lists what agent i receives; the leader's row comes first. ``#`` starts a comment.
    """
    p = Path(path)
    try:
        big = p.stat().st_size > MAX_FILE_BYTES
    except OSError:
        big = False  # read_user_text says why it cannot be read
    if big:
        raise ConfigError(f"topology file {str(p)!r}: {p.stat().st_size:,} bytes, over the {MAX_FILE_BYTES >> 20} MB "
                          f"an adjacency matrix of at most {DENSE_MAX_AGENTS} agents needs")
    text = read_user_text(p, "topology file")
    rows = []
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].replace(",", " ").strip()
        if not line:
            continue
        try:
            rows.append([float(tok) for tok in line.split()])
        except ValueError:
            raise ConfigError(f"topology file {str(p)!r} line {lineno}: {line!r} is not a row of numbers") from None
    if not rows:
        raise ConfigError(f"topology file {str(p)!r}: empty; expected an N x N adjacency matrix")
    widths = {len(r) for r in rows}
    if len(widths) != 1 or widths.pop() != len(rows):
        raise TopologyError(
            f"topology file {str(p)!r}: {len(rows)} rows of lengths {sorted({len(r) for r in rows})}; "
            "expected a square N x N matrix"
        )
    return Topology.from_dense(str(p), np.array(rows))


@functools.lru_cache(maxsize=64)
def _catalog(spec: str) -> Topology:
    """A catalog case or ring, built once: a Topology is immutable, and a sweep's every run (and
    every ``dataclasses.replace`` of its scenario, which validates the topology) asks for it."""
    if spec in _CASES:
        return case(spec)
    tail = spec[5:]
    if not tail.isdigit():
        raise ConfigError(f"topology {spec!r}: expected ring:N with an integer N >= {RING_MIN_AGENTS}")
    return ring(int(tail))


def resolve(spec: str) -> Topology:
    """A catalog name (``a``-``k``, ``ring:N``, ``rgg:N:R``) or a path to an adjacency text file."""
    spec = str(spec).strip()
    if spec in _CASES or spec.startswith("ring:"):
        return _catalog(spec)
    if spec.startswith("rgg:"):
        return _rgg_spec(spec)
    if Path(spec).exists():
        return load_adjacency_file(spec)
    raise ConfigError(
        f"topology {spec!r}: not a catalog name ({', '.join(CATALOG_CASES)}, ring:N, rgg:N:R) nor an existing adjacency file"
    )
