"""Onboard flight stacks (mjquad/control/flight.py): Lee's SE(3) controller with the vehicles'
published gains, checked on MuJoCo by step responses against the linearised cascade of the same
gains, and the thesis law flown as an outer loop over it."""

from __future__ import annotations

import dataclasses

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
    """Agent 1 of ``preset``'s fleet on stack ``kind``, holding, then its x setpoint stepped by
    ``step`` at t = 1 s (MuJoCo, the scenario's actuation); the others hold. ``(t - 1 s, x / step)``."""
    sc = config.override(config.preset(preset), {"duration": duration})
    setup = sim.resolve(sc)
    plant, n = sim.make_plant(setup), setup.topology.n_agents
    v = sim.vehicle_spec(sc)
    stack = flight.make_stack(kind, v, sc.gravity, 1.0 / rate, (n,))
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
    return t[t >= 1.0] - 1.0, x[t >= 1.0] / step, stack.gains, v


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


def _pid_cascade(step: float, inertia, motor_tau: float, duration: float, dt: float = 1e-4):
    """The firmware's PID cascade linearised (small angles, ``x'' = g theta``, ``J q' = torque``
    behind the motor lag), written here on its own: its loops sampled at their rates (position and
    velocity 100 Hz, attitude and rate 500 Hz) with their limits, an x step of ``step`` m; x / step."""
    g, gains = 9.8, flight.PID_GAINS
    pos, vel, att, rate = gains.position, gains.velocity, gains.attitude, gains.rate
    x = v = th = q = tq = ip = iv = ia = ir = th_d = cmd = 0.0
    prev = None
    slow, fast = int(round(0.01 / dt)), int(round(0.002 / dt))
    out = np.empty(int(duration / dt) + 1)
    for k in range(out.size):
        out[k] = x
        if k % slow == 0:
            e = step - x
            ip += e * 0.01
            v_cmd = np.clip(pos.kp[0] * e + pos.ki[0] * ip, -1.1, 1.1)
            iv += (v_cmd - v) * 0.01
            th_d = np.clip(vel.kp[0] * (v_cmd - v) + vel.ki[0] * iv, -20.0, 20.0)  # degrees
        if k % fast == 0:
            e_a = th_d - np.degrees(th)
            ia = np.clip(ia + e_a * 0.002, -20.0, 20.0)
            q_deg = np.degrees(q)
            e_r = att.kp[1] * e_a + att.ki[1] * ia - q_deg
            ir = np.clip(ir + e_r * 0.002, -33.3, 33.3)
            deriv = 0.0 if prev is None else (prev - q_deg) / 0.002
            prev = q_deg
            cmd = np.clip(rate.kp[1] * e_r + rate.ki[1] * ir + rate.kd[1] * deriv, -32767, 32767)
        tq += (cmd * gains.torque_per_cmd[1] - tq) * dt / motor_tau
        q += tq / inertia[1] * dt
        th += q * dt
        v += g * th * dt
        x += v * dt
    return np.arange(out.size) * dt, out / step


def test_the_crazyflie_s_0_3_m_step_on_the_firmware_s_pid_cascade_is_its_linearised_cascade():
    """The firmware's default controller with its gains, rates and limits (rotors, 50 ms motor lag).
    Measured on MuJoCo: rise 0.488 s, overshoot 11.2 %, settling 2.10 s; the cascade sampled at the
    firmware's rates: 0.490 s, 11.1 %, 2.10 s; the continuous transfer the margin uses
    (margin.stack_transfer): 0.497 s, 10.5 %, 2.10 s. The motor lag is part of it: without it the
    sampled rate derivative (kd 2.5) rings at 250 Hz, and the cascade does not settle."""
    from scipy import signal

    from mjquad.design import margin

    t, x, gains, v = _step_response("crazyflie-f", 0.3, 12.0, kind="pid")
    tl, xl = _pid_cascade(0.3, v.inertia, 0.05, 11.0)
    # the setpoint velocity is 0 here, so the transfer is the firmware's position mode's
    n, d = margin.stack_transfer(dataclasses.replace(gains, velocity_feedforward=False), v.inertia, 0.05, 0, v.mass, 9.8)
    kp = gains.position_gain(v.mass, 9.8)[0]  # a position step e is the demand a = K_p e
    tc = np.linspace(0.0, 11.0, 110001)
    _, xc = signal.step((kp * n, np.polyadd(np.polymul([1.0, 0.0, 0.0], d), kp * n)), T=tc)
    rise, over, settle = _figures(t, x)
    for r_l, o_l, s_l in (_figures(tl, xl), _figures(tc, xc)):
        assert rise == pytest.approx(r_l, rel=0.03) and 0.45 < rise < 0.55
        assert over == pytest.approx(o_l, abs=0.01) and 0.08 < over < 0.14
        assert settle == pytest.approx(s_l, rel=0.05)


