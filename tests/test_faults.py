"""Fault schedules (mjquad.network.faults): masks, events, the acceptance runs, bad schedules."""

import dataclasses
import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from mjquad.core.errors import ConfigError
from mjquad.network import faults
from mjquad.network.delays import ConstantDelay
from mjquad.network.layer import Network
from mjquad.network.topology import case
from mjquad.scenario import config as S
from mjquad.scenario.schema import FaultConfig
from mjquad.sim import loop

F = case("f")  # channels (receiver, sender): [1,0] [1,2] [1,3] [2,0] [2,1] [2,3] [3,1] [3,2]
G = 9.8


def _events(result, kind):
    return [e for e in result.summary()["events"] if e["kind"] == kind]


# --------------------------------------------------------------------------- the gate, no physics
def _gate(*fs, n_agents=4, duration=100.0):
    sched = faults.resolve(list(fs), F.receivers, F.senders, n_agents, duration)
    return faults.Gate(F.receivers, F.senders, n_agents, sched)


def test_link_down_masks_only_its_channels_between_time_and_until():
    gate = _gate(faults.Fault(10.0, "link-down", 40.0, ((3, 1), (3, 2))))
    pos = np.zeros((4, 3))
    want_down = (F.receivers == 3)
    for t, down in ((0.0, False), (9.999, False), (10.0, True), (39.999, True), (40.0, False)):
        gate.update(t, pos)
        np.testing.assert_array_equal(~gate.up, want_down & down, err_msg=f"t = {t}")
    kinds = [(e["time"], e["kind"]) for e in gate.events]
    assert (10.0, "unreached") in kinds and (40.0, "reached") in kinds and (40.0, "recovery") in kinds


def test_leader_loss_and_motor_failure_masks():
    gate = _gate(faults.Fault(1.0, "leader-loss", 2.0), faults.Fault(3.0, "motor-failure", agent=3))
    pos = np.zeros((4, 3))
    gate.update(1.5, pos)
    np.testing.assert_array_equal(~gate.up, F.senders == 0)
    assert gate.unreached() == [1, 2, 3]
    gate.update(3.0, pos)
    np.testing.assert_array_equal(~gate.up, F.senders == 3)
    np.testing.assert_array_equal(gate.cut, [False, False, False, True])
    assert gate.unreached() == []


def test_outage_silences_every_channel_and_motor_failure_can_hold_stale_data():
    gate = _gate(faults.Fault(1.0, "outage", 2.0), faults.Fault(3.0, "motor-failure", agent=3, silence="hold"))
    pos = np.zeros((4, 3))
    gate.update(1.0, pos)
    assert not gate.up.any() and not gate.hold.any() and gate.unreached() == [1, 2, 3]
    gate.update(3.0, pos)
    np.testing.assert_array_equal(gate.hold, F.senders == 3)  # its neighbours keep its last message
    np.testing.assert_array_equal(gate.flying(), [True, True, True, False])


def test_sensor_freeze_holds_the_sensed_state_of_its_tick_then_lets_go():
    gate = _gate(faults.Fault(1.0, "sensor-freeze", 2.0, agent=2))
    pos = np.zeros((4, 3))
    states = [np.full((4, 12), float(k)) for k in range(4)]
    rates = [np.full((4, 3), -float(k)) for k in range(4)]
    seen = []
    for k, t in enumerate((0.5, 1.0, 1.5, 2.0)):
        gate.update(t, pos)
        seen.append(gate.sensed(states[k], rates[k]))
    np.testing.assert_array_equal(seen[2][0][2], states[1][2])  # frozen at t = 1.0
    np.testing.assert_array_equal(seen[2][1][2], rates[1][2])
    np.testing.assert_array_equal(seen[2][0][[0, 1, 3]], states[2][[0, 1, 3]])  # the others sense as ever
    np.testing.assert_array_equal(seen[3][0], states[3])  # recovered at 2.0
    assert [e["kind"] for e in gate.events] == ["sensor-freeze", "recovery"]


def _network(semantics="signal"):
    x0 = np.arange(48, dtype=float).reshape(4, 12)
    return Network(F.receivers, F.senders, 4, ConstantDelay(0.0), 0.01, x0, semantics=semantics), x0


