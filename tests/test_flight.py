"""Onboard flight stacks (mjquad/control/flight.py): Lee's SE(3) controller with the vehicles'
published gains, checked on MuJoCo by step responses against the linearised cascade of the same
gains, and the thesis law flown as an outer loop over it."""

from __future__ import annotations

import numpy as np
import pytest

from mjquad.control import flight
from mjquad.core.errors import ConfigError
from mjquad.scenario import config
from mjquad.sim import loop as sim


def _hover(n=3):
    return flight.Setpoints(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.ones(n, dtype=bool))


def test_at_its_setpoint_level_and_still_the_stack_holds_the_weight_and_no_torque():
    j = np.array([16.6e-6, 16.7e-6, 29.3e-6])
    stack = flight.GeometricStack(flight.stack_gains("se3", "crazyflie2", 0.027, j), 0.027, j, 9.81, 1 / 500, (3,))
    thrust, torque = stack(np.zeros((3, 12)), np.zeros((3, 3)), _hover())
    np.testing.assert_allclose(thrust, 0.027 * 9.81, rtol=1e-15)
    np.testing.assert_array_equal(torque, 0.0)


def test_a_tilted_vehicle_is_torqued_back_and_its_thrust_is_the_desired_force_along_its_axis():
    j = np.array([0.0036, 0.0036, 0.0072])
    gains = flight.stack_gains("se3", "hummingbird", 0.5, j)
    stack = flight.GeometricStack(gains, 0.5, j, 9.81, 1e-3, (1,))
    s = np.zeros((1, 12))
    s[0, 3] = 0.1  # rolled 0.1 rad: thrust m g cos(0.1) along the tilted axis, torque -K_R sin(0.1) about x
    thrust, torque = stack(s, np.zeros((1, 3)), _hover(1))
    np.testing.assert_allclose(thrust, 0.5 * 9.81 * np.cos(0.1), rtol=1e-12)
    np.testing.assert_allclose(torque[0], [-gains.attitude[0] * np.sin(0.1), 0.0, 0.0], rtol=1e-12, atol=1e-15)


def _step_response(preset: str, step: float, duration: float, rate: float = 500.0, kind: str = "se3"):
    """Agent 1 of ``preset``'s fleet on the se3 stack, holding, then its x setpoint stepped by
    ``step`` at t = 1 s (MuJoCo, the scenario's actuation); the others hold. ``(t - 1 s, x / step)``."""
    sc = config.override(config.preset(preset), {"duration": duration})
    loop = sim._Loop(sim.resolve(sc), None, fused=False)
    plant, n = loop.plant, loop.setup.topology.n_agents
    v = sim.vehicle_spec(sc)
    gains = flight.stack_gains(kind, v.name, v.mass, v.inertia)
    stack = flight.GeometricStack(gains, v.mass, v.inertia, sc.gravity, 1.0 / rate, (n,))
    s0 = plant.state()
    sp = flight.Setpoints(s0[:, 0:3].copy(), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.ones(n, dtype=bool))
    every, steps = int(round(sc.control_rate / rate)), int(round(duration * sc.control_rate))
    x = np.empty(steps + 1)
    for k in range(steps + 1):
        if k == int(sc.control_rate):
            sp.position[1, 0] += step
        s = plant.state()
        x[k] = s[1, 0] - s0[1, 0]
        if k % every == 0:
            plant.apply(*stack(s, plant.body_rates(), sp))
        plant.step(sc.steps_per_control)
    t = np.arange(steps + 1) / sc.control_rate
    return t[t >= 1.0] - 1.0, x[t >= 1.0] / step, gains, v


def _cascade(gains, inertia, duration: float, dt: float = 1e-5):
    """The same gains' linearised cascade for an x step (small angles: the acceleration g theta
    of the pitch theta): the position PID's acceleration demand tracked by the pitch PID, ``a'' =
    K_R/J (a_d - a) - K_w/J a' + K_I/J int (a_d - a)`` (the y-axis gains and J_yy); the unit step
    response of x."""
    kp, kd, ki = gains.position[0], gains.velocity[0], gains.integral[0]
    j = inertia[1] + gains.rate_derivative[1]  # the rate derivative acts as added inertia
    wr, ww, wi = (np.asarray(getattr(gains, k))[1] / j for k in ("attitude", "rate", "attitude_integral"))
    x = v = i = a = ad = ia = 0.0
    out = np.empty(int(duration / dt) + 1)
    for k in range(out.size):
        out[k] = x
        a_d = kp * (1.0 - x) - kd * v + ki * i
        add = wr * (a_d - a) - ww * ad + wi * ia
        ia += (a_d - a) * dt
        i += (1.0 - x) * dt
        ad += add * dt
        a += ad * dt
        v += a * dt
        x += v * dt
    return np.arange(out.size) * dt, out


