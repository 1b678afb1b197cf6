"""The plug-in seams: controllers, plants and vehicles by name and from Python."""

import dataclasses

import numpy as np
import pytest

from mjquad.control.protocol import ControllerContext, Wrench
from mjquad.control.registry import CONTROLLERS
from mjquad.control.thesis import ThesisController
from mjquad.control.torque import body_torque
from mjquad.core.errors import ConfigError
from mjquad.core.rotation import body_rate_to_euler_rate
from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim
from mjquad.vehicles import fleet
from mjquad.vehicles.plant import Plant, PlantContext
from mjquad.vehicles.registry import PLANTS, VEHICLES


def test_builtins_are_registered_and_unknown_names_are_one_line_errors():
    assert {"thesis", "predictor"} <= set(CONTROLLERS)
    assert {"mujoco", "reference"} <= set(PLANTS)
    assert "hummingbird" in VEHICLES
    for reg, key in ((CONTROLLERS, "controller"), (PLANTS, "plant"), (VEHICLES, "fleet.vehicle")):
        with pytest.raises(ConfigError) as e:
            reg.get("nope")
        assert str(e.value).startswith(f"{key} = 'nope'") and "\n" not in str(e.value)


def test_vehicle_spec_figures_are_the_compiled_fleet_s():
    spec = VEHICLES.get("hummingbird")
    fl = fleet.build(fleet.FleetSpec(positions=[[0, 0, 0], [1, 0, 0]], vehicle="hummingbird"))
    np.testing.assert_array_equal(fl.mass, spec.mass)  # the very doubles the controller uses
    np.testing.assert_array_equal(fl.inertia, np.tile(spec.inertia, (2, 1)))
    assert spec.radius == pytest.approx(0.17 + 0.10)  # arm + rotor radius of hummingbird.xml
    assert spec.actuator_ranges[0] == pytest.approx([0.0, 24.0128])


# --------------------------------------------------------------------------- a user's controller
class NeighbourPD:
    """A user's law: a plain PD of each vehicle to its neighbours' delayed mean position (which
    reaches the leader through the graph), cascaded onto attitude, through the public torque map."""

    def __init__(self, ctx: ControllerContext):
        topo, self.ctx = ctx.topology, ctx
        self.mix = np.zeros((topo.n_agents, topo.n_channels))  # channel rows -> receivers' mean
        self.mix[topo.receivers, np.arange(topo.n_channels)] = topo.weights
        self.mix /= np.maximum(self.mix.sum(axis=1, keepdims=True), 1e-300)
        self.alone = self.mix.sum(axis=1) == 0  # hears nobody (the leader): holds its own position

    def __call__(self, t, state, delivery, body_rates):
        target = np.where(self.alone[:, None], state[:, 0:3], self.mix @ delivery.neighbours[:, 0:3])
        acc = np.clip(0.3 * (target - state[:, 0:3]) - 1.0 * state[:, 6:9], -1.5, 1.5)  # m/s^2
        f = acc + [0.0, 0.0, self.ctx.gravity]
        c, s = np.cos(state[:, 5]), np.sin(state[:, 5])  # into the yaw frame
        fx, fy = c * f[:, 0] + s * f[:, 1], -s * f[:, 0] + c * f[:, 1]
        roll, pitch = np.arcsin(-fy / np.linalg.norm(f, axis=1)), np.arctan2(fx, f[:, 2])
        att = np.stack([state[:, 3] - roll, state[:, 4] - pitch, state[:, 5]], axis=1)
        eta_dd = -25.0 * att - 10.0 * state[:, 9:12]
        torques = body_torque(state[:, 3:6], state[:, 9:12], eta_dd, body_rates, self.ctx.inertia, "exact")
        return Wrench.of(self.ctx.mass * np.linalg.norm(f, axis=1), torques)


