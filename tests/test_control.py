"""The consensus law (5.1)-(5.4) and the torque maps, checked by residuals."""

import mujoco
import numpy as np
import pytest

from mjquad.vehicles import fleet
from mjquad.network import topology
from mjquad.control.thesis import ConsensusController, ControllerConfig, chain_coordinates
from mjquad.control.torque import body_torque
from mjquad.control.gains import PRESETS
from mjquad.core.rotation import W_dot, W_inv, body_rate_to_euler_rate, euler_to_quat

G = 9.8


def _random_states(rng, n, max_tilt_deg=60.0):
    eta = np.column_stack([rng.uniform(-1, 1, (n, 2)) * np.radians(max_tilt_deg), rng.uniform(-np.pi, np.pi, n)])
    return eta, rng.normal(scale=2.0, size=(n, 3)), rng.normal(scale=5.0, size=(n, 3))


def _euler_accel_after_forward(eta, nu, torque, torque_map_unused=None):
    """MuJoCo's Euler-angle accelerations for one vehicle given a body torque."""
    fl = fleet.build(fleet.FleetSpec(positions=[[0.0, 0.0, 0.0]]))
    d = mujoco.MjData(fl.model)
    d.qpos[3:7] = euler_to_quat(eta)
    d.qvel[3:6] = nu
    d.ctrl[:] = [7.0, *torque]
    mujoco.mj_forward(fl.model, d)
    nu_dot = d.qacc[3:6]
    eta_dot = body_rate_to_euler_rate(eta, nu)
    # eta_dd = W^-1 (nu_dot - Wdot eta_dot), from nu = W eta_dot
    return W_inv(eta) @ (nu_dot - W_dot(eta, eta_dot) @ eta_dot), fl


def test_exact_torque_map_realises_commanded_euler_accelerations():
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(50):
        (eta, nu, cmd) = (a[0] for a in _random_states(rng, 1))
        fl = fleet.build(fleet.FleetSpec(positions=[[0.0, 0.0, 0.0]]))
        eta_dot = body_rate_to_euler_rate(eta, nu)
        tau = body_torque(eta, eta_dot, cmd, nu, fl.inertia[0], "exact")
        got, _ = _euler_accel_after_forward(eta, nu, tau)
        worst = max(worst, np.abs(got - cmd).max())
    assert worst < 1e-6, f"max |eta_dd - command| = {worst:g} rad/s^2"


def test_thesis_torque_map_error_grows_with_tilt():
    rng = np.random.default_rng(1)
    nu_dir = rng.normal(size=3)
    cmd = np.array([0.3, -0.2, 0.1])
    errors = []
    for tilt in (0.0, 10.0, 20.0, 40.0, 60.0):
        eta = np.radians([tilt, tilt, 30.0])
        fl = fleet.build(fleet.FleetSpec(positions=[[0.0, 0.0, 0.0]]))
        eta_dot = body_rate_to_euler_rate(eta, nu_dir)
        tau = body_torque(eta, eta_dot, cmd, nu_dir, fl.inertia[0], "thesis")
        got, _ = _euler_accel_after_forward(eta, nu_dir, tau)
        errors.append(np.abs(got - cmd).max())
    assert errors[0] < 1e-9  # level: W = I, the two maps agree
    assert all(b > a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] > 0.1 * np.abs(cmd).max()


def test_thesis_map_is_generalised_torque_of_the_lagrangian():
    # (3.11): J eta_dd + C eta_d = W^T tau_B, with J = W^T I W; check J eta_dd part at eta_d = 0.
    rng = np.random.default_rng(2)
    eta, _, cmd = (a[0] for a in _random_states(rng, 1))
    inertia = np.array([0.007, 0.007, 0.012])
    from mjquad.core.rotation import W

    J = W(eta).T @ np.diag(inertia) @ W(eta)
    np.testing.assert_allclose(body_torque(eta, np.zeros(3), cmd, np.zeros(3), inertia, "thesis"), J @ cmd, atol=1e-15)


def _controller(topo, **kw):
    cfg = ControllerConfig(PRESETS["thesis-f-0.5"], G, **kw)
    return ConsensusController(cfg, topo.receivers, topo.senders, topo.weights, topo.n_agents)


