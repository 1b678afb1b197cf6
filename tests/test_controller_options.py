"""The thesis law's options (control/options.py): leader station-keeping and PI consensus, read
from a [controller] table; with every option off, the thesis law."""

import dataclasses
import tomllib

import numpy as np
import pytest

from mjquad.control.gains import L2_THESIS, L4_THESIS
from mjquad.control.options import LawTerms, ThesisOptions, station_gains
from mjquad.control.thesis import ThesisController
from mjquad.core.errors import ConfigError
from mjquad.scenario.config import preset
from mjquad.scenario.overrides import override, override_assignments
from mjquad.scenario.presets import REALISTIC_PI_OPTIONS
from mjquad.scenario.schema import FlightStackConfig
from mjquad.scenario.toml import from_dict, to_toml
from mjquad.sim import loop

PI = {"controller.station_pole": 1.0, "controller.station_integral": [0.2, 1.0],
      "controller.integral_gain": [0.1, 0.1]}


@pytest.mark.parametrize("pole", [0.3, 1.0, 2.5])
def test_station_gains_move_the_zero_pole_and_keep_the_others(pole):
    for local, others in ((L2_THESIS, [-1.0]), (L4_THESIS, [-1.0, -2.0, -3.0])):
        law = station_gains(local, pole)
        poles = np.sort(np.roots(np.concatenate([[1.0], -law[::-1]])).real)
        assert poles == pytest.approx(np.sort([-pole, *others]), abs=1e-9)


def test_station_term_and_the_integral_clamp():
    opts = ThesisOptions(station_pole=1.0, station_integral=(0.2, 1.0), integral_gain=(0.1, 0.1),
                         integral_limit=(3.0, 100.0), integral_band=0.5)
    station = np.array([1.0, 2.0, 3.0])
    terms = LawTerms(opts, L2_THESIS, L4_THESIS, 3, 0.01, station)
    s = np.zeros((3, 10))
    s[0, [2, 6, 0]] = station + [0.1, -0.2, 0.4]  # the leader 0.1 m east, 0.2 m south, 0.4 m above its station
    net = np.zeros((3, 10))
    net[1, [0, 6, 2]] = [2.0, 0.0, -0.3]  # follower 1: 2 m consensus error on z (clipped to 0.5), -0.3 m on x
    out = terms(s, s, net)
    # the leader: its new position gains minus the thesis's zero ones, and ki * (error dt)
    gz, gx = station_gains(L2_THESIS, 1.0)[0], station_gains(L4_THESIS, 1.0)[0]
    assert out[0] == pytest.approx([gz * 0.4 - 0.2 * 0.4 * 0.01, gx * -0.2 - 1.0 * -0.2 * 0.01,
                                    gx * 0.1 - 1.0 * 0.1 * 0.01], rel=1e-12)
    assert out[1] == pytest.approx([-0.1 * 0.5 * 0.01, 0.0, -0.1 * -0.3 * 0.01], rel=1e-12)
    assert not out[2].any()
    for _ in range(100_000):  # a persistent error: the integral term stops at the limit
        out = terms(s, s, net)
    assert out[1, 0] == pytest.approx(-3.0, rel=1e-12)  # z: 0.5 m clipped, summed past the cap 3 / 0.1
    assert out[1, 2] == pytest.approx(0.1 * 0.3 * 0.01 * 100_001, rel=1e-9)  # x: below its cap 100 / 0.1


def test_options_off_are_the_thesis_scenario_and_file():
    sc = preset("thesis-f")
    same = override(sc, {"controller.station_pole": 0.0, "controller.integral_gain": [0.0, 0.0]})
    assert same == sc and same.controller_options == () and to_toml(same) == to_toml(sc)
    assert "[controller]" not in to_toml(sc) and 'controller = "thesis"' in to_toml(sc)
    ctrl = loop.make_controller(loop.resolve(sc))
    assert ctrl.terms is None  # the thesis law: no options' terms built


