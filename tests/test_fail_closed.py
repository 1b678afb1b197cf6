"""Failing closed: a stage's non-finite output stops the run with a status that names the stage, the
agent and the time; MuJoCo's warnings are counted into the summary (never only printed), and the
ones after which the physics is not what was asked for stop the run; the partial result is saved."""

import dataclasses
import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from mjquad.core.errors import ConfigError
from mjquad.core.result import Result
from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim
from mjquad.vehicles import mjwarnings


def _short(name="thesis-f", duration=3.0, **kw):
    return dataclasses.replace(scenario.preset(name), duration=duration, **kw)


def _breaking(value, at=1.0, agent=2):
    """A user's controller: the thesis law, whose thrust for ``agent`` becomes ``value`` from ``at`` s."""

    def factory(ctx):
        from mjquad.control.thesis import ThesisController

        inner = ThesisController(ctx)

        def law(t, m, d, nu):
            w = inner(t, m, d, nu)
            if t >= at:
                w.actuators[agent, 0] = value
            return w

        return law

    return factory


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("plant", ["mujoco", "reference"])
def test_a_controller_s_non_finite_thrust_fails_the_run_naming_the_controller_agent_and_time(value, plant, tmp_path,
                                                                                             capfd):
    r = sim.run(_short(), plant=plant, controller=_breaking(value))
    assert r.status == "failed"
    assert r.status_time == pytest.approx(1.0, abs=1e-12)
    assert "the controller" in r.reason and "agent 2" in r.reason and "t = 1 s" in r.reason, r.reason
    # the samples up to the failure are there and finite, and none of the bad command was applied
    assert r.times[-1] == pytest.approx(1.0, abs=1e-12)
    assert np.isfinite(r.states).all()
    assert r.meta["mujoco_warnings"] == {}
    out = r.save(tmp_path / "run")
    back = Result.load(out)
    assert back.status == "failed" and back.reason == r.reason
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and s["mujoco_warnings"] == {}
    err = capfd.readouterr().err
    assert "WARNING" not in err and "RuntimeWarning" not in err, err


def test_a_huge_finite_command_is_mujoco_s_bad_ctrl_a_divergence_with_its_count_not_a_completed_run(capfd):
    r = sim.run(_short(), controller=_breaking(1e12))  # finite: passes our check, MuJoCo refuses it
    assert r.status == "diverged"
    assert "mjWARN_BADCTRL" in r.reason
    # MuJoCo counts the bad control in each physics step of the tick it was held for
    assert r.meta["mujoco_warnings"]["mjWARN_BADCTRL"] >= 1
    assert r.status_time == pytest.approx(1.0, abs=2e-3)  # stopped at the next tick (1 kHz)
    assert any("CTRL" in m for m in r.meta["mujoco_warning_text"])
    assert "CTRL" not in capfd.readouterr().err  # captured, not printed


def test_the_same_run_without_the_fault_completes_with_no_warnings():
    r = sim.run(_short(), controller=_breaking(np.nan, at=1e9))
    assert r.status == "completed"
    assert r.meta["mujoco_warnings"] == {} and r.meta["mujoco_warning_text"] == []


def test_the_cli_saves_the_failed_run_and_exits_zero(tmp_path):
    plugin = tmp_path / "nanlaw.py"
    plugin.write_text(
        "import numpy as np\n"
        "from mjquad.control.registry import CONTROLLERS\n"
        "from mjquad.control.thesis import ThesisController\n"
        "@CONTROLLERS.register('nan-after-1s')\n"
        "class NanLaw(ThesisController):\n"
        "    def __call__(self, t, m, d, nu):\n"
        "        w = super().__call__(t, m, d, nu)\n"
        "        if t >= 1.0:\n"
        "            w.actuators[3, 1] = np.nan\n"
        "        return w\n")
    code = ("import sys; sys.path.insert(0, %r); import nanlaw; from mjquad.cli import main; "
            "sys.exit(main(['run', 'thesis-f', '--set', 'duration=2', '--set', 'controller=nan-after-1s', "
            "'--out', %r]))") % (str(tmp_path), str(tmp_path / "out"))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr and "WARNING" not in p.stderr, p.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["status"] == "failed" and "agent 3" in s["reason"] and "t = 1 s" in s["reason"]


