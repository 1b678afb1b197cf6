import numpy as np
import pytest

from mjquad.network import topology as T
from mjquad.core.errors import ConfigError, TopologyError


def test_case_e_L_matches_4_6_by_hand():
    # followers 2-3, 3-4, 2-4; the leader sends to 2 (agent numbers as in the thesis)
    L = T.case("e").thesis_L
    np.testing.assert_array_equal(L, [[-3, 1, 1], [1, -2, 1], [1, 1, -2]])


def test_L_is_negative_definite_for_every_case_and_rings():
    for name in [*T.CATALOG_CASES, *(f"ring:{n}" for n in range(3, 11))]:
        top = T.resolve(name)
        assert top.followers_undirected
        lam = top.eigenvalues()
        assert np.all(lam < 0), name
        np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(top.thesis_L)), lam)


def test_ring_structure():
    r = T.ring(6)
    a = r.adjacency
    assert a[:, 0].tolist() == [0, 1, 0, 0, 0, 0]  # the leader sends to agent 2 only
    assert np.array_equal(a[1:, 1:], a[1:, 1:].T) and a[1:, 1:].sum(axis=1).tolist() == [2] * 5
    np.testing.assert_array_equal(T.ring(4).adjacency, T.case("e").adjacency)


def test_channels_sorted_by_receiver():
    top = T.case("f")
    assert np.all(np.diff(top.receivers) >= 0)
    assert top.n_channels == 8 and set(zip(top.receivers, top.senders)) >= {(1, 0), (2, 0)}


def test_unreachable_follower_is_named():
    a = np.zeros((5, 5))
    a[1, 0] = a[2, 1] = 1  # agents 4 and 5 hear nobody
    with pytest.raises(TopologyError, match=r"agent\(s\) 4, 5"):
        T.from_adjacency(a)


@pytest.mark.parametrize(
    "text,needle",
    [
        ("0 0\n1 0\n0 1\n", "square"),
        ("0 0 0\n1 1 0\n0 1 0\n", "self-loop"),
        ("0 1 0\n1 0 0\n0 1 0\n", r"leader \(agent 1\) receives"),
        ("0 0 0\n1 0 x\n0 1 0\n", "line 2"),
        ("", "empty"),
    ],
)
def test_adjacency_file_errors(tmp_path, text, needle):
    p = tmp_path / "a.txt"
    p.write_text(text)
    with pytest.raises((ConfigError, TopologyError), match=needle):
        T.load_adjacency_file(p)


def test_adjacency_file_with_commas_and_comments(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("# leader first\n0,0,0\n1,0,1\n0,1,0  # agent 3\n")
    top = T.resolve(str(p))
    assert top.n_agents == 3 and top.n_channels == 3


def test_unknown_names():
    with pytest.raises(ConfigError, match="ring:N"):
        T.resolve("zz")
    with pytest.raises(ConfigError, match="ring:2"):
        T.resolve("ring:2")