@pytest.fixture
def neighbour_pd():
    CONTROLLERS.register("test-neighbour-pd", NeighbourPD, replace=True)
    yield "test-neighbour-pd"
    CONTROLLERS.unregister("test-neighbour-pd")


@pytest.mark.slow  # 60 s of thesis-f, the user's controller between the compiled halves
def test_user_controller_by_name_flies_thesis_f_through_the_delayed_network(neighbour_pd):
    sc = dataclasses.replace(scenario.preset("thesis-f"), duration=60.0)
    r = sim.run(dataclasses.replace(sc, controller=neighbour_pd))  # by name, from the scenario
    assert r.status == "completed", r.reason
    assert r.meta["controller"] == neighbour_pd
    assert np.isnan(r.inputs).all()  # no thesis inputs from this law
    start = np.linalg.norm(r.states[0, 1:, 0:3] - r.states[0, 0, 0:3], axis=1).max()
    end = np.linalg.norm(r.states[-1, 1:, 0:3] - r.states[-1, 0, 0:3], axis=1).max()
    assert end < 0.05 * start  # every follower closes in on the leader (over the graph, delayed)
    assert np.abs(r.states[:, :, 3:5]).max() < np.radians(30)  # bounded attitude throughout


def test_sim_run_takes_a_factory_or_a_ready_controller_object():
    sc = dataclasses.replace(scenario.preset("thesis-f"), duration=1.0)
    by_name = sim.run(sc)
    by_factory = sim.run(sc, controller=ThesisController)
    ready = ThesisController(sim.controller_context(sim.resolve(sc)))
    by_object = sim.run(sc, controller=ready)
    for r in (by_factory, by_object):
        assert r.states.tobytes() == by_name.states.tobytes()
        assert r.actuators.tobytes() == by_name.actuators.tobytes()