def test_fatal_warnings_name_their_warning_and_counts_read_every_counter():
    number = np.zeros(len(mjwarnings.NAMES) + 1, dtype=np.int64)
    assert mjwarnings.reason(number) == "" and mjwarnings.counts(number) == {}
    number[int(mujoco.mjtWarning.mjWARN_CNSTRFULL)] = 3
    assert "mjWARN_CNSTRFULL" in mjwarnings.reason(number)
    assert mjwarnings.counts(number) == {"mjWARN_CNSTRFULL": 3}
    number[int(mujoco.mjtWarning.mjWARN_INERTIA)] = 1  # reported, but not a reason to stop
    assert mjwarnings.counts(number) == {"mjWARN_INERTIA": 1, "mjWARN_CNSTRFULL": 3}
    assert "mjWARN_INERTIA" not in mjwarnings.reason(number)


def test_a_capture_restores_mujoco_s_own_handler_and_collects_only_its_thread_s_warnings():
    before = mujoco.get_mju_user_warning()
    m = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><freejoint/><geom size=".1"/><site name="s"/></body></worldbody>'
        '<actuator><motor site="s"/></actuator></mujoco>')
    d = mujoco.MjData(m)
    with mjwarnings.captured() as outer:
        with mjwarnings.captured() as inner:
            d.ctrl[0] = np.nan
            mujoco.mj_step(m, d)
        assert len(inner) == 1 and "CTRL" in inner[0] and outer == []
    assert mujoco.get_mju_user_warning() is before


def test_mujoco_raising_in_mj_step_fails_the_run_with_its_samples_saved(tmp_path):
    """A user's plant whose model MuJoCo refuses mid-run (an integrator it does not know: mju_error
    in mj_step, raised by the bindings as FatalError): status 'failed', the samples up to it kept."""
    from mjquad.vehicles import fleet
    from mjquad.vehicles.mujoco_plant import MujocoPlant, fleet_spec
    from mjquad.vehicles.registry import PLANTS

    class BreaksAtOneSecond(MujocoPlant):
        def step(self, n):
            if self.data.time >= 1.0:
                self.model.opt.integrator = 77  # not an mjtIntegrator
            super().step(n)

    name = "test-breaks-at-1s"
    if name not in PLANTS:
        PLANTS.register(name, lambda ctx: BreaksAtOneSecond(fleet.build_cached(fleet_spec(ctx)), ctx.allocation))
    r = sim.run(_short(), plant=name)
    assert r.status == "failed"
    assert "MuJoCo error in mj_step" in r.reason and "invalid integrator" in r.reason, r.reason
    assert r.status_time == pytest.approx(1.0, abs=2e-3)
    assert r.times[-1] == pytest.approx(1.0, abs=2e-3) and np.isfinite(r.states).all()
    back = Result.load(r.save(tmp_path / "run"))
    assert back.status == "failed" and back.times.size == r.times.size


def test_mujoco_warnings_inside_compiled_chunks_on_threads_reach_each_run_s_own_summary(capfd):
    # network gains of 1e13: the first command is ~1e14 N, beyond MuJoCo's 1e10: mjWARN_BADCTRL
    base = _short(duration=1.0, gains="k2=1e13,1e13;k4=0.7886,1.4242,0.6958,0.1174")
    assert sim._Loop(sim.resolve(base), None).fused is not None  # the compiled chunks (GIL released)
    runs = sim.run_many([dataclasses.replace(base, seed=i) for i in range(4)], threads=2)
    for r in runs:
        assert r.status == "diverged" and "mjWARN_BADCTRL" in r.reason
        assert r.meta["mujoco_warnings"] == runs[0].meta["mujoco_warnings"]  # the same run, the same count
        assert r.meta["mujoco_warnings"]["mjWARN_BADCTRL"] >= 1
        assert len(r.meta["mujoco_warning_text"]) == 1 and "CTRL" in r.meta["mujoco_warning_text"][0]
    assert "CTRL" not in capfd.readouterr().err