def _figures(t, x):
    """Rise time 10-90 % [s], overshoot (fraction), settling time into the 2 % band [s]."""
    rise = t[np.argmax(x >= 0.9)] - t[np.argmax(x >= 0.1)]
    out = np.nonzero(np.abs(x - 1.0) > 0.02)[0]
    return rise, max(0.0, x.max() - 1.0), t[min(out[-1] + 1, t.size - 1)]


def test_the_hummingbird_s_1_m_step_on_mujoco_is_the_linearised_cascade_of_rotorpy_s_gains():
    """Measured: rise 0.797 s, overshoot 1.0 %, settling 1.32 s; the cascade: 0.791 s, 1.0 %, 1.31 s.
    The attitude loop (544 1/s^2, 46.64 1/s) is what the cascade adds to the position PD: without
    it the PD alone rises in 0.95 s."""
    t, x, gains, v = _step_response("thesis-f", 1.0, 5.0)
    tl, xl = _cascade(gains, v.inertia, 4.0)
    rise, over, settle = _figures(t, x)
    r_l, o_l, s_l = _figures(tl, xl)
    assert rise == pytest.approx(r_l, rel=0.03) and 0.7 < rise < 0.9
    assert over == pytest.approx(o_l, abs=0.005) and over < 0.02
    assert settle == pytest.approx(s_l, rel=0.05)


def test_the_crazyflie_s_0_3_m_step_on_mujoco_is_the_firmware_gains_cascade():
    """controller_lee.c's gains with rotors, their limits and 50 ms motor lag. Measured: rise
    0.520 s, overshoot 30.6 %, settling into the 2 % band (6 mm) 8.5 s; the cascade of the same
    gains: 0.520 s, 31.8 %, 10.9 s. The firmware's gains make the large overshoot and the slow
    ~1 Hz ringing (the position integral, K_i 5, against the pitch integral, K_I 0.018 N m/(rad s));
    MuJoCo rings a little less than the cascade (rotor allocation and motor lag, which the
    cascade leaves out). Without the pitch integral both give 0.56 s, 24 %, 5.5 s."""
    t, x, gains, v = _step_response("crazyflie-f", 0.3, 14.0)
    tl, xl = _cascade(gains, v.inertia, 13.0)
    rise, over, settle = _figures(t, x)
    r_l, o_l, s_l = _figures(tl, xl)
    assert rise == pytest.approx(r_l, rel=0.03)
    assert over == pytest.approx(o_l, abs=0.03) and 0.25 < over < 0.35
    assert settle == pytest.approx(s_l, rel=0.3) and settle > 6.0


def test_the_crazyflie_s_0_3_m_step_on_the_firmware_s_mellinger_is_its_cascade():
    """controller_mellinger.c's gains, turned into SI by the legacy power distribution and the
    Crazyflie 2.1's constants. Measured: rise 0.464 s, overshoot 5.4 %, settling 10.1 s; the cascade
    (the rate derivative kd_omega_rp as added inertia): 0.463 s, 5.3 %, 9.9 s. The slow settling is
    the firmware's position integral (ki_xy 0.05 N/(m s)), as with Lee."""
    t, x, gains, v = _step_response("crazyflie-f", 0.3, 21.0, kind="mellinger")
    tl, xl = _cascade(gains, v.inertia, 20.0)
    rise, over, settle = _figures(t, x)
    r_l, o_l, s_l = _figures(tl, xl)
    assert rise == pytest.approx(r_l, rel=0.03) and 0.4 < rise < 0.55
    assert over == pytest.approx(o_l, abs=0.01)
    assert settle == pytest.approx(s_l, rel=0.05)


def test_mellinger_s_gains_are_the_crazyflie_s_only():
    with pytest.raises(ConfigError, match="flight_stack.kind = 'mellinger': the firmware's gains are the Crazyflie's"):
        config.override(config.preset("thesis-f"), {"flight_stack.kind": "mellinger"})
    g = flight.stack_gains("mellinger", "crazyflie2", 0.027, (1.66e-5, 1.66e-5, 2.93e-5))
    # 70000 motor-command units a radian: 2 x (0.046 m / sqrt 2) x 0.1125 N / 65535 each, doubled for the 1/2
    assert g.attitude[0] == pytest.approx(2 * 70000 * 2 * 0.046 / np.sqrt(2) * 0.1125 / 65535, rel=1e-12)
    assert g.position[0] == pytest.approx(0.4 / 0.027, rel=1e-12) and not g.gyroscopic