def test_the_firmware_pid_differentiates_the_measurement_and_wraps_the_yaw_error():
    """pid.c: no derivative kick on a setpoint step, the derivative of the measured value, the yaw
    error taken the short way round (350 deg is -10 deg). The attitude level alone (kp 1, kd 0.5)
    under a unit rate level, with the demand held (no position update)."""
    tab = np.zeros((flight.PID_ROWS, 3))
    tab[10], tab[12] = 1.0, 0.5  # the attitude level's kp and kd
    tab[15], tab[20], tab[23, 0] = 1.0, 1.0, 1.0  # the rate level's kp, a torque and a newton per unit
    integ, prev, act = np.zeros((4, 1, 3)), np.full((4, 1, 3), np.nan), np.zeros((1, 4))
    count = np.ones(1, dtype=np.int64)

    def attitude(desired, measured):
        state = np.zeros((1, 12))
        state[0, 3:6] = np.radians(measured)
        demand = np.array([[0.0, *desired]])
        flight.pid_update(tab, 0.01, 0.01, 1 << 30, count, state, np.zeros((1, 3)), np.zeros((1, 11)), integ, prev,
                          demand, act)  # the position loop not due: the demand held
        return act[:, 1:4]

    np.testing.assert_allclose(attitude([0.0, 0.0, 175.0], [0.0, 0.0, -175.0]), [[0.0, 0.0, -10.0]], atol=1e-9)  # no derivative yet
    np.testing.assert_allclose(attitude([5.0, 0.0, 175.0], [0.0, 0.0, -175.0]), [[5.0, 0.0, -10.0]], atol=1e-9)  # no kick
    out = attitude([5.0, 0.0, 175.0], [1.0, 0.0, 179.0])  # yaw fell 6 deg across 180
    np.testing.assert_allclose(out, [[4.0 - 0.5 * 100.0, 0.0, -4.0 + 0.5 * 600.0]], atol=1e-9)