def test_a_controller_table_round_trips_and_merges():
    sc = override(preset("thesis-f"), PI)
    assert dict(sc.controller_options) == {"station_pole": 1.0, "station_integral": (0.2, 1.0),
                                           "integral_gain": (0.1, 0.1)}
    text = to_toml(sc)
    assert "[controller]" in text and 'name = "thesis"' in text
    assert from_dict(tomllib.loads(text)) == sc
    more = override_assignments(sc, ["controller.integral_band=0.2"])  # one key changes, the rest stay
    assert dict(more.controller_options)["integral_band"] == 0.2
    assert dict(more.controller_options)["station_pole"] == 1.0
    other = override_assignments(sc, ["controller=predictor"])  # another law: its options anew
    assert other.controller == "predictor" and other.controller_options == ()


def test_an_unstable_leader_integral_is_refused():
    with pytest.raises(ConfigError, match=r"controller.station_integral = \[1.0, 0.0\]: the leader's z chain"):
        loop.make_controller(loop.resolve(override(preset("thesis-f"), {
            "controller.station_pole": 0.5, "controller.station_integral": [1.0, 0.0]})))


def test_the_compiled_tick_flies_the_options():
    sc = override(dataclasses.replace(preset("thesis-f"), duration=1.0), PI)
    assert loop._Loop(loop.resolve(sc), None).fused.python is None  # compiled (tests/test_kernel.py: against uncompiled)


def _leader_sag(sc, seconds):
    r = loop.run(dataclasses.replace(sc, duration=seconds))
    assert r.status == "completed", r.reason
    return r.states[-1, 0, 0:3] - r.states[0, 0, 0:3]


def test_station_keeping_holds_a_heavier_leader_that_the_thesis_law_lets_sink():
    """Force balance: 5 % more mass than the law assumes is a 0.49 m/s^2 deficit on the z chain.
    The thesis's leader (no position feedback, zd damping 1/s) sinks at 0.49 m/s; with
    station-keeping and its integral it returns to its station."""
    sc = dataclasses.replace(preset("thesis-f"), mismatch=dataclasses.replace(preset("thesis-f").mismatch, mass=0.05))
    d = 9.8 * (1.0 / 1.05 - 1.0)  # z'' = u1 / 1.05 - g with the law's u1 = g at hover: -0.467 m/s^2
    sag = d * (3.0 - (1.0 - np.exp(-3.0)))  # z'' = -z' + d from rest, after 3 s (before the floor)
    thesis = _leader_sag(sc, 3.0)
    assert thesis[2] == pytest.approx(sag, rel=0.05), (thesis, sag)
    held = _leader_sag(override(sc, PI), 12.0)
    assert abs(held[2]) < 0.05, held


def test_the_observers_estimate_a_constant_force_and_torque():
    """Open loop (no input applied): z' grows as d_z t, x' as d_x t at zero tilt, the tilt rate v'
    as d_v t. The extended-state observers (double pole -w) recover each constant."""
    opts = ThesisOptions(disturbance_bandwidth=(2.0, 6.0))
    dt = 1e-3
    terms = LawTerms(opts, L2_THESIS, L4_THESIS, 2, dt, np.zeros(3))
    d_z, d_x, d_v = -0.467, 0.3, 4.9  # m/s^2, m/s^2, m/s^4
    for k in range(10_001):
        t = k * dt
        s = np.zeros((2, 10))
        s[:, 1], s[:, 3], s[:, 5] = d_z * t, d_x * t, d_v * t  # zd, xd, vd
        out = terms(s, s, np.zeros((2, 10)))
        terms.applied(np.zeros((2, 3)))
    assert terms.force[:, 0] == pytest.approx(d_z, abs=1e-3)
    assert terms.force[:, 2] == pytest.approx(d_x, abs=1e-3)
    assert terms.torque[:, 1] == pytest.approx(d_v, abs=1e-3)
    # cancelled: -d_z on z; on x the tilt that balances d_x (l_v d_x) less d_v
    assert out[:, 0] == pytest.approx(-terms.force[:, 0], rel=1e-12)
    assert out[:, 2] == pytest.approx(L4_THESIS[2] * terms.force[:, 2] - terms.torque[:, 1], rel=1e-12)