def test_thesis_controller_called_directly_returns_the_wrench_the_sim_applied():
    sc = dataclasses.replace(scenario.preset("thesis-f"), duration=2.0)
    calls = []

    def spy_factory(ctx):
        inner = ThesisController(ctx)

        def spy(t, state, delivery, body_rates):
            w = inner(t, state, delivery, body_rates)
            calls.append((t, state.copy(), dataclasses.replace(delivery, stacked=delivery.stacked.copy()),
                          body_rates.copy(), w.actuators.copy()))
            return w

        return spy

    r = sim.run(sc, controller=spy_factory)
    direct = ThesisController(sim.controller_context(sim.resolve(sc)))
    per_record = sc.controls_per_record
    for k, (t, s, d, nu, applied) in enumerate(calls):
        w = direct(t, s, d, nu)
        assert np.array_equal(w.actuators, applied)  # residual 0
        if k % per_record == 0:
            assert np.array_equal(r.actuators[k // per_record], w.actuators)
            assert np.array_equal(r.inputs[k // per_record], w.u)
    # thrust m u1 and the torque map of the recorded inputs, recomputed from the recorded states
    u, s = r.inputs[-1], r.states[-1]
    nu_err = body_rate_to_euler_rate(s[:, 3:6], calls[-1][3]) - s[:, 9:12]
    assert np.abs(nu_err).max() < 1e-12
    assert np.array_equal(r.actuators[-1, :, 0], VEHICLES.get("hummingbird").mass * u[:, 0])


# --------------------------------------------------------------------------- plants
def _context(n=3):
    pos = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 1.0], [0.0, -3.0, 2.0]])[:n]
    eul = np.zeros((n, 3))
    s0 = np.zeros((n, 12))
    s0[:, 0:3] = pos
    return PlantContext(VEHICLES.get("hummingbird"), pos, eul, s0, 9.8, 0.001)


@pytest.mark.parametrize("name", ["mujoco", "reference"])
def test_plant_protocol_conformance(name):
    ctx = _context()
    p = PLANTS.get(name)(ctx)
    assert isinstance(p, Plant) and p.name == name and p.n_agents == 3
    np.testing.assert_allclose(p.state(), ctx.state0, atol=1e-12)
    assert p.body_rates().shape == (3, 3)
    m, g = ctx.vehicle.mass, ctx.gravity
    p.apply(np.full(3, m * g), np.zeros((3, 3)))  # hover wrench
    p.step(500)
    np.testing.assert_allclose(p.state(), ctx.state0, atol=1e-9)  # hovers in place for 0.5 s
    s = ctx.state0[1].copy()
    s[3:6], s[9:12] = [0.1, -0.2, 0.3], [0.01, 0.02, -0.03]
    p.set_agent_state(1, s)
    np.testing.assert_allclose(p.state()[1], s, atol=1e-12)
    assert p.problem() == ""


def test_mujoco_and_reference_plants_agree_under_the_same_wrench():
    ctx = _context()
    plants = [PLANTS.get(n)(ctx) for n in ("mujoco", "reference")]
    rng = np.random.default_rng(0)
    m, g = ctx.vehicle.mass, ctx.gravity
    for _ in range(50):  # 0.5 s of random small wrenches, each held for one 10 ms control period
        thrust, torque = m * g * (1 + 0.05 * rng.normal(size=3)), 1e-3 * rng.normal(size=(3, 3))
        for p in plants:
            s = p.state()
            p.apply(thrust, body_torque(s[:, 3:6], s[:, 9:12], np.zeros((3, 3)), p.body_rates(), ctx.vehicle.inertia,
                                        "exact") + torque)
            p.step(10)
    gap = np.abs(plants[0].state() - plants[1].state())
    assert gap[:, 0:6].max() < 1e-3, gap.max()  # m, rad: held torque vs held eta_dd over 10 ms


def test_a_registered_vehicle_flies_by_name_with_its_own_compiled_mass(tmp_path):
    """A heavier twin of the Hummingbird: the controller takes its nominal mass and inertia from
    the spec, so the feedback-linearised closed loop -- hence the trajectory -- is unchanged."""
    from mjquad.vehicles import names
    from mjquad.vehicles.spec import VehicleSpec

    xml = names.VEHICLE_XML.read_text().replace('mass="0.716" diaginertia="0.007 0.007 0.012"',
                                                'mass="1.5" diaginertia="0.02 0.02 0.035"')
    assert 'mass="1.5"' in xml
    (tmp_path / "heavy.xml").write_text(xml)
    heavy = VehicleSpec("test-heavy", tmp_path / "heavy.xml", names.SCENE_XML, names.ASSET_DIR, names.VEHICLE_BODY,
                        names.IMU_SITE)
    VEHICLES.register("test-heavy", heavy, replace=True)
    try:
        base = dataclasses.replace(scenario.preset("thesis-f"), duration=10.0)
        sc = dataclasses.replace(base, fleet=dataclasses.replace(base.fleet, vehicle="test-heavy"))
        r, ref = sim.run(sc), sim.run(base)
    finally:
        VEHICLES.unregister("test-heavy")
    assert heavy.mass == 1.5 and r.meta["vehicle"] == "test-heavy"
    assert r.actuators[0, 0, 0] == pytest.approx(1.5 * sc.gravity, rel=1e-12)  # the leader hovers: m g
    np.testing.assert_allclose(r.actuators[..., 0], ref.actuators[..., 0] * 1.5 / 0.716, rtol=1e-6)  # T = m u1
    # same closed loop up to the torque held over each 10 ms period (exact only at the command instant)
    assert np.abs(r.states - ref.states).max() < 1e-4  # m, rad, m/s, rad/s


def test_a_controller_that_is_neither_name_factory_nor_controller_is_a_config_error():
    sc = dataclasses.replace(scenario.preset("thesis-f"), duration=0.1)
    with pytest.raises(ConfigError, match=r"^controller = 5: expected a registered name \(thesis, predictor"):
        sim.run(sc, controller=5)