@pytest.mark.parametrize("semantics", ["signal", "packet"])
def test_silent_channel_drops_the_term_or_holds_the_last_message(semantics):
    net, x0 = _network(semantics)
    up = np.ones(F.n_channels, dtype=bool)
    up[6] = False  # channel 1 -> 3
    hold = np.zeros_like(up)
    net.set_channels(np.ones_like(up), hold)
    net.publish(0.0, x0)
    net.deliver(0.0)
    net.set_channels(up, hold)  # drop: agent 3 sees its own state on it (the graph term vanishes)
    net.publish(0.01, x0 + 1.0)
    d = net.deliver(0.01)
    np.testing.assert_array_equal(d.neighbours[6], d.own[3])
    np.testing.assert_array_equal(d.neighbours[7], x0[2] + 1.0)  # 2 -> 3 still carries
    net.set_channels(up, ~up)  # hold: the last message carried (the sample of t = 0)
    net.publish(0.02, x0 + 2.0)
    d = net.deliver(0.02)
    np.testing.assert_array_equal(d.neighbours[6], x0[1])
    assert net.counters["blocked"][6] == 2 and net.counters["blocked"].sum() == 2
    assert net.counters["delivered"][6] == 1


def test_until_its_time_a_fault_changes_no_bit_of_the_run():
    base = dataclasses.replace(S.preset("thesis-f"), duration=2.0)
    plain = loop.run(base)  # (tests/test_kernel.py: the gate compiled against uncompiled)
    gated = loop.run(dataclasses.replace(base, faults=(FaultConfig(time=1.0, kind="link-down", until=1.5,
                                                                   links=((1.0, 0.0),)),)))
    i = int(np.searchsorted(plain.times, 1.0))
    np.testing.assert_array_equal(plain.states[: i + 1], gated.states[: i + 1])
    assert not np.array_equal(plain.states[i + 1 :], gated.states[i + 1 :])  # then it acts


# --------------------------------------------------------------------------- acceptance runs
@pytest.fixture(scope="module")
def link_cut():
    """Both of agent 3's channels down from 2 s to 10 s on thesis-f (60 s; unfaulted t_c is 43 s),
    physics and control at 500 Hz to halve the test's time."""
    sc = dataclasses.replace(S.preset("thesis-f"), duration=60.0, physics_rate=500.0, control_rate=500.0,
                             faults=(FaultConfig(time=2.0, kind="link-down", until=10.0, links=((3, 1), (3, 2))),))
    return loop.run(sc)


def test_link_failure_cutting_agent_3_is_reported_at_its_time_and_recovers_to_consensus(link_cut):
    r = link_cut
    assert _events(r, "unreached") == [{"time": 2.0, "kind": "unreached", "agents": [3]}]
    assert _events(r, "reached") == [{"time": 10.0, "kind": "reached", "agents": [3]}]
    assert [e["time"] for e in _events(r, "link-down")] == [2.0]
    assert [(e["time"], e["of"]) for e in _events(r, "recovery")] == [(10.0, "link-down")]
    s = r.summary()
    assert s["status"] == "completed" and s["t_c"] is not None and s["t_c"] > 10.0
    assert s["final_error"] < s["cutoff"]
    # 8 s at 500 Hz carried nothing on either channel
    assert s["channels"]["blocked"] == [0, 0, 0, 0, 0, 0, 4000, 4000]
    json.dumps(s)  # summary.json holds it


def test_cut_off_follower_brakes_to_a_stop_on_its_local_law(link_cut):
    """Cut off, agent 3's network term is zero: its chains run on the local law alone, which has
    no position gain (x, y: s (s + 1)(s + 2)(s + 3); z: s (s + 1)), so its velocity decays like
    e^-t and it stops where it is instead of joining the others."""
    r = link_cut
    i, j = np.searchsorted(r.times, [2.0, 9.0])
    v2, v9 = np.linalg.norm(r.states[i, 3, 6:9]), np.linalg.norm(r.states[j, 3, 6:9])
    assert v2 > 0.5 and v9 < 1e-2 * v2  # measured 3e-3 (e^-7 = 9e-4 times the repeated roots' polynomial terms)
    assert np.linalg.norm(r.states[j, 1, 6:9]) > 0.1  # agent 1, still reached, is still on its way