def test_a_stack_needs_a_controller_with_a_setpoint_form():
    sc = config.override(config.preset("thesis-f"), {"flight_stack.kind": "se3", "duration": 0.1})

    class Torques:  # a user's torque-level law
        def __init__(self, ctx):
            pass

        def __call__(self, t, m, d, nu):
            raise AssertionError("never called")

    with pytest.raises(ConfigError, match="the controller Torques has no setpoint form"):
        sim.run(sc, controller=Torques)


def test_a_scenario_with_a_stack_reads_back_and_one_without_writes_no_stack_table(tmp_path):
    sc = config.override(config.preset("thesis-f"), {"flight_stack.kind": "se3", "flight_stack.outer_rate": 20.0,
                                                      "flight_stack.position_gain": [5.0, 5.0, 8.0]})
    text = config.to_toml(sc)
    assert "[flight_stack]" in text and "[flight_stack]" not in config.to_toml(config.preset("thesis-f"))
    (tmp_path / "s.toml").write_text(text)
    back = config.load_toml(tmp_path / "s.toml")
    assert back.flight_stack == sc.flight_stack and back.flight_stack.position_gain == (5.0, 5.0, 8.0)


def test_a_batch_refuses_a_stack_naming_its_key():
    from mjquad.sim import batch

    sc = config.override(config.preset("thesis-f"), {"flight_stack.kind": "se3", "duration": 0.1})
    assert batch.unsupported(sc) == "flight_stack.kind"


@pytest.mark.slow
@pytest.mark.parametrize("name, t_c, final", [("crazyflie-f", 42.57, 0.0015), ("thesis-f", 40.38, 0.0101)])
def test_the_thesis_law_over_each_vehicle_s_stack_reaches_consensus(name, t_c, final):
    """The law as a 50 Hz outer loop over se3 at 500 Hz, ideal otherwise. Measured t_c 42.57 s on
    crazyflie-f (rotors, limits, 50 ms lag; the torque-level law: 43.40 s) and 40.38 s on thesis-f
    (the torque-level law: 43.17 s)."""
    sc = config.override(config.preset(name), {"flight_stack.kind": "se3", "duration": 60.0})
    r = sim.run(sc)
    s = r.summary()
    assert r.status == "completed"
    assert s["t_c"] == pytest.approx(t_c, abs=1.0)
    assert s["final_error"] < 2 * final


@pytest.mark.slow
@pytest.mark.parametrize("sets, converges", [
    ({}, True),
    ({"mismatch.mass": 0.05, "mismatch.com_offset": [0.005, 0.0, 0.0]}, True),
    ({"flight_stack.kind": "none"}, False),  # the torque-level thesis law in the same conditions
])
def test_the_crazyflie_swarm_holds_its_formation_within_10_cm_in_wind_and_loss(sets, converges):
    """crazyflie-swarm (1.1 m/s wind, turbulence, drag, downwash, 5 % packet loss at 50 Hz, sensing
    noise, a v of 0.5 m). Measured: t_c 22.2 s (cutoff 0.1 m), final error 0.030 m; with a 5 %
    heavier plant and a 5 mm centre-of-mass offset: 0.030 m (the stack's integral takes the
    disturbances); the torque-level thesis law: 21 m at 120 s (its leader drifts downwind)."""
    sc = config.override(config.preset("crazyflie-swarm"), sets)
    r = sim.run(sc)
    s = r.summary()
    assert r.status == "completed"
    if converges:
        assert s["t_c"] is not None and s["t_c"] < 90.0  # below 0.1 m from t_c on: the last 30 s included
        assert s["final_error"] < 0.06
    else:
        assert s["t_c"] is None and s["final_error"] > 1.0


def test_a_subclass_that_changes_the_law_but_not_its_setpoint_form_is_refused():
    from mjquad.control.thesis import ThesisController

    class Louder(ThesisController):  # a user's variant of the torque-level law
        def __call__(self, t, m, d, nu):
            return super().__call__(t, m, d, nu)

    class Own(Louder):  # ... with its own setpoint form: flown
        def setpoints(self, t, m, d, kp):
            return ThesisController.setpoints(self, t, m, d, kp)

    sc = config.override(config.preset("thesis-f"), {"flight_stack.kind": "se3", "duration": 0.05})
    with pytest.raises(ConfigError, match="the controller Louder has no setpoint form of its own"):
        sim.run(sc, controller=Louder)
    assert sim.run(sc, controller=Own).status == "completed"


def test_a_stack_s_settings_survive_a_file_while_it_is_off(tmp_path):
    sc = config.override(config.preset("thesis-f"), {"flight_stack.rate": 250.0})
    (tmp_path / "s.toml").write_text(config.to_toml(sc))
    assert config.load_toml(tmp_path / "s.toml").flight_stack == sc.flight_stack