@pytest.mark.slow  # 150 s of realistic flight, about 2 minutes
def test_the_realistic_pi_preset_holds_a_heavier_offset_fleet_where_the_thesis_law_loses_it():
    """thesis-f-realistic-pi's vehicles, the law with REALISTIC_PI_OPTIONS (no stack), with a 5 % mass error and a 5 mm centre-of-mass offset on top: the
    leader stays at its station and the formation forms (the turbulence keeps it tens of cm from
    its slots); the thesis law, the options off, loses the leader (it drifts at metres a second)."""
    from mjquad.core import metrics

    base = dataclasses.replace(preset("thesis-f-realistic-pi"), flight_stack=FlightStackConfig(),
                               controller_options=REALISTIC_PI_OPTIONS)
    sc = dataclasses.replace(base, mismatch=dataclasses.replace(base.mismatch, mass=0.05, com_offset=(0.005, 0.0, 0.0)))
    r = loop.run(sc)
    assert r.status == "completed", r.reason
    err = metrics.consensus_error(r.states, r.meta["formation"])
    last = r.times >= r.times[-1] - 30.0
    station = np.linalg.norm(r.states[last, 0, 0:3] - r.states[0, 0, 0:3], axis=-1)
    assert station.max() < 0.3 and err[last].max() < 0.6, (station.max(), err[last].max())
    thesis = loop.run(dataclasses.replace(sc, controller_options=(), duration=30.0))  # lost well before 30 s
    drift = np.linalg.norm(thesis.states[-1, 0, 0:3] - thesis.states[0, 0, 0:3])
    assert drift > 50.0 or thesis.status == "diverged", (thesis.status, drift)


def test_a_user_controller_reads_its_own_options_from_the_controller_table():
    """A registered factory with an ``Options`` dataclass gets the [controller] table's keys,
    checked against it (the seam delay and loss models have through ``params``)."""
    from mjquad.control.registry import CONTROLLERS
    from mjquad.control.thesis import ThesisController

    @dataclasses.dataclass(frozen=True)
    class Opts:
        stiffness: float = dataclasses.field(default=1.0, metadata={"doc": "how stiff", "unit": "1/s^2"})

    class Stiff(ThesisController):
        Options = Opts

        def __init__(self, ctx):
            super().__init__(dataclasses.replace(ctx, options=None))
            self.stiffness = ctx.options.stiffness

    CONTROLLERS.register("test-stiff", Stiff)
    try:
        sc = override(preset("thesis-f"), {"controller.name": "test-stiff", "controller.stiffness": 3.5})
        assert sc.controller == "test-stiff" and sc.controller_options == (("stiffness", 3.5),)
        assert from_dict(tomllib.loads(to_toml(sc))) == sc
        assert loop.make_controller(loop.resolve(sc)).stiffness == 3.5
        with pytest.raises(ConfigError, match="controller.station_pole: not an option of the test-stiff controller"):
            dataclasses.replace(sc, controller_options=(("station_pole", 1.0),))
    finally:
        CONTROLLERS.unregister("test-stiff")


def test_options_go_to_a_controller_that_takes_them_and_are_refused_by_one_that_does_not():
    sc = override(preset("thesis-f"), PI)
    setup = loop.resolve(sc)
    assert loop.make_controller(setup, "predictor").terms is not None  # the predictor takes the thesis options
    assert loop.make_controller(setup, ThesisController).terms is not None
    with pytest.raises(ConfigError, match=r"lambda_law': the scenario's \[controller\] options \(integral_gain"):
        def lambda_law(ctx):
            return ThesisController(ctx)
        loop.make_controller(setup, lambda_law)
    assert loop.make_controller(loop.resolve(preset("thesis-f")), lambda_law).terms is None  # no options: as before


def test_observers_are_refused_where_they_would_cancel_another_correction():
    sc = override(preset("rendezvous-avoid"), {"controller.disturbance_bandwidth": [2.0, 6.0]})
    with pytest.raises(ConfigError, match="controller.disturbance_bandwidth: with safety.mode on"):
        loop.run(dataclasses.replace(sc, controller="predictor", duration=0.1))
    assert loop.run(dataclasses.replace(sc, duration=0.1)).status == "completed"  # the thesis law's fast path


def test_inactive_options_fly_the_compiled_tick():
    sc = override(preset("thesis-f"), {"controller.integral_band": 0.2})  # changes nothing while no integral is on
    assert sc.controller_options
    assert loop.make_controller(loop.resolve(sc)).terms is None