def test_law_matches_hand_written_equations():
    """(5.2)-(5.4) for one follower, written out scalar by scalar, vs the vectorised law."""
    topo = topology.case("f")
    ctrl = _controller(topo)
    rng = np.random.default_rng(3)
    state = rng.normal(scale=0.3, size=(4, 12))
    delayed = rng.normal(scale=0.3, size=(4, 12))
    stacked = np.concatenate([delayed, delayed[topo.senders]])
    u = ctrl(state, stacked).u
    g = PRESETS["thesis-f-0.5"]
    i = 2  # agent 3 receives from the leader, 2 and 4 in case f
    a = topo.adjacency
    c_now, c_del = chain_coordinates(state, G), chain_coordinates(delayed, G)
    net = sum(a[i, j] * (c_del[i] - c_del[j]) for j in range(4))
    z1 = np.dot([0, -1], c_now[i, [0, 1]]) - np.dot(g.k2, net[[0, 1]])
    y1 = np.dot(g.l4, c_now[i, [6, 7, 8, 9]]) - np.dot(g.k4, net[[6, 7, 8, 9]])
    x1 = np.dot(g.l4, c_now[i, [2, 3, 4, 5]]) - np.dot(g.k4, net[[2, 3, 4, 5]])
    phi, theta = state[i, 3], state[i, 4]
    w, wd = -G * np.tan(phi), -G * state[i, 9] / np.cos(phi) ** 2
    v, vd = G * np.tan(theta), G * state[i, 10] / np.cos(theta) ** 2
    expected = [
        (z1 + G) / (np.cos(phi) * np.cos(theta)),
        (y1 - 2 * wd**2 * w / (G**2 + w**2)) / (-(G + w**2 / G)),
        (x1 - 2 * vd**2 * v / (G**2 + v**2)) / (G + v**2 / G),
        -4 * state[i, 5] - 4 * state[i, 11],
    ]
    np.testing.assert_allclose(u[i], expected, rtol=1e-12, atol=1e-12)