def _whole_loop(name: str, kind: str):
    from mjquad.design import margin
    from mjquad.scenario.config import build_gains, build_topology

    sc = config.preset(name)
    topo, v = build_topology(sc.topology), sim.vehicle_spec(sc)
    g = build_gains(sc, topo)
    stack = flight.stack_gains(kind, v.name, v.mass, v.inertia)
    return margin, topo, g, stack, v, sc.fleet.motor_tau


@pytest.mark.parametrize("name, kind, expected", [("crazyflie-f", "se3", 0.6026), ("crazyflie-f", "mellinger", 1.0977),
                                                   ("thesis-f", "se3", 1.3429)])
def test_the_whole_loop_s_margin_is_a_root_on_the_imaginary_axis(name, kind, expected):
    """At the margin the critical loop's characteristic d(s) - q(s) exp(-s tau) vanishes at s = j w."""
    margin, topo, g, stack, v, lag = _whole_loop(name, kind)
    r = margin.cascade_margin(topo, g, stack, v.inertia, lag)
    assert r["margin"] == pytest.approx(expected, abs=1e-4)
    m = r[r["axis"]]
    n, den = margin.stack_transfer(stack, v.inertia, lag, "xyz".index(r["axis"]))
    d = np.polysub(np.polymul([1.0, 0.0, 0.0], den), np.polymul(n, np.asarray(g.l2)[::-1]))
    q = m.critical_eigenvalue * np.polymul(n, np.asarray(g.k2)[::-1])
    s = 1j * m.omega
    residual = np.polyval(d, s) - np.polyval(q, s) * np.exp(-s * m.margin)
    assert abs(residual) < 1e-9 * abs(np.polyval(d, s))


def test_a_transparent_stack_leaves_the_z_chain_s_own_margin():
    """The Hummingbird's se3 has no position integral and no motor lag here: along z its thrust is
    the demand, so the loop is the thesis's z chain and its margin is that chain's, exactly."""
    margin, topo, g, stack, v, _ = _whole_loop("thesis-f", "se3")
    r = margin.cascade_margin(topo, g, stack, v.inertia, 0.0)
    assert r["z"].margin == margin.subsystem_margin("z", g.l2, g.k2, margin.loop_eigenvalues(topo)).margin
    assert r["x"].margin < r["z"].margin  # the attitude loop in x and y costs margin


@pytest.mark.slow
@pytest.mark.parametrize("factor, converges", [(0.9, True), (1.1, False)])
def test_mujoco_brackets_the_whole_loop_s_margin_at_0_9_and_1_1(factor, converges):
    """crazyflie-f over se3 (rotors, limits, 50 ms lag) with the law at the stack's 500 Hz, so that
    the outer sample-and-hold is small: the computed margin 0.6026 s (y) is bracketed. Measured:
    at 0.542 s t_c 55.9 s, the error's 40 s envelope 0.021, 0.0037, 0.0008 m; at 0.663 s it stays
    near 1.08 m (a limit cycle held by the tilt and rotor limits). With the law at 50 Hz the
    loop still converges at 0.663 s (t_c 59.9 s): the hold changes the margin, and the margin
    here does not model it."""
    margin, topo, g, stack, v, lag = _whole_loop("crazyflie-f", "se3")
    tau = factor * margin.cascade_margin(topo, g, stack, v.inertia, lag)["margin"]
    sc = config.override(config.preset("crazyflie-f"), {"flight_stack.kind": "se3", "flight_stack.outer_rate": 500.0,
                                                         "network.delay.tau": tau, "duration": 120.0})
    s = sim.run(sc).summary()
    if converges:
        assert s["t_c"] is not None and s["final_error"] < 0.01
    else:
        assert s["t_c"] is None and s["final_error"] > 0.1


def test_mjquad_margin_gives_the_whole_loop_s_margin_and_refuses_in_one_line(capsys):
    import json

    from mjquad.cli import main

    base = ["margin", "--topology", "f", "--gains", "thesis-f-0.5", "--flight-stack", "se3"]
    assert main([*base, "--vehicle", "crazyflie2", "--motor-tau", "0.05", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["axis"] == "y" and d["margin"] == pytest.approx(0.6026, abs=1e-4) and d["flight_stack"] == "se3"
    for args, needle in ((["--flight-stack", "mellinger"], "flight_stack.kind = 'mellinger'"),
                         (["--motor-tau", "0,0.05"], "--flight-stack takes one --motor-tau value"),
                         (["--vehicle", "nope"], "fleet.vehicle = 'nope'")):
        argv = [*base[:-2], *(args if args[0] == "--flight-stack" else ["--flight-stack", "se3", *args])]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert needle in err and "\n" not in err and "Traceback" not in err