@pytest.mark.parametrize("name, key, value, stage, patch", [
    ("rendezvous-avoid", "safety.distance", 1e300, "the safety filter ([safety])",
     ("mjquad.control.safety", "SafetyFilter", "correction")),
    ("thesis-f-realistic", "wind.sigma", 1e300, "the aerodynamics ([aero] and [wind])",
     ("mjquad.vehicles.wind", "Wind", "current")),
])
def test_an_absurd_value_is_refused_and_a_stage_s_non_finite_output_fails_the_run_naming_it(name, key, value, stage,
                                                                                            patch, monkeypatch, capfd):
    """1e300 m or m/s is outside the key's physical range: refused before anything runs. A stage
    whose arithmetic does overflow (made to, here: its output times inf) fails the run naming that
    stage, its agent and the time, not a downstream symptom, and numpy says nothing on stderr."""
    import importlib

    from mjquad.scenario.overrides import override

    with pytest.raises(ConfigError, match=rf"{key.replace('.', '[.]')} = 1e\+300: expected a number in [(\[]0, "):
        override(_short(name, duration=1.0), {key: value})
    module, cls, method = patch
    owner = getattr(importlib.import_module(module), cls)
    real = getattr(owner, method)
    def overflowing(*a, **k):  # the stage's output (a quiet filter's None: no correction) times inf
        out = real(*a, **k)
        return (np.zeros((a[2].shape[0], 3)) if out is None else out) * np.inf

    monkeypatch.setattr(owner, method, overflowing)
    r = sim.run(_short(name, duration=1.0))
    assert r.status == "failed", (r.status, r.reason)
    assert r.reason.startswith(stage) and "agent" in r.reason and "t = " in r.reason, r.reason
    err = capfd.readouterr().err
    assert "RuntimeWarning" not in err and "overflow" not in err, err


# -- MuJoCo raising inside compiled code: the guarded step (mjquad/sim/guard.py) -------------------
def _tiny():
    m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/><geom size=".1"/></body></worldbody>'
                                       '</mujoco>')
    return m, mujoco.MjData(m)


def test_the_guarded_step_steps_as_mj_step_and_turns_an_mju_error_into_the_bindings_message():
    from mjquad.sim import guard

    assert guard.address() is not None, guard.unavailable()
    m, d = _tiny()
    m2, d2 = _tiny()
    ctx = guard.context()
    assert guard.guarded_step(m, d, 25, ctx) == 0
    mujoco.mj_step(m2, d2, 25)
    assert d.time == d2.time and np.array_equal(d.qpos, d2.qpos)  # the same C mj_step, called 25 times
    m.opt.integrator = m2.opt.integrator = 77  # not an mjtIntegrator: mju_error in mj_step
    assert guard.guarded_step(m, d, 3, ctx) == 1
    with pytest.raises(mujoco.FatalError) as bindings:
        mujoco.mj_step(m2, d2)
    assert guard.message(ctx) == str(bindings.value) == "mj_step: invalid integrator"
    # the previous handler is back: the bindings still raise their own error afterwards
    with pytest.raises(mujoco.FatalError, match="invalid integrator"):
        mujoco.mj_step(m, d)


def test_the_guarded_step_passes_mujoco_s_warnings_to_the_handler_that_was_active():
    from mjquad.sim import guard

    m, d = _tiny()
    d.qvel[0] = np.nan
    with mjwarnings.captured() as seen:
        assert guard.guarded_step(m, d, 1, guard.context()) == 0
    assert len(seen) == 1 and "QVEL" in seen[0]
    assert d.warning[int(mujoco.mjtWarning.mjWARN_BADQVEL)].number == 1


@pytest.fixture
def breaks_at_one_second():
    """``install(nbody)``: MuJoCo's control callback (a user's, called inside mj_step) makes the
    fleet models of ``nbody`` bodies invalid from t = 1 s, so the mj_step of that tick ends in
    mju_error. Installed once the models are built (the bindings cannot call a Python callback
    while a model compiles) and removed after the test."""

    def install(nbody):
        def callback(m, d):
            if d.time >= 1.0 and m.nbody == nbody:
                m.opt.integrator = 77

        mujoco.set_mjcb_control(callback)

    yield install
    mujoco.set_mjcb_control(None)


def _ticked(sc, **kw):
    """``sc`` ticked from Python (a watched run: never in chunks), mj_step through the bindings."""
    return sim.run(sc, watch=lambda view: None, **kw)


def test_mujoco_raising_inside_the_compiled_chunks_fails_the_run_as_the_bindings_do(breaks_at_one_second, tmp_path):
    sc = _short()
    loop = sim._Loop(sim.resolve(sc), None)
    assert loop.fused is not None and loop.fused.chunks  # compiled chunks: mj_step called from compiled code
    breaks_at_one_second(loop.plant.model.nbody)
    compiled, ticked = sim.run(sc), _ticked(sc)
    for r in (compiled, ticked):
        assert r.status == "failed"
        assert r.reason == "MuJoCo error in mj_step: mj_step: invalid integrator", r.reason
        assert r.status_time == pytest.approx(1.0, abs=2e-3)
        assert r.times[-1] == pytest.approx(1.0, abs=2e-3) and np.isfinite(r.states).all()
    assert compiled.status_time == ticked.status_time and compiled.times.size == ticked.times.size
    assert np.array_equal(compiled.states, ticked.states)  # the same code, stepped from C or from Python
    back = Result.load(compiled.save(tmp_path / "run"))
    assert back.status == "failed" and back.reason == compiled.reason and back.times.size == compiled.times.size


