"""User delay and loss models registered by name, run through TOML and sim.run; key-path
overrides (scenario.config.override) and the registries' names in the scenario's checks."""

import dataclasses

import numpy as np
import pytest

from mjquad.core.errors import ConfigError, require_nonnegative, require_positive
from mjquad.network.delays import DELAY_MODELS, DelayModel, param
from mjquad.network.loss import LOSS_MODELS, LossModel
from mjquad.scenario import config as S


@dataclasses.dataclass(frozen=True)
class TwoLevelDelay(DelayModel):
    """``low`` in even periods, ``high`` in odd ones, on every channel [s]."""

    low: float = param(0.05, "delay in the even periods", "s")
    high: float = param(0.3, "delay in the odd periods", "s")
    period: float = param(0.5, "switching period", "s")

    def __post_init__(self):
        require_nonnegative("network.delay.low", self.low, "s")
        require_nonnegative("network.delay.high", self.high, "s")
        require_positive("network.delay.period", self.period, "s")

    @property
    def nominal(self) -> float:
        return float(self.low)

    @property
    def max_delay(self) -> float:
        return float(max(self.low, self.high))

    def value(self, t: float) -> float:
        return self.high if int(np.floor(t / self.period)) % 2 else self.low

    def sampler(self, n_channels, rng):
        return lambda t: np.full(n_channels, self.value(t))


@dataclasses.dataclass(frozen=True)
class EveryOtherLoss(LossModel):
    """Loses every ``k``-th message round on every channel."""

    k: int = 2

    def sampler(self, n_channels, rng):
        count = [0]

        def lost():
            count[0] += 1
            return np.full(n_channels, count[0] % self.k == 0)

        return lost


@pytest.fixture
def plugins():
    DELAY_MODELS.register("two-level", TwoLevelDelay)
    LOSS_MODELS.register("every-other", EveryOtherLoss)
    yield
    DELAY_MODELS.unregister("two-level")
    LOSS_MODELS.unregister("every-other")


TOML = """base = "thesis-f"
duration = 2.0
[network.delay]
model = "two-level"
low = 0.05
high = 0.3
period = 0.5
"""


def test_user_delay_model_from_toml_runs_and_its_delays_are_recorded(plugins, tmp_path):
    from mjquad.sim import loop as sim

    path = tmp_path / "two.toml"
    path.write_text(TOML)
    sc = S.load_toml(path)
    assert sc.network.delay.params == (("high", 0.3), ("low", 0.05), ("period", 0.5))
    back = tmp_path / "back.toml"
    back.write_text(S.to_toml(sc))
    assert S.load_toml(back) == sc
    assert "high = 0.3  # delay in the odd periods [s]" in S.to_toml(sc)

    r = sim.run(sc)
    model = TwoLevelDelay(0.05, 0.3, 0.5)
    want = np.array([model.value(t) for t in r.times])
    delays = r.extra["delays"]
    assert delays.shape == (r.times.size, S.build_topology("f").n_channels)
    np.testing.assert_array_equal(delays, np.repeat(want[:, None], delays.shape[1], axis=1))
    assert {0.05, 0.3} == set(np.unique(delays))
    plain = sim.run(dataclasses.replace(sc, network=S.preset("thesis-f").network))
    assert np.abs(r.states[-1] - plain.states[-1]).max() > 1e-3  # the delays changed the flight


def test_user_model_through_override_and_its_one_line_errors(plugins):
    base = S.preset("thesis-f")
    sc = S.override(base, {"network.delay.model": "two-level", "network.delay.high": 0.4})
    assert dict(sc.network.delay.params) == {"low": 0.05, "high": 0.4, "period": 0.5}  # defaults filled
    assert S.override(sc, {"network.delay.low": 0.1}).network.delay.build() == TwoLevelDelay(0.1, 0.4, 0.5)
    back_to_constant = S.override(sc, {"network.delay.model": "constant"})
    assert back_to_constant.network.delay == base.network.delay  # the model's own keys go with it
    cases = [
        ({"network.delay.period": 1.0}, "network.delay.period: unknown key"),  # constant takes no period
        ({"network.delay.model": "two-level", "network.delay.period": 0.0}, "network.delay.period = 0.0"),
        ({"network.delay.model": "two-level", "network.delay.high": "lots"}, "network.delay.high = 'lots'"),
        ({"network.delay.model": "three-level"}, "network.delay.model = 'three-level': expected one of"),
    ]
    for changes, needle in cases:
        with pytest.raises(ConfigError, match=needle) as exc:
            S.override(base, changes)
        assert "\n" not in str(exc.value)
    with pytest.raises(ConfigError, match="not a parameter of the two-level model"):
        S.DelayConfig(model="two-level", params={"width": 1.0})


def test_user_model_names_are_choices_of_the_scenario_and_the_cli(plugins):
    from mjquad.cli import app as cli

    assert "two-level" in S.key_spec(S.preset("thesis-f"), "network.delay.model").names()
    args = cli.build_parser().parse_args(["run", "thesis-f", "--delay-model", "two-level"])
    assert args.delay_model == "two-level"


def test_user_loss_model_runs(plugins):
    from mjquad.sim import loop as sim

    sc = S.override(S.preset("thesis-f"), {"duration": 1.0, "network.semantics": "packet",
                                          "network.loss.model": "every-other", "network.loss.k": 3})
    assert sc.network.loss.build() == EveryOtherLoss(3)
    r = sim.run(sc)
    assert np.all(r.channels["dropped"] > 0)