def test_an_untracked_vehicle_on_the_pid_stack_flies_its_acceleration_setpoint():
    """Where Setpoints.tracked is false the stack realises the acceleration setpoint alone (the
    firmware's velocity mode, with the velocity command v + a / D): at rest, 0.5 m/s^2 along x is a
    pitch demand of 0.5 / g rad (and the velocity integral's first step), and the position integral
    stays empty."""
    v = sim.vehicle_spec(config.preset("crazyflie-f"))
    stack = flight.make_stack("pid", v, 9.8, 1 / 500, (1,))
    sp = flight.Setpoints(np.array([[3.0, 0.0, 0.0]]), np.zeros((1, 3)), np.array([[0.5, 0.0, 0.0]]), np.zeros(1),
                          np.zeros(1, dtype=bool))
    thrust, torque = stack(np.zeros((1, 12)), np.zeros((1, 3)), sp)
    assert torque[0, 1] > 0.0  # pitching nose down, towards +x
    # the velocity PID's first update: kp e + ki e dt with e = a / (g kp) per degree (dt 0.01 s)
    v_pid = flight.PID_GAINS.velocity
    np.testing.assert_allclose(stack.demand[0, 1:4], [0.0, np.degrees(0.5 / 9.8) * (1 + v_pid.ki[0] * 0.01 / v_pid.kp[0]),
                                                    0.0], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(stack.integ[0], 0.0)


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


def test_the_onboard_reference_is_the_law_s_double_integrator_and_what_the_stack_tracks():
    """flight_stack.setpoints = "reference": the law gets its own rows with the reference's position
    and velocity, and its demand (its position setpoint less the reference, times K_p) is the
    reference's acceleration, held between the law's ticks and integrated exactly each tick; a
    vehicle whose setpoint holds it (the leader at its station, its velocity setpoint 0) stays."""
    from mjquad.vehicles.registry import VEHICLES

    n, rate, demand = 3, 1000.0, np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.1], [-0.5, 0.25, 0.0]])
    seen = []

    class Law:
        def setpoints(self, t, state, delivery, position_gain):
            seen.append(state.copy())
            pos, vel = state[:, 0:3] + demand / position_gain, state[:, 6:9].copy()
            pos[0], vel[0] = (1.0, 2.0, 3.0), 0.0  # the leader's station, where it starts
            return flight.Setpoints(pos, vel, np.zeros((n, 3)), np.zeros(n), np.ones(n, dtype=bool))

    stack = flight.make_stack("se3", VEHICLES.get("hummingbird"), 9.81, 1.0 / 500.0, (n,))
    ctrl = flight.StackController(Law(), stack, rate, 500.0, 50.0, reference=True)
    state = np.zeros((n, 12))
    state[:, 0:3] = [[1.0, 2.0, 3.0], [0.0, 1.0, 1.0], [2.0, 0.0, 1.0]]
    state[:, 6:9] = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, -0.2, 0.0]]
    p0, v0 = state[:, 0:3].copy(), state[:, 6:9].copy()
    ticks = 100  # 0.1 s: five of the law's ticks
    for k in range(ticks + 1):
        ctrl(k / rate, state, None, np.zeros((n, 3)))  # the sensed state stays put: the reference runs on its own
    t = ticks / rate
    r, rd, a = ctrl.reference
    np.testing.assert_allclose(a, demand, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rd, v0 + demand * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r, p0 + v0 * t + 0.5 * demand * t * t, rtol=0, atol=1e-12)
    assert len(seen) == 6  # at t = 0, 0.02, ..., 0.1 s
    np.testing.assert_allclose(seen[-1][:, 0:3], r, rtol=0, atol=1e-12)  # the law flies the reference
    np.testing.assert_array_equal(seen[-1][:, 3:6], state[:, 3:6])  # and the sensed attitude
    sp = ctrl.setpoint
    assert sp.position is r and sp.velocity is rd and sp.acceleration is a
    demand_mode = flight.StackController(Law(), stack, rate, 500.0, 50.0)
    demand_mode(0.0, state, None, np.zeros((n, 3)))
    assert demand_mode.reference is None and demand_mode.setpoint.position[1] == pytest.approx(
        state[1, 0:3] + demand[1] / stack.position_gain, abs=1e-15)


def test_a_bad_setpoints_mode_is_refused_naming_the_key_and_the_choices():
    with pytest.raises(ConfigError, match=r"^flight_stack.setpoints = 'position': expected one of demand, reference$"):
        config.override(config.preset("thesis-f"), {"flight_stack.kind": "se3", "flight_stack.setpoints": "position"})


def test_a_scenario_with_a_stack_reads_back_and_one_without_writes_no_stack_table(tmp_path):
    sc = config.override(config.preset("thesis-f"), {"flight_stack.kind": "se3", "flight_stack.outer_rate": 20.0,
                                                      "flight_stack.position_gain": [5.0, 5.0, 8.0]})
    text = config.to_toml(sc)
    assert "[flight_stack]" in text and "[flight_stack]" not in config.to_toml(config.preset("thesis-f"))
    (tmp_path / "s.toml").write_text(text)
    back = config.load_toml(tmp_path / "s.toml")
    assert back.flight_stack == sc.flight_stack and back.flight_stack.position_gain == (5.0, 5.0, 8.0)


