"""Communication graphs of a leader-follower fleet (thesis chapter 2.1 and (4.6)).

Convention (THESIS.md): ``a[i, j] != 0`` when agent ``i`` receives from agent ``j``. Agent 0 in
code (agent 1 in the thesis) is the leader and receives nothing. Followers' links are undirected in
every thesis theorem; directed follower links are accepted here and flagged by
:attr:`Topology.followers_undirected` (only the full-size LMI handles them).

The catalog holds the eleven 4-agent cases ``a``-``k`` of Figs 5.1-5.3 (reconstructed in
THESIS.md, since the figures are missing) and the ring of Fig 5.10 (``ring:N``).
"""

from __future__ import annotations

import dataclasses
from collections import deque
from pathlib import Path

import numpy as np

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


@dataclasses.dataclass(frozen=True, eq=False)
class Topology:
    """A validated leader-follower communication graph.

    Attributes:
        name: catalog name (``"f"``, ``"ring:6"``) or a description of where it came from.
        adjacency: ``(N, N)`` weights, ``adjacency[i, j]`` > 0 when ``i`` receives from ``j``.
    """

    name: str
    adjacency: np.ndarray

    def __post_init__(self):
        a = np.array(self.adjacency, dtype=float)
        _validate_adjacency(a, self.name)
        a.setflags(write=False)
        object.__setattr__(self, "adjacency", a)

    @property
    def n_agents(self) -> int:
        return self.adjacency.shape[0]

    @property
    def receivers(self) -> np.ndarray:
        """Receiver index of each directed channel, sorted by receiver then sender."""
        return np.nonzero(self.adjacency)[0]

    @property
    def senders(self) -> np.ndarray:
        """Sender index of each directed channel (same order as :attr:`receivers`)."""
        return np.nonzero(self.adjacency)[1]

    @property
    def weights(self) -> np.ndarray:
        """``a_ij`` of each directed channel."""
        return self.adjacency[np.nonzero(self.adjacency)]

    @property
    def n_channels(self) -> int:
        return int(np.count_nonzero(self.adjacency))

    @property
    def followers_undirected(self) -> bool:
        f = self.adjacency[1:, 1:]
        return bool(np.array_equal(f, f.T))

    @property
    def thesis_L(self) -> np.ndarray:
        """The ``(N-1, N-1)`` matrix L of (4.6) over followers 2..N.

        ``L = A_ff - diag(sum_j a_ij)``, i.e. ``-(Laplacian of the followers + diag(leader links))``;
        negative definite when the leader reaches every follower and L is symmetric.
        """
        a = self.adjacency
        return a[1:, 1:] - np.diag(a[1:, :].sum(axis=1))

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of :attr:`thesis_L` in ascending order (real parts if L is not symmetric)."""
        L = self.thesis_L
        if self.followers_undirected:
            return np.linalg.eigvalsh(L)
        return np.sort(np.linalg.eigvals(L).real)

    def extreme_eigenvalues(self) -> tuple[float, float]:
        """(lambda_1, lambda_{N-1}): the two the decomposed LMIs need (remark after Theorem 1)."""
        lam = self.eigenvalues()
        return float(lam[0]), float(lam[-1])


def _validate_adjacency(a: np.ndarray, name: str) -> None:
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise TopologyError(f"topology {name}: adjacency has shape {a.shape}; expected a square N x N matrix")
    n = a.shape[0]
    if n < 2:
        raise TopologyError(f"topology {name}: {n} agent(s); expected at least 2 (a leader and a follower)")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise TopologyError(f"topology {name}: adjacency entries must be finite and >= 0")
    diag = np.nonzero(np.diag(a))[0]
    if diag.size:
        raise TopologyError(
            f"topology {name}: self-loop at agent(s) {', '.join(str(i + 1) for i in diag)}; the diagonal must be 0"
        )
    if np.any(a[0] != 0):
        senders = ", ".join(str(j + 1) for j in np.nonzero(a[0])[0])
        raise TopologyError(
            f"topology {name}: the leader (agent 1) receives from agent(s) {senders}; its row must be all zeros"
        )
    unreachable = unreachable_followers(a)
    if unreachable:
        names = ", ".join(str(i + 1) for i in unreachable)
        raise TopologyError(
            f"topology {name}: the leader (agent 1) does not reach agent(s) {names}; "
            "every follower needs a path of links from the leader"
        )


def unreachable_followers(adjacency: np.ndarray) -> list[int]:
    """Indices (0-based) of the agents no chain of channels from the leader reaches."""
    a = np.asarray(adjacency)
    seen = {0}
    queue = deque([0])
    while queue:
        j = queue.popleft()
        for i in np.nonzero(a[:, j])[0]:  # agents that receive from j
            if int(i) not in seen:
                seen.add(int(i))
                queue.append(int(i))
    return [i for i in range(a.shape[0]) if i not in seen]


def _from_links(name: str, n: int, links, leader_to) -> Topology:
    a = np.zeros((n, n))
    for p, q in links:  # undirected follower link, thesis numbering
        a[p - 1, q - 1] = a[q - 1, p - 1] = 1.0
    for i in leader_to:
        a[i - 1, 0] = 1.0
    return Topology(name, a)


def case(name: str) -> Topology:
    """One of the eleven 4-agent topologies of Figs 5.1-5.3 (``"a"`` ... ``"k"``)."""
    if name not in _CASES:
        raise ConfigError(f"topology {name!r}: unknown case; expected one of {', '.join(CATALOG_CASES)}")
    links, leader_to = _CASES[name]
    return _from_links(name, 4, links, leader_to)


def ring(n_agents: int) -> Topology:
    """Fig 5.10: followers 2..N in an undirected ring, the leader sends to agent 2 only."""
    if isinstance(n_agents, bool) or not isinstance(n_agents, (int, np.integer)) or n_agents < RING_MIN_AGENTS:
        raise ConfigError(f"ring:{n_agents}: expected an integer number of agents >= {RING_MIN_AGENTS}")
    n = int(n_agents)
    followers = list(range(2, n + 1))
    links = {tuple(sorted((followers[k], followers[(k + 1) % len(followers)]))) for k in range(len(followers))}
    links.discard((2, 2))
    return _from_links(f"ring:{n}", n, sorted(links), (2,))


def from_adjacency(adjacency, name: str = "adjacency") -> Topology:
    """A topology from an explicit ``(N, N)`` matrix (row i lists what agent i receives)."""
    return Topology(name, np.asarray(adjacency, dtype=float))


def from_edges(n_agents: int, edges, name: str = "edges") -> Topology:
    """A topology from directed channels ``(receiver, sender)``, 0-based (leader = 0)."""
    a = np.zeros((n_agents, n_agents))
    for e in edges:
        if len(e) != 2:
            raise ConfigError(f"topology {name}: edge {e!r}; expected [receiver, sender]")
        i, j = int(e[0]), int(e[1])
        if not (0 <= i < n_agents and 0 <= j < n_agents):
            raise ConfigError(f"topology {name}: edge {list(e)} names an agent outside 0..{n_agents - 1}")
        a[i, j] = 1.0
    return Topology(name, a)


def load_adjacency_file(path: str | Path) -> Topology:
    """Read an adjacency matrix from text: one row per line, entries separated by spaces or commas.

    Row i lists what agent i receives; the leader's row comes first. ``#`` starts a comment.
    """
    p = Path(path)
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
    return Topology(str(p), np.array(rows))


def resolve(spec: str) -> Topology:
    """A catalog name (``a``-``k``, ``ring:N``) or a path to an adjacency text file."""
    spec = str(spec).strip()
    if spec in _CASES:
        return case(spec)
    if spec.startswith("ring:"):
        tail = spec[5:]
        if not tail.isdigit():
            raise ConfigError(f"topology {spec!r}: expected ring:N with an integer N >= {RING_MIN_AGENTS}")
        return ring(int(tail))
    if Path(spec).exists():
        return load_adjacency_file(spec)
    raise ConfigError(
        f"topology {spec!r}: not a catalog name ({', '.join(CATALOG_CASES)}, ring:N) nor an existing adjacency file"
    )
