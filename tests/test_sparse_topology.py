"""Sparse topologies: edge lists, closed-form ring eigenvalues, eigsh, size guards, memory at N = 20000."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from mjquad.control.gains import PRESETS
from mjquad.control.thesis import ConsensusController, ControllerConfig
from mjquad.core.errors import TopologyError
from mjquad.network import topology as T
from mjquad.network.delays import ConstantDelay
from mjquad.network.layer import Network


def _dense_ring(n: int) -> np.ndarray:
    """The ring of Fig 5.10 written out densely, as the old builder did."""
    a = np.zeros((n, n))
    f = list(range(1, n))
    for k in range(len(f)):
        p, q = f[k], f[(k + 1) % len(f)]
        if p != q:
            a[p, q] = a[q, p] = 1.0
    a[1, 0] = 1.0
    return a


@pytest.mark.parametrize("n", range(3, 13))
def test_ring_edges_match_the_dense_ring(n):
    top, a = T.ring(n), _dense_ring(n)
    r, s = np.nonzero(a)
    np.testing.assert_array_equal(top.receivers, r)
    np.testing.assert_array_equal(top.senders, s)
    np.testing.assert_array_equal(top.weights, a[r, s])
    np.testing.assert_array_equal(top.adjacency, a)
    assert top.followers_undirected and top.n_agents == n


@pytest.mark.parametrize("n", range(4, 13))
def test_ring_closed_form_matches_dense_eigenvalues(n):
    lam = np.linalg.eigvalsh(T.ring(n).thesis_L)
    lo, hi = T.ring_extreme_eigenvalues(n)
    assert lo == pytest.approx(lam[0], rel=1e-12, abs=1e-13)
    assert hi == pytest.approx(lam[-1], rel=1e-12, abs=1e-13)


@pytest.mark.parametrize("n", [3, 60, 399, 401, 1200, 1201])
def test_ring_closed_form_matches_sparse_and_dense(n):
    top = T.ring(n)
    lo, hi = T.ring_extreme_eigenvalues(n)
    slo, shi = T.sparse_extreme_eigenvalues(top.thesis_L_sparse())
    assert lo == pytest.approx(slo, rel=1e-9) and hi == pytest.approx(shi, rel=1e-7)
    if n <= 1201:
        lam = np.linalg.eigvalsh(top.thesis_L)
        assert lo == pytest.approx(lam[0], rel=1e-10) and hi == pytest.approx(lam[-1], rel=1e-8)
    assert top.extreme_eigenvalues() == pytest.approx((lo, hi), rel=1e-8)


def test_ring_trend_to_its_limits():
    lo, hi = T.ring_extreme_eigenvalues(100_000)
    assert lo == pytest.approx(-(2 + np.sqrt(5)), rel=1e-12)  # the alternating mode above the cycle's 4
    m = 100_000 - 1
    assert -hi == pytest.approx(np.pi**2 / (m + 1) ** 2, rel=0.05)  # ~ pi^2 / m^2, path-like mode


def test_sparse_eigsh_on_a_large_non_ring():
    """A path of followers with extra chords, above the dense threshold: eigsh vs dense eigvalsh."""
    n = T.EIG_DENSE_MAX_AGENTS + 200
    edges = [(1, 0), (7, 0)]
    for i in range(1, n - 1):
        edges += [(i, i + 1), (i + 1, i)]
    for i in range(1, n - 5, 37):
        edges += [(i, i + 5), (i + 5, i)]
    top = T.from_edges(n, edges, "chords")
    lam = np.linalg.eigvalsh(top.thesis_L)
    lo, hi = top.extreme_eigenvalues()
    assert lo == pytest.approx(lam[0], rel=1e-9) and hi == pytest.approx(lam[-1], rel=1e-8)
    np.testing.assert_allclose(top.thesis_L_sparse().toarray(), top.thesis_L)


def test_dense_views_are_refused_for_huge_graphs():
    top = T.ring(20_000)
    for attr in ("adjacency", "thesis_L"):
        with pytest.raises(TopologyError, match="20000 agents") as exc:
            getattr(top, attr)
        assert "\n" not in str(exc.value) and str(T.DENSE_MAX_AGENTS) in str(exc.value)
    with pytest.raises(TopologyError, match="extreme_eigenvalues"):
        top.eigenvalues()


def test_directed_large_graph_eigenvalues_refused():
    n = T.EIG_DENSE_MAX_AGENTS + 1
    edges = [(1, 0)] + [(i + 1, i) for i in range(1, n - 1)]  # a one-way chain
    top = T.from_edges(n, edges, "chain")
    assert not top.followers_undirected
    with pytest.raises(TopologyError, match="directed") as exc:
        top.extreme_eigenvalues()
    assert "\n" not in str(exc.value)


def test_reachability_on_a_large_edge_list():
    n = 50_000
    r = np.concatenate([[1], np.arange(2, n - 1)])
    s = np.concatenate([[0], np.arange(1, n - 2)])  # a chain 0 -> 1 -> ... -> n-2; agent n-1 hears nobody
    with pytest.raises(TopologyError, match=rf"agent\(s\) {n}\b"):
        T.Topology("chain", n, r, s, np.ones(r.size))


def test_edge_list_errors_are_one_line():
    for r, s, w, needle in [([1, 1], [0, 0], [1, 1], "twice"), ([1], [0], [0.0], "> 0"), ([1], [5], [1], "outside"),
                            ([0, 1], [1, 0], [1, 1], "leader"), ([1, 1], [0, 1], [1, 1], "self-loop")]:
        with pytest.raises(TopologyError, match=needle) as exc:
            T.Topology("bad", 2, np.array(r), np.array(s), np.array(w, dtype=float))
        assert "\n" not in str(exc.value)


def test_weighted_asymmetry_is_directed():
    a = np.array([[0, 0, 0], [1, 0, 2], [0, 1, 0]], dtype=float)  # 2<->3 with different weights
    assert not T.from_adjacency(a).followers_undirected
    a[2, 1] = 2
    assert T.from_adjacency(a).followers_undirected


def test_ring_20000_builds_and_ticks_without_an_n_squared_array():
    """Topology, its edge arrays, extreme eigenvalues, a Network and one controller tick at N = 20000."""
    n = 20_000
    tracemalloc.start()
    try:
        top = T.ring(n)
        lo, hi = top.extreme_eigenvalues()
        x0 = np.zeros((n, 12))
        x0[:, 0] = np.arange(n)
        net = Network(top.receivers, top.senders, n, ConstantDelay(0.05), 0.01, x0)
        ctrl = ConsensusController(ControllerConfig(PRESETS["thesis-ring6-0.3"], 9.8),
                                   top.receivers, top.senders, top.weights, n)
        net.publish(0.0, x0)
        cmd = ctrl(x0, net.deliver(0.0).stacked)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert top.n_channels == 2 * (n - 1) + 1  # 2 per ring link (n - 1 links) + the leader's
    assert lo == pytest.approx(-(2 + np.sqrt(5)), rel=1e-6) and -1e-7 < hi < 0
    assert cmd.u.shape == (n, 4) and np.all(np.isfinite(cmd.u))
    assert peak < n * n * 8 / 20, f"peak {peak / 2**20:.1f} MiB"  # N^2 doubles: 3 GB; measured about 48 MiB


def test_topology_pickles_with_its_cache():
    """Scans send topologies to worker processes: the edge list and cached eigenvalues travel."""
    import pickle

    top = T.ring(T.EIG_DENSE_MAX_AGENTS + 10)
    ext = top.extreme_eigenvalues()
    back = pickle.loads(pickle.dumps(top))
    assert back.name == top.name and back.extreme_eigenvalues() == ext
    np.testing.assert_array_equal(back.receivers, top.receivers)
    np.testing.assert_array_equal(back.weights, top.weights)
