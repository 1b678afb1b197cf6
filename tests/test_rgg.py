"""rgg:N:R, the geometric graph on the sphere-5.6 layout: links exactly the pairs within R."""

import dataclasses
import itertools

import numpy as np
import pytest

from mjquad.core.errors import ConfigError, TopologyError
from mjquad.network import topology
from mjquad.scenario.schema import InitialConfig


def _pairs(t):
    return {(int(r), int(s)) for r, s in zip(t.receivers, t.senders)}


@pytest.mark.parametrize("n, radius", [(12, 6.0), (40, 3.5), (9, 15.0)])
def test_rgg_links_exactly_the_followers_within_r(n, radius):
    t = topology.resolve(f"rgg:{n}:{radius}")
    pos = topology.sphere_layout(n)
    want = set()
    for i, j in itertools.permutations(range(1, n), 2):
        if np.linalg.norm(pos[i] - pos[j]) <= radius:
            want.add((i, j))
    leader = {i for i in range(1, n) if np.linalg.norm(pos[i]) <= radius} or {1}
    want |= {(i, 0) for i in leader}
    assert _pairs(t) == want
    assert t.followers_undirected
    assert t.name == f"rgg:{n}:{radius:g}"


def test_rgg_layout_is_the_scenarios_sphere_preset():
    for n in (5, 64, 1024):
        pos, _ = InitialConfig(preset="sphere-5.6").arrays(n)
        np.testing.assert_array_equal(topology.sphere_layout(n), pos)


def test_rgg_leader_reaches_one_follower_when_none_is_within_r():
    t = topology.resolve("rgg:64:3")  # every follower is 10 sqrt 2 m from the leader
    assert _pairs(t) >= {(1, 0)} and sum(1 for r, s in _pairs(t) if s == 0) == 1


def test_rgg_edges_grow_linearly_at_a_fixed_neighbour_count():
    from mjquad.bench.scale import rgg_radius

    e = [topology.resolve(f"rgg:{n}:{rgg_radius(n):.6g}").n_channels for n in (64, 256, 1024)]
    per_vehicle = np.array(e) / np.array([64, 256, 1024])
    assert np.ptp(per_vehicle) < 0.1 and 3.5 < per_vehicle.mean() < 4.5


def test_rgg_is_deterministic():
    a, b = topology.resolve("rgg:300:0.8"), topology.resolve("rgg:300:0.8")
    np.testing.assert_array_equal(a.receivers, b.receivers)
    np.testing.assert_array_equal(a.senders, b.senders)


@pytest.mark.parametrize("spec", ["rgg:10", "rgg:x:1", "rgg:10:-1", "rgg:10:nan", "rgg:1:5", "rgg:10:1:2"])
def test_rgg_bad_specs_are_one_line_config_errors(spec):
    with pytest.raises(ConfigError) as e:
        topology.resolve(spec)
    assert "\n" not in str(e.value) and "rgg" in str(e.value)


def test_rgg_with_followers_out_of_reach_is_refused():
    with pytest.raises(TopologyError, match="does not reach"):
        topology.resolve("rgg:64:0.5")


def test_a_scenario_file_names_an_rgg_topology(tmp_path):
    """``topology = "rgg:N:R"`` in a TOML file is the catalog's graph, not a path beside the file."""
    from mjquad.scenario import config
    from mjquad.sim import loop

    sc = dataclasses.replace(config.preset("thesis-ring6"), topology="rgg:12:6.5")
    (tmp_path / "s.toml").write_text(config.to_toml(sc))
    back = config.load_toml(tmp_path / "s.toml")
    assert back.topology == "rgg:12:6.5" and back == sc
    assert loop.resolve(back).topology.n_agents == 12