@pytest.fixture(scope="module")
def motor_failure():
    sc = dataclasses.replace(S.preset("thesis-f"), duration=40.0, physics_rate=500.0, control_rate=500.0,
                             faults=(FaultConfig(time=10.0, kind="motor-failure", agent=3),))
    return loop.run(sc)


def test_motor_failure_falls_freely_hits_the_floor_and_the_rest_converge(motor_failure):
    r = motor_failure
    s = r.summary()
    assert s["status"] == "completed"
    i = int(np.searchsorted(r.times, 10.0))
    z0, v0 = r.states[i, 3, 2], r.states[i, 3, 8]
    for dt in (0.1, 0.5, 1.0):  # zero thrust: free fall under g (force balance), 1 mm
        j = int(np.searchsorted(r.times, 10.0 + dt))
        assert r.states[j, 3, 2] == pytest.approx(z0 + v0 * dt - 0.5 * G * dt * dt, abs=1e-3)
    # then it lies on the floor (z = -2 m; the body's collision geoms hold it a few cm above), at rest
    assert -2.0 < r.states[-1, 3, 2] < -1.8
    assert np.abs(r.states[-1, 3, 6:9]).max() < 1e-3
    np.testing.assert_array_equal(r.actuators[i + 1 :, 3], 0.0)
    assert _events(r, "unreached") == []  # 1 and 2 hear the leader directly
    nf = s["network_faults"]
    assert nf["flying"] == [0, 1, 2] and nf["unreached_at_end"] == []
    assert nf["t_c_flying"] is not None and nf["final_error_flying"] < s["cutoff"]
    assert s["t_c"] is None  # the fallen agent is 12 m from the leader


# --------------------------------------------------------------------------- scenario keys, CLI
def test_faults_round_trip_toml_and_set():
    fs = (FaultConfig(time=10, kind="link-down", until=40, links=[[3, 1]]),
          FaultConfig(time=50.0, kind="motor-failure", agent=2, silence="hold"))
    sc = dataclasses.replace(S.preset("thesis-f"), faults=fs)
    assert S.from_dict(tomllib.loads(S.to_toml(sc))) == sc
    got = S.override_assignments(S.preset("thesis-f"),
                                 ['faults=[{time=10, kind="link-down", until=40, links=[[3, 1]]}]'])
    assert got.faults == fs[:1]
    assert FaultConfig.parse("link-down@10:40:3,1") == fs[0]
    assert FaultConfig.parse("motor-failure@50::2:hold") == fs[1]