@pytest.mark.slow
@pytest.mark.parametrize("name, kind, t_c, final", [("crazyflie-f", "se3", 42.57, 0.0015),
                                                   ("thesis-f", "se3", 40.38, 0.0101),
                                                   ("crazyflie-f", "pid", 47.24, 0.0047)])
def test_the_thesis_law_over_each_vehicle_s_stack_reaches_consensus(name, kind, t_c, final):
    """The law as a 50 Hz outer loop over the stack at 500 Hz, ideal otherwise. Measured t_c 42.57 s
    on crazyflie-f over se3 (rotors, limits, 50 ms lag; the torque-level law: 43.40 s), 47.24 s
    over the firmware's PID, and 40.38 s on thesis-f over se3 (the torque-level law: 43.17 s)."""
    sc = config.override(config.preset(name), {"flight_stack.kind": kind, "duration": 60.0})
    r = sim.run(sc)
    s = r.summary()
    assert r.status == "completed"
    assert s["t_c"] == pytest.approx(t_c, abs=1.0)
    assert s["final_error"] < 2 * final


@pytest.mark.slow  # two 120 s realistic runs, about 2 minutes each
@pytest.mark.parametrize("sets", [{}, {"mismatch.mass": 0.05, "mismatch.com_offset": [0.005, 0.0, 0.0]}])
def test_thesis_f_realistic_pi_holds_its_v_within_10_cm_in_turbulence(sets):
    """thesis-f-realistic-pi (the Hummingbirds of thesis-f-realistic: rotors, limits, lag, drag,
    ground effect, downwash, a 2 m/s wind with sigma 0.5 m/s turbulence, sensing noise and latency,
    inertia mismatch), the law flying an onboard reference that se3 with a position integral
    tracks. Measured: t_c 35.21 s, the largest formation error over the last 30 s 0.048 m and the
    leader within 0.037 m of its station; with a 5 % heavier plant and a 5 mm centre-of-mass offset
    on top: t_c 35.22 s, 0.049 m, 0.038 m. The torque-level law in the same conditions:
    tests/test_controller_options.py (options: 0.2-0.4 m; the thesis law: its leader lost)."""
    from mjquad.core import metrics

    r = sim.run(config.override(config.preset("thesis-f-realistic-pi"), sets))
    assert r.status == "completed", r.reason
    last = r.times >= r.times[-1] - 30.0
    err = metrics.consensus_error(r.states, r.meta["formation"])
    station = np.linalg.norm(r.states[last, 0, 0:3] - r.states[0, 0, 0:3], axis=-1)
    assert r.summary()["t_c"] == pytest.approx(35.2, abs=2.0)
    assert err[last].max() < 0.07 and station.max() < 0.06, (err[last].max(), station.max())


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
                                                   ("thesis-f", "se3", 1.3429), ("crazyflie-f", "pid", 0.7251)])
def test_the_whole_loop_s_margin_is_a_root_on_the_imaginary_axis(name, kind, expected):
    """At the margin the critical loop's characteristic d(s) - q(s) exp(-s tau) vanishes at s = j w."""
    margin, topo, g, stack, v, lag = _whole_loop(name, kind)
    r = margin.cascade_margin(topo, g, stack, v.inertia, lag, v.mass)
    assert r["margin"] == pytest.approx(expected, abs=1e-4)
    m = r[r["axis"]]
    n, den = margin.stack_transfer(stack, v.inertia, lag, "xyz".index(r["axis"]), v.mass)
    d = np.polysub(np.polymul([1.0, 0.0, 0.0], den), np.polymul(n, np.asarray(g.l2)[::-1]))
    q = m.critical_eigenvalue * np.polymul(n, np.asarray(g.k2)[::-1])
    s = 1j * m.omega
    residual = np.polyval(d, s) - np.polyval(q, s) * np.exp(-s * m.margin)
    assert abs(residual) < 1e-9 * abs(np.polyval(d, s))