def test_on_threads_only_the_fleet_mujoco_refuses_fails(breaks_at_one_second):
    from mjquad.scenario.overrides import override

    good, bad = override(_short(), {"topology": "ring:6", "initial.preset": "sphere-5.6"}), _short()
    sizes = [sim._Loop(sim.resolve(s), None).plant.model.nbody for s in (good, bad)]
    assert sizes[0] != sizes[1]
    breaks_at_one_second(sizes[1])
    runs = sim.run_many([good, bad, good, bad], threads=2)
    assert [r.status for r in runs] == ["completed", "failed", "completed", "failed"], [r.reason for r in runs]
    assert all("invalid integrator" in r.reason for r in runs[1::2])
    assert runs[0].times.size == runs[2].times.size and np.array_equal(runs[0].states, runs[2].states)


def test_without_the_guard_the_compiled_tick_steps_through_the_bindings_and_says_so_once(monkeypatch, capfd):
    from mjquad.sim import guard

    monkeypatch.setattr(guard, "_built", [(None, None, "OSError: no _setjmp here")])
    monkeypatch.setattr(sim, "_said", set())
    loops = [sim._Loop(sim.resolve(_short(duration=0.2)), None) for _ in range(2)]
    assert all(lp.fused is not None and not lp.fused.chunks for lp in loops)  # ticked from Python
    err = capfd.readouterr().err.strip().splitlines()
    assert err == ["mjquad: MuJoCo's errors cannot be caught in compiled code here (RuntimeError: OSError: no "
                   "_setjmp here); the compiled tick steps through the bindings instead"], err
    r = sim.run(_short(duration=0.2))
    assert r.status == "completed"
    monkeypatch.undo()
    assert np.array_equal(r.states, sim.run(_short(duration=0.2)).states)  # the chunks' bits


@pytest.mark.parametrize("error", [ValueError, KeyboardInterrupt])
def test_a_mujoco_callback_s_exception_inside_the_compiled_chunks_is_what_the_bindings_give(error):
    """A user's mjcb_control raising inside mj_step: the bindings raise it out of mj_step (a run
    ticked from Python), and the compiled chunks raise the same exception; a KeyboardInterrupt then
    ends the run as interrupted, with the samples before its chunk."""
    sc = _short()
    loop = sim._Loop(sim.resolve(sc), None)
    assert loop.fused is not None and loop.fused.chunks
    nbody = loop.plant.model.nbody

    def callback(m, d):
        if d.time >= 1.0 and m.nbody == nbody:
            raise error("a user's callback")

    mujoco.set_mjcb_control(callback)
    try:
        outcomes = []
        for run in (sim.run, _ticked):  # in compiled chunks, and ticked from Python through the bindings
            if error is ValueError:
                with pytest.raises(ValueError, match="a user's callback"):
                    run(sc)
            else:
                r = run(sc)
                assert r.status == "interrupted" and np.isfinite(r.states).all()
                outcomes.append(r.times[-1])
    finally:
        mujoco.set_mjcb_control(None)
    if outcomes:
        assert 0.98 <= outcomes[1] <= 1.0 and 0.0 < outcomes[0] <= outcomes[1]  # the last record before 1 s


def test_a_guarded_step_inside_another_keeps_each_one_s_errors_and_warnings():
    """A callback of the outer step runs a guarded step of another model (a warning there reaches
    the capture, once); the outer step's own mju_error is still caught, with its message."""
    from mjquad.sim import guard

    m, d = _tiny()
    m2, d2 = _tiny()
    inner = guard.context()

    def callback(model, data):
        if model._address == m._address:
            d2.qvel[0] = np.nan
            assert guard.guarded_step(m2, d2, 1, inner) == 0
            model.opt.integrator = 77  # the outer step fails after its callback

    with mjwarnings.captured() as seen:
        mujoco.set_mjcb_control(callback)
        try:
            outer = guard.context()
            assert guard.guarded_step(m, d, 1, outer) == 1
        finally:
            mujoco.set_mjcb_control(None)
    assert guard.message(outer) == "mj_step: invalid integrator"
    assert len(seen) == 1 and "QVEL" in seen[0]