def test_decoupling_turns_the_plant_into_integrator_chains():
    """Put u back into (3.24): v'' must equal u'_3, w'' must equal u'_2 and z'' must equal u'_1."""
    topo = topology.case("f")
    ctrl = _controller(topo)
    rng = np.random.default_rng(4)
    s = rng.normal(scale=0.2, size=(4, 12))
    s[:, 5] = 0.0  # psi = 0, where (3.30) holds exactly for x
    cmd = ctrl(s, np.concatenate([s, s[topo.senders]]))
    u = cmd.u
    phi, theta, dphi, dtheta = s[:, 3], s[:, 4], s[:, 9], s[:, 10]
    # v = g tan(theta): v'' = g (2 sec^2 tan theta_d^2 + sec^2 theta_dd)
    v_dd = G * (2 * np.tan(theta) * dtheta**2 + u[:, 2]) / np.cos(theta) ** 2
    w_dd = -G * (2 * np.tan(phi) * dphi**2 + u[:, 1]) / np.cos(phi) ** 2
    z_dd = u[:, 0] * np.cos(theta) * np.cos(phi) - G
    np.testing.assert_allclose(v_dd, cmd.virtual[:, 2], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(w_dd, cmd.virtual[:, 1], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(z_dd, cmd.virtual[:, 0], rtol=1e-10, atol=1e-10)


def test_leader_runs_local_law_only():
    topo = topology.case("f")
    ctrl = _controller(topo)
    s = np.zeros((4, 12))
    s[0, 8] = 0.5  # leader climbing at 0.5 m/s
    far = np.random.default_rng(5).normal(size=(4, 12))
    u = ctrl(s, np.concatenate([far, far[topo.senders]])).u
    assert u[0, 0] == pytest.approx(G - 0.5)  # l2 . [z, zd] = -zd, no network term


def test_batch_axis_gives_the_same_answer_as_a_loop():
    topo = topology.ring(6)
    ctrl = _controller(topo)
    rng = np.random.default_rng(6)
    s = rng.normal(scale=0.2, size=(3, 6, 12))
    stacked = rng.normal(scale=0.2, size=(3, 6 + topo.n_channels, 12))
    batched = ctrl(s, stacked).u
    looped = np.stack([ctrl(s[b], stacked[b]).u for b in range(3)])
    np.testing.assert_array_equal(batched, looped)


def test_erratum_1_switch_uses_current_rates():
    topo = topology.case("f")
    rng = np.random.default_rng(7)
    s, delayed = rng.normal(scale=0.2, size=(2, 4, 12))
    stacked = np.concatenate([delayed, delayed[topo.senders]])
    fixed = _controller(topo)(s, stacked).u
    thesis = _controller(topo, derivative_source="current")(s, stacked).u
    assert np.abs(fixed - thesis)[1:, :3].max() > 1e-3  # it changes the followers' commands
    # With current == delayed states the two modes coincide.
    same = np.concatenate([s, s[topo.senders]])
    np.testing.assert_allclose(_controller(topo)(s, same).u, _controller(topo, derivative_source="current")(s, same).u)


def test_euler_acceleration_inverts_the_exact_torque_map():
    from mjquad.control.torque import euler_acceleration

    rng = np.random.default_rng(3)
    eta, nu, cmd = _random_states(rng, 200)
    inertia = np.array([0.007, 0.007, 0.012])
    eta_dot = body_rate_to_euler_rate(eta, nu)
    tau = body_torque(eta, eta_dot, cmd, nu, inertia, "exact")
    np.testing.assert_allclose(euler_acceleration(eta, eta_dot, tau, nu, inertia), cmd, rtol=0, atol=1e-9)


def test_predictor_propagates_by_the_local_closed_loop():
    """Zero age: the thesis law exactly; an age: the transition matrix solves s' = A_cl s."""
    from mjquad.control.predictor import PredictorLaw, closed_loop_matrix

    topo = topology.case("f")
    cfg = ControllerConfig(PRESETS["thesis-f-0.5"], G)
    law = PredictorLaw(cfg, topo.receivers, topo.senders, topo.weights, topo.n_agents)
    rng = np.random.default_rng(4)
    state = rng.normal(scale=0.1, size=(topo.n_agents, 12))
    delivered = rng.normal(scale=0.1, size=(topo.n_agents + topo.n_channels, 12))
    zero = np.zeros(topo.n_agents + topo.n_channels)
    np.testing.assert_allclose(law.predicted(state, delivered, zero).u, _controller(topo)(state, delivered).u,
                               rtol=0, atol=1e-12)
    a4 = closed_loop_matrix(cfg.gains.l4)
    ages = np.full(zero.shape, 0.5)
    phi2, phi4 = law.transitions(ages)
    h = 1e-6  # d/dtau expm(A tau) = A expm(A tau), by a central difference
    d4 = (law.transitions(ages + h)[1] - law.transitions(ages - h)[1]) / (2 * h)
    np.testing.assert_allclose(d4, a4 @ phi4, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(phi2[0] @ [1.0, 0.0], [1.0, 0.0])  # no local position feedback: a held position stays


@pytest.mark.parametrize("n", [1, 2, 4, 14, 40])
def test_the_thesis_law_on_a_fleet_axis_gives_each_fleet_its_solo_floats(n):
    # the law over a leading fleet axis (B, N, ...), here on complete graphs (in-degree up to 39)
    # and N = 1
    from mjquad.control.thesis import ConsensusController, ControllerConfig

    rec = np.repeat(np.arange(1, n), n - 1)
    snd = np.array([j for i in range(1, n) for j in range(n) if j != i], dtype=np.intp)
    from mjquad.scenario.config import preset
    from mjquad.sim import loop as sim

    gains = sim.resolve(preset("thesis-f")).gains
    law = ConsensusController(ControllerConfig(gains, 9.8), rec, snd, np.random.default_rng(2).uniform(0.5, 2, rec.size), n)
    rng = np.random.default_rng(1)
    s, stacked = rng.normal(scale=0.3, size=(6, n, 12)), rng.normal(scale=0.3, size=(6, n + rec.size, 12))
    got = law(s, stacked)
    for b in range(6):
        want = law(s[b], stacked[b])
        assert np.array_equal(want.u, got.u[b]) and np.array_equal(want.virtual, got.virtual[b])


def test_the_law_from_python_is_the_ticks_stages_compiled_with_the_floats_of_the_code_as_written(monkeypatch):
    """ThesisController called from Python runs the stages the compiled tick composes
    (mjquad.control.stages, registered by the kernel); those compiled forms give the floats of
    the same code interpreted, bit for bit, on the law, the torque map and the setpoints."""
    from mjquad.control import stages
    from mjquad.control.thesis import ThesisController
    from mjquad.core import compiled as stage_forms
    from mjquad.network.layer import Delivery
    from mjquad.scenario.config import preset
    from mjquad.sim import kernel
    from mjquad.sim import loop as sim

    assert kernel.COMPILED and stages.form(stages.chain_rows) is kernel.chain_rows
    assert {stage_forms.key(fn) for fn in (stages.graph_rows, stages.virtual_rows, stages.inverse_rows,
                                           stages.torque_rows, stages.setpoint_rows)} < set(stage_forms.COMPILED)
    ctrl = ThesisController(sim.controller_context(sim.resolve(preset("thesis-f"))))
    n, e = 4, ctrl.law.receivers.size
    rng = np.random.default_rng(5)
    state, nu = rng.normal(scale=0.3, size=(n, 12)), rng.normal(scale=0.3, size=(n, 3))
    d = Delivery(rng.normal(scale=0.3, size=(n + e, 12)), n, np.full(e, 0.3))

    def outputs():
        w = ctrl(0.0, state, d, nu)
        sp = ctrl.setpoints(0.0, state, d, np.array([2.0, 2.0, 4.0]))
        return w.actuators, w.u, w.virtual, sp.position, sp.velocity

    compiled = outputs()
    monkeypatch.setattr(stage_forms, "COMPILED", {})
    written = outputs()
    for a, b in zip(compiled, written):
        assert np.isfinite(a).all() and np.array_equal(a, b)