def test_the_firmware_s_position_mode_damps_the_demand_and_slows_the_whole_loop():
    """Without the velocity feedforward the PID's velocity loop damps the law's demand (a - 4.3 v):
    the loop's crossing falls from 1.77 to 0.20 rad/s and the margin grows from 0.7251 to 5.5712 s;
    the law then needs minutes (crazyflie-f: 0.027 m at 120 s)."""
    margin, topo, g, stack, v, lag = _whole_loop("crazyflie-f", "pid")
    fed = margin.cascade_margin(topo, g, stack, v.inertia, lag, v.mass)
    own = margin.cascade_margin(topo, g, dataclasses.replace(stack, velocity_feedforward=False), v.inertia, lag, v.mass)
    assert fed["margin"] == pytest.approx(0.7251, abs=1e-4) and fed["z"].omega == pytest.approx(1.7726, abs=1e-3)
    assert own["margin"] == pytest.approx(5.5712, abs=1e-4) and own["z"].omega == pytest.approx(0.2039, abs=1e-3)
    n, _ = margin.stack_transfer(dataclasses.replace(stack, velocity_feedforward=False), v.inertia, lag, 0, v.mass)
    assert n[-1] == 0.0  # x and y: no steady demand becomes a steady acceleration (the velocity loop's feedback)


def test_a_transparent_stack_leaves_the_z_chain_s_own_margin():
    """The Hummingbird's se3 has no position integral and no motor lag here: along z its thrust is
    the demand, so the loop is the thesis's z chain and its margin is that chain's, exactly."""
    margin, topo, g, stack, v, _ = _whole_loop("thesis-f", "se3")
    r = margin.cascade_margin(topo, g, stack, v.inertia, 0.0)
    assert r["z"].margin == margin.subsystem_margin("z", g.l2, g.k2, margin.loop_eigenvalues(topo)).margin
    assert r["x"].margin < r["z"].margin  # the attitude loop in x and y costs margin


@pytest.mark.slow
@pytest.mark.parametrize("kind, factor, converges", [("se3", 0.9, True), ("se3", 1.1, False)])
def test_mujoco_brackets_the_whole_loop_s_margin_at_0_9_and_1_1(kind, factor, converges):
    """crazyflie-f over the stack (rotors, limits, 50 ms lag) with the law at the stack's 500 Hz, so
    that the outer sample-and-hold is small: the computed margin is bracketed. se3, 0.6026 s (y):
    at 0.542 s t_c 55.9 s, the error's 40 s envelope 0.021, 0.0037, 0.0008 m; at 0.663 s it stays
    near 1.08 m (a limit cycle held by the tilt and rotor limits); with the law at 50 Hz the loop
    still converges at 0.663 s (t_c 59.9 s): the hold changes the margin, and the margin here does
    not model it (the sampled margin does: the next tests). Over pid, 0.7251 s (z), measured the same
    way: at 0.653 s t_c 45.1 s; at 0.798 s 0.65 m at 120 s."""
    margin, topo, g, stack, v, lag = _whole_loop("crazyflie-f", kind)
    tau = factor * margin.cascade_margin(topo, g, stack, v.inertia, lag, v.mass)["margin"]
    sc = config.override(config.preset("crazyflie-f"), {"flight_stack.kind": kind, "flight_stack.outer_rate": 500.0,
                                                         "network.delay.tau": tau, "duration": 120.0})
    s = sim.run(sc).summary()
    if converges:
        assert s["t_c"] is not None and s["final_error"] < 0.01
    else:
        assert s["t_c"] is None and s["final_error"] > 0.1