@pytest.mark.parametrize("flag, message", [
    ("outage@200", "faults[0].time = 200.0: outside the run"),
    ("outage@-1", "faults[0].time = -1.0: expected a number in [0, 1e+07] s"),
    ("link-down@10:5:3,1", "faults[0].until = 5.0"),
    ("link-down@10:40:3,0", "faults[0].links: [3, 0] is not a channel"),
    ("motor-failure@30::7", "faults[0].agent = 7: unknown agent"),
    ("motor-failure@30", "faults[0].agent: missing"),
    ("outage@30::2", "faults[0].agent: given"),
    ("bogus@3", "faults[0].kind = 'bogus'"),
    ("link-down@x", "--fault 'link-down@x': expected KIND@TIME"),
])
def test_bad_fault_is_one_line_and_exit_2(flag, message, tmp_path):
    p = subprocess.run([sys.executable, "-m", "mjquad", "run", "thesis-f", "--fault", flag, "--out", str(tmp_path / "o"),
                        "-q"], capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    err = [ln for ln in p.stderr.splitlines() if "error" in ln]
    assert len(err) == 1 and message in err[0] and "Traceback" not in p.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("fs, message", [
    ([FaultConfig(time=5.0, kind="outage", until=20.0), FaultConfig(time=10.0, kind="link-down", until=30.0,
                                                                    links=((3, 1),), silence="hold")],
     "faults[1] (link-down, silence = hold) overlaps faults[0] (outage, silence = drop) on shared channels"),
    ([FaultConfig(time=5.0, kind="outage", until=20.0), FaultConfig(time=10.0, kind="outage")],
     "faults[1] (outage from 10 s) overlaps faults[0]"),
    ([FaultConfig(time=5.0, kind="motor-failure", agent=2), FaultConfig(time=10.0, kind="motor-failure", agent=2)],
     "merge them into one fault"),
])
def test_contradicting_overlaps_are_refused(fs, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        dataclasses.replace(S.preset("thesis-f"), faults=tuple(fs))


def test_overlaps_that_agree_are_accepted():
    fs = (FaultConfig(time=5.0, kind="outage", until=20.0), FaultConfig(time=10.0, kind="link-down", until=30.0,
                                                                        links=((3, 1),)),
          FaultConfig(time=20.0, kind="outage", until=25.0))  # touching end to start: no overlap
    assert len(dataclasses.replace(S.preset("thesis-f"), faults=fs).fault_schedule().faults) == 3


def test_cli_fault_flag_runs_and_lists_the_events(tmp_path):
    out = tmp_path / "r"
    p = subprocess.run([sys.executable, "-m", "mjquad", "run", "thesis-f", "--duration", "2", "--fault",
                        "link-down@0.5:1:3,1/3,2", "--out", str(out), "-q"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "t_c flying" in p.stdout and "network events" in p.stdout
    s = json.loads((out / "summary.json").read_text())
    assert [(e["time"], e["kind"]) for e in s["events"] if e["kind"] in ("unreached", "reached")] == [
        (0.5, "unreached"), (1.0, "reached")]
    assert S.load_toml(out / "scenario.toml").faults == (FaultConfig.parse("link-down@0.5:1:3,1/3,2"),)


@pytest.mark.parametrize("name", ["faults-f", "radio-f"])
def test_fault_presets_round_trip(name):
    sc = S.preset(name)
    assert S.from_dict(tomllib.loads(S.to_toml(sc))) == sc
    assert loop.make_gate(sc, S.build_topology(sc.topology)) is not None
    assert loop.make_gate(S.preset("thesis-f"), S.build_topology("f")) is None  # thesis presets: no gate


def test_streamed_run_with_faults_has_the_same_events_and_flying_metrics():
    sc = dataclasses.replace(S.preset("thesis-f"), duration=2.0,
                             faults=(FaultConfig(time=0.5, kind="motor-failure", agent=3),))
    mem, streamed = loop.run(sc).summary(), loop.run(sc, stream=True).summary()
    assert streamed["events"] == mem["events"] and streamed["network_faults"] == mem["network_faults"]
    assert mem["network_faults"]["final_error_flying"] is not None


def test_one_rotor_failure_tumbles_the_vehicle_and_it_falls_while_the_run_goes_on():
    """Rotor 0 of agent 3 stops (rotor actuation with limits): the three others cannot hold its
    attitude, it tumbles past 45 deg within 1.5 s (75 deg measured at 1.5 s) and drops more than 10 m by 4 s; the run goes on."""
    from mjquad.core import metrics

    sc = S.override_assignments(S.preset("thesis-f"), [
        "duration=4", 'fleet.actuation="rotors"', "fleet.actuator_limits=true",
        'faults=[{time = 1.0, kind = "motor-failure", agent = 3, rotor = 0}]'])
    r = loop.run(sc)
    s = r.summary()
    assert s["status"] == "completed" and s["network_faults"]["flying"] == [0, 1, 2]
    i = int(np.searchsorted(r.times, 1.0))
    cmd = r.extra["rotor_commands"]
    assert np.all(cmd[i + 1 :, 3, 0] == 0.0) and np.all(cmd[i + 1 :, 3, 1:] >= 0.0) and cmd[i + 1, 3, 1:].min() > 0.5
    tilt = np.degrees(metrics.tilt(r.states[:, 3]))
    assert tilt[: i + 1].max() < 15.0 and tilt[r.times <= 2.5].max() > 45.0  # 11 deg at 1 s: thesis-f's own manoeuvre
    assert r.states[0, 3, 2] - r.states[-1, 3, 2] > 10.0


def test_one_rotor_failure_needs_rotor_actuation():
    with pytest.raises(ConfigError, match=r"faults\[0\].rotor = 0: one rotor's failure needs fleet.actuation = 'rotors'"):
        S.override_assignments(S.preset("thesis-f"), ['faults=[{time = 1.0, kind = "motor-failure", agent = 3, rotor = 0}]'])


def test_fault_flag_names_one_rotor():
    assert FaultConfig.parse("motor-failure@30::3/0") == FaultConfig(time=30.0, kind="motor-failure", agent=3, rotor=0)