def test_override_is_validated_like_a_file():
    base = S.preset("thesis-f")
    assert S.override(base, {"network.delay.tau": 0.7}) == base.with_delay(0.7)
    sc = S.override(base, {"duration": 5, "fleet.torque_map": "thesis", "seed": 3,
                           "initial.positions": [[0, 0, 0], [1, 0, 1], [0, 1, 1], [0, -1, 1]]})
    assert sc.duration == 5.0 and isinstance(sc.duration, float) and sc.fleet.torque_map == "thesis"
    assert sc.initial.preset is None and sc.initial.positions[3] == (0.0, -1.0, 1.0) and sc.seed == 3
    ring = S.override(base, {"topology": "ring:6", "initial.preset": "sphere-5.6", "gains": "thesis-ring6-0.3"})
    assert ring.topology == "ring:6" and S.build_topology(ring.topology).n_agents == 6
    inline = S.override(base, {"topology.agents": 4, "topology.edges": [[1, 0], [2, 1], [3, 2]]})
    assert isinstance(inline.topology, S.GraphConfig) and inline.topology.adjacency[3][2] == 1.0
    for changes, needle in [
        ({"network.delay.taux": 1}, r"network.delay.taux: unknown key; the table \[network.delay\] has model, tau"),
        ({"durration": 1}, "durration: unknown key; the top level has name, topology"),
        ({"duration.x": 1}, "duration is a value, not a table"),
        ({"duration": -1}, "duration = -1"),
        ({"fleet.actuator_limits": "yes"}, "fleet.actuator_limits = 'yes': expected true or false"),
        ({"controller": "nope"}, "controller = 'nope': expected one of thesis"),
        ({"fleet.vehicle": "crazyflie"}, "fleet.vehicle = 'crazyflie': expected one of hummingbird"),
        ({"plant": "bullet"}, "plant = 'bullet': expected one of mujoco, reference"),
        ({"base": "thesis-e"}, "base: unknown key"),
    ]:
        with pytest.raises(ConfigError, match=needle):
            S.override(base, changes)


def test_new_fields_default_and_round_trip(tmp_path):
    sc = S.preset("thesis-f")
    assert sc.controller == "thesis" and sc.fleet.vehicle == "hummingbird"
    text = S.to_toml(sc)
    assert 'controller = "thesis"' in text and 'vehicle = "hummingbird"' in text
    path = tmp_path / "c.toml"
    path.write_text('base = "thesis-f"\ncontroller = "pid"\n')
    with pytest.raises(ConfigError, match="controller = 'pid': expected one of"):
        S.load_toml(path)


def test_parse_assignment_reads_toml_values_and_bare_strings():
    sc = S.preset("thesis-f")
    assert S.parse_assignment("network.delay.tau=0.7", sc) == ("network.delay.tau", 0.7)
    assert S.parse_assignment("initial.positions=[[0,0,0],[1,0,1]]", sc) == ("initial.positions", [[0, 0, 0], [1, 0, 1]])
    assert S.parse_assignment("fleet.torque_map=thesis", sc) == ("fleet.torque_map", "thesis")
    assert S.parse_assignment("name=2024", sc) == ("name", "2024")  # a string key keeps its text
    assert S.parse_assignment("fleet.actuator_limits=true", sc) == ("fleet.actuator_limits", True)
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        S.parse_assignment("duration", sc)


def test_override_takes_a_whole_table_and_config_objects():
    base = S.preset("thesis-f")
    sc = S.override(base, {"network.delay": {"model": "sine", "tau": 0.1, "bound": (0.01)}})
    assert sc.network.delay == S.DelayConfig(model="sine", tau=0.1, bound=0.01)
    graph = S.GraphConfig.from_edges(4, [[1, 0], [2, 0], [3, 0]], name="star")
    assert S.override(base, {"topology": graph}).topology is graph


@dataclasses.dataclass(frozen=True)
class TableDelay(DelayModel):
    """One constant delay [s] read from the first line of a text file ``table``."""

    table: str = param(doc="text file whose first line is the delay [s]", file=True)

    @property
    def nominal(self) -> float:
        with open(self.table, encoding="utf-8") as f:
            return float(f.readline())

    @property
    def max_delay(self) -> float:
        return self.nominal

    def sampler(self, n_channels, rng):
        value = np.full(n_channels, self.nominal)
        return lambda t: value


def test_a_user_models_file_parameter_is_relative_to_the_file_and_copied_into_the_result(tmp_path):
    from mjquad.cli import run as run_mod

    DELAY_MODELS.register("table", TableDelay)
    try:
        (tmp_path / "d.txt").write_text("0.2\n")
        (tmp_path / "s.toml").write_text('base = "thesis-f"\nduration = 0.5\n[network.delay]\nmodel = "table"\n'
                                         'table = "d.txt"\n')
        sc = S.load_toml(tmp_path / "s.toml")
        assert dict(sc.network.delay.params)["table"] == str(tmp_path / "d.txt")
        out = tmp_path / "out"
        result = run_mod.execute(sc, out, force=False, progress=False)
        assert np.all(result.extra["delays"] == 0.2)
        assert (out / "inputs" / "d.txt").read_text() == "0.2\n"
        assert 'table = "inputs/d.txt"' in (out / "scenario.toml").read_text()
        assert dict(S.load_toml(out / "scenario.toml").network.delay.params)["table"] == str(out / "inputs" / "d.txt")
    finally:
        DELAY_MODELS.unregister("table")