def _sampled_z(gains, stack, lam, tau, rate, lag, duration=40.0, dt=4e-4):
    """The z axis of the law's setpoint form over a geometric stack, written out on its own: the
    law at ``rate`` reads its own [X, V] and the delayed ones (interpolated in the history), sends
    ``p_sp = X + a / K_p``, ``v_sp = V`` and holds them; the stack's PID through the motor lag,
    Euler steps of ``dt``; per eigenvalue, the largest |X| over the last 10 s over that over 5-15 s."""
    kp, kv, ki = stack.position[2], stack.velocity[2], stack.integral[2]
    (l0, l1), (k0, k1) = gains.l2, gains.k2
    lam = np.asarray(lam, dtype=complex)
    x, v, i, a = np.ones_like(lam), np.zeros_like(lam), np.zeros_like(lam), np.zeros_like(lam)
    every, delay = int(round(1 / (rate * dt))), tau / dt
    hx, hv = [], []
    early = late = 0.0
    for step in range(int(duration / dt)):
        hx.append(x)
        hv.append(v)
        if step % every == 0:
            j = max(step - delay, 0.0)
            j0, f = int(j), j - int(j)
            xd = hx[j0] * (1 - f) + hx[min(j0 + 1, step)] * f
            vd = hv[j0] * (1 - f) + hv[min(j0 + 1, step)] * f
            p_sp, v_sp = x + (l0 * x + l1 * v + lam * (k0 * xd + k1 * vd)) / kp, v
        a_d = kv * (v_sp - v) + kp * (p_sp - x) + ki * i
        i = i + (p_sp - x) * dt
        a = a + (a_d - a) * dt / lag
        v = v + a * dt
        x = x + v * dt
        t = step * dt
        if 5.0 <= t < 15.0:
            early = np.maximum(early, np.abs(x))
        if t >= duration - 10.0:
            late = np.maximum(late, np.abs(x))
    return late / early


def test_the_law_s_sample_and_hold_is_in_the_sampled_margin_an_eigenvalue_on_the_unit_circle():
    """crazyflie-f over se3, the law at 50 Hz: the sampled-data loop's margin 0.7454 s (y) is above
    the continuous 0.6026 s (the held setpoint p(t_k) + a / K_p, v(t_k) also pulls the vehicle back
    towards where it was sampled), and at the margin the transition over one period has an
    eigenvalue on the unit circle. A slower law has a larger margin still (25 Hz: 0.8708 s)."""
    margin, topo, g, stack, v, lag = _whole_loop("crazyflie-f", "se3")
    r = margin.sampled_cascade_margin(topo, g, stack, v.inertia, lag, 50.0, v.mass)
    assert r["axis"] == "y" and r["margin"] == pytest.approx(0.7454, abs=1e-4)
    assert r["continuous"]["margin"] == pytest.approx(0.6026, abs=1e-4)
    resp = margin.setpoint_response(stack, v.inertia, lag, 1, v.mass)
    loops = [margin._SampledLoop(resp, stack.position[1], g.l2, g.k2, lm, 1 / 50.0) for lm in margin.loop_eigenvalues(topo)]
    rho = max(loop.radius(r["margin"]) for loop in loops)
    assert abs(rho - 1.0) < 1e-6
    assert max(loop.radius(0.99 * r["margin"]) for loop in loops) < 1.0 < max(loop.radius(1.01 * r["margin"]) for loop in loops)
    slow = margin.sampled_cascade_margin(topo, g, stack, v.inertia, lag, 25.0, v.mass)
    assert slow["margin"] == pytest.approx(0.8708, abs=1e-4) and slow["margin"] > r["margin"]


def test_the_sampled_z_loop_written_out_on_its_own_decays_below_its_margin_and_grows_above():
    """The z loop's sampled margin (0.9575 s at 50 Hz) checked by a simulation that shares nothing
    with it (no transfer functions, no matrices): every eigenvalue's mode decays at 0.95x (measured
    0.45, 0.03, 0.06 of its early peak after 40 s); at 1.05x the critical one (lambda = -4) grows
    (2.1x)."""
    margin, topo, g, stack, v, lag = _whole_loop("crazyflie-f", "se3")
    lam = margin.loop_eigenvalues(topo)
    z = margin.sampled_cascade_margin(topo, g, stack, v.inertia, lag, 50.0, v.mass)["z"]
    assert z == pytest.approx(0.9575, abs=1e-4)
    below, above = _sampled_z(g, stack, lam, 0.95 * z, 50.0, lag), _sampled_z(g, stack, lam, 1.05 * z, 50.0, lag)
    assert np.all(below < 0.7)
    assert above.max() > 1.5


def test_the_rotor_drag_at_hover_is_the_h_force_per_unit_speed():
    """The Crazyflie's rotor drag (Foerster's K_aero 9.1785e-7 N s/m per rad/s of the summed rotor
    speeds, each at the hover speed of its 27 g share): 0.206 1/s on x and y, none on z."""
    from mjquad.scenario import schema
    from mjquad.vehicles import aero

    v = sim.vehicle_spec(config.preset("crazyflie-f"))
    cfg = schema.AeroConfig(rotor_drag=True)
    p = aero.params_for(v.name, cfg, v.rotors.positions)
    d = aero.hover_damping(aero.Aerodynamics(cfg, p, 1, v.mass, 9.8), v.mass, 9.8)
    w = np.sqrt(v.mass * 9.8 / 4 / p.thrust_constant)
    np.testing.assert_allclose(d, [p.rotor_drag * 4 * w / v.mass] * 2 + [0.0], rtol=1e-6, atol=1e-12)
    assert d[0] == pytest.approx(0.206, abs=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("factor, converges", [(0.9, True), (1.1, False)])
def test_mujoco_brackets_the_sampled_margin_on_the_crazyflie_swarm(factor, converges):
    """crazyflie-swarm as it is (se3 at 500 Hz, the law at 50 Hz through 5 % packet loss, wind,
    drag, downwash, sensing noise): its margin with the hold and the rotor drag (0.206 1/s), 0.9378 s
    (y; without the drag 0.7454 s, and 0.820 s still converges). Measured: at 0.844 s t_c 21.9 s, 0.034 m at
    120 s; at 1.032 s a vehicle hits the floor (collided)."""
    from mjquad.cli.design import _rotor_drag

    margin, topo, g, stack, v, lag = _whole_loop("crazyflie-swarm", "se3")
    m = margin.sampled_cascade_margin(topo, g, stack, v.inertia, lag, 50.0, v.mass, drag=_rotor_drag(v))["margin"]
    assert m == pytest.approx(0.9378, abs=1e-4)
    r = sim.run(config.override(config.preset("crazyflie-swarm"), {"network.delay.tau": factor * m}))
    s = r.summary()
    if converges:
        assert r.status == "completed" and s["t_c"] is not None and s["final_error"] < 0.1
    else:
        assert r.status == "collided" or s["t_c"] is None


def test_mjquad_margin_gives_the_whole_loop_s_margin_and_refuses_in_one_line(capsys):
    import json

    from mjquad.cli import main

    base = ["margin", "--topology", "f", "--gains", "thesis-f-0.5", "--flight-stack", "se3"]
    assert main([*base, "--vehicle", "crazyflie2", "--motor-tau", "0.05", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["axis"] == "y" and d["margin"] == pytest.approx(0.6026, abs=1e-4) and d["flight_stack"] == "se3"
    assert main([*base[:-1], "pid", "--vehicle", "crazyflie2", "--motor-tau", "0.05", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["axis"] == "z" and d["margin"] == pytest.approx(0.7251, abs=1e-4) and "position_controller_pid.c" in d["stack_gains"]
    assert main([*base, "--vehicle", "crazyflie2", "--motor-tau", "0.05", "--outer-rate", "50", "--rotor-drag", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["sampled"]["margin"] == pytest.approx(0.9378, abs=1e-4) and d["margin"] == pytest.approx(0.7804, abs=1e-4)
    for args, needle in ((["--flight-stack", "mellinger"], "flight_stack.kind = 'mellinger'"),
                         (["--motor-tau", "0,0.05"], "--flight-stack takes one --motor-tau value"),
                         (["--vehicle", "nope"], "fleet.vehicle = 'nope'"),
                         (["--outer-rate", "-5"], "--outer-rate -5")):
        argv = [*base[:-2], *(args if args[0] == "--flight-stack" else ["--flight-stack", "se3", *args])]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert needle in err and "\n" not in err and "Traceback" not in err
    assert main([*base[:-2], "--outer-rate", "50"]) == 2  # the whole loop's setting without a stack
    assert "--outer-rate: a setting of the whole loop's margin; it needs --flight-stack" in capsys.readouterr().err
