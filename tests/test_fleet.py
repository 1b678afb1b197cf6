"""The MuJoCo fleet: layout guarantees, initial conditions, contacts, limits, actuation modes, CLI."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjquad.vehicles import fleet as F
from mjquad.vehicles import names
from mjquad.cli.app import main as cli_main
from mjquad.core.errors import ConfigError
from mjquad.scenario import config as scenario
from mjquad.scenario.overrides import override_assignments


def _spec(n=4, **kw):
    pos, eul = F.default_layout(n)
    return F.FleetSpec(positions=pos, euler=eul, **kw)


@pytest.fixture(scope="module", params=["site", "xfrc"])
def fleet(request):
    return F.build(_spec(actuation=request.param))


@pytest.fixture(scope="module")
def site_fleet():
    return F.build(_spec(actuation="site"))


def _euler_from_R(R):
    """ZYX angles (phi, theta, psi) of R = Rz Ry Rx (thesis 3.1)."""
    return np.array([np.arctan2(R[2, 1], R[2, 2]), -np.arcsin(R[2, 0]), np.arctan2(R[1, 0], R[0, 0])])


def _random_state(model, data, rng, n):
    eul = rng.uniform(-1.0, 1.0, (n, 3)) * [1.0, 1.0, np.pi]
    pos = rng.uniform([-10, -10, 0], [10, 10, 10], (n, 3))  # above the floor: no contact forces
    qpos = np.concatenate([pos, F.quat_from_euler_zyx(eul)], axis=1)
    data.qpos[:] = qpos.ravel()
    data.qvel[:] = rng.normal(0, 1, 6 * n)


def test_every_name_resolves(fleet):
    m = fleet.model
    m.geom(names.FLOOR_GEOM), m.camera(names.WORKSPACE_CAMERA), m.camera(names.FLEET_TRACK_CAMERA)
    m.key(names.HOVER_KEY)
    for i in range(fleet.n_agents):
        m.body(names.frame_body(i)), m.body(names.scoped(i, names.VEHICLE_BODY))
        m.site(names.scoped(i, names.IMU_SITE)), m.material(names.scoped(i, names.HULL_MATERIAL))
        m.joint(names.frame_body(i))
        for act in names.ACTUATORS if fleet.actuated else ():
            m.actuator(names.scoped(i, act))


def test_physics_options_from_spec():
    model = F.build(_spec(n=2, timestep=0.002, gravity=9.81, integrator="implicitfast")).model
    assert model.opt.timestep == 0.002
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    np.testing.assert_array_equal(model.opt.gravity, [0, 0, -9.81])


def test_mass_inertia_and_hover_ctrl(site_fleet):
    m = site_fleet.model
    np.testing.assert_array_equal(site_fleet.mass, 0.716)
    np.testing.assert_array_equal(site_fleet.inertia, [[0.007, 0.007, 0.012]] * 4)
    mg = m.body_mass[site_fleet.body_id] * np.linalg.norm(m.opt.gravity)
    ctrl = m.key(names.HOVER_KEY).ctrl.reshape(4, 4)
    assert np.abs(ctrl[:, 0] - mg).max() < 1e-12
    np.testing.assert_array_equal(ctrl[:, 1:], 0.0)
    np.testing.assert_array_equal(site_fleet.hover_ctrl, ctrl)


def test_hover_keyframe_hovers(site_fleet):
    data = site_fleet.make_data()
    z0 = data.qpos.reshape(4, 7)[:, 2].copy()
    for _ in range(1000):
        mujoco.mj_step(site_fleet.model, data)
    assert np.abs(data.qpos.reshape(4, 7)[:, 2] - z0).max() < 1e-6


def test_qpos_rows_are_initial_poses_and_euler_recovered():
    rng = np.random.default_rng(0)
    pos = rng.uniform(-10, 10, (5, 3))
    eul = rng.uniform(-1.2, 1.2, (5, 3)) * [1.0, 1.0, 2.5]
    spec = F.FleetSpec(positions=pos, euler=eul)
    fleet = F.build(spec)
    data = fleet.make_data()
    qpos = data.qpos.reshape(5, 7)
    np.testing.assert_array_equal(qpos, F.initial_qpos(spec))
    np.testing.assert_allclose(qpos[:, :3], pos, atol=1e-12)
    for i in range(5):
        R = data.xmat[fleet.body_id[i]].reshape(3, 3)
        np.testing.assert_allclose(_euler_from_R(R), eul[i], atol=1e-12)
        np.testing.assert_allclose(data.xpos[fleet.body_id[i]], pos[i], atol=1e-12)


def test_table_5_1_layout():
    pos, eul = F.default_layout(4)
    np.testing.assert_array_equal(pos, [[0, 0, 0], [10, 0, 10], [0, 10, 10], [0, -10, 10]])
    np.testing.assert_allclose(np.degrees(eul[:, 2]), [0, 60, 90, 120])
    pos6, _ = F.default_layout(6)  # (5.6): circle of radius 10 at z = 10
    np.testing.assert_allclose(np.hypot(pos6[1:, 0], pos6[1:, 1]), 10.0)
    np.testing.assert_allclose(pos6[1:, 2], 10.0)


def test_qvel_rows_are_world_linear_and_body_angular(fleet):
    m, n = fleet.model, fleet.n_agents
    data = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    _random_state(m, data, rng, n)
    mujoco.mj_forward(m, data)
    qvel = data.qvel.reshape(n, 6)
    vel = np.zeros(6)
    for i in range(n):
        b = fleet.body_id[i]
        mujoco.mj_objectVelocity(m, data, mujoco.mjtObj.mjOBJ_BODY, b, vel, 0)  # world frame [ang, lin]
        np.testing.assert_allclose(vel[3:], qvel[i, :3], atol=1e-12)
        np.testing.assert_allclose(data.xmat[b].reshape(3, 3).T @ vel[:3], qvel[i, 3:], atol=1e-12)


def _expected_qacc(fleet, data, thrust, torque):
    """Newton-Euler for each free rigid body: [world linear acc, body angular acc]."""
    n = fleet.n_agents
    R = data.xmat[fleet.body_id].reshape(n, 3, 3)
    w = data.qvel.reshape(n, 6)[:, 3:]
    I = fleet.inertia
    lin = R[:, :, 2] * (thrust / fleet.mass)[:, None] + fleet.model.opt.gravity
    ang = (torque - np.cross(w, I * w)) / I
    return np.concatenate([lin, ang], axis=1)


def test_ctrl_rows_are_body_thrust_and_torques(site_fleet):
    m, n = site_fleet.model, site_fleet.n_agents
    data = mujoco.MjData(m)
    rng = np.random.default_rng(2)
    _random_state(m, data, rng, n)
    thrust, torque = rng.uniform(0, 20, n), rng.normal(0, 0.5, (n, 3))
    data.ctrl.reshape(n, 4)[:] = np.concatenate([thrust[:, None], torque], axis=1)
    mujoco.mj_forward(m, data)
    np.testing.assert_allclose(data.qacc.reshape(n, 6), _expected_qacc(site_fleet, data, thrust, torque),
                               atol=1e-9)


def test_site_and_xfrc_modes_agree():
    n = 6
    site, xfrc = F.build(_spec(n, actuation="site")), F.build(_spec(n, actuation="xfrc"))
    assert xfrc.model.nu == 0 and site.model.nu == 4 * n
    d_site, d_xfrc = mujoco.MjData(site.model), mujoco.MjData(xfrc.model)
    rng = np.random.default_rng(3)
    for k in range(6):
        _random_state(site.model, d_site, rng, n)
        d_xfrc.qpos[:], d_xfrc.qvel[:] = d_site.qpos, d_site.qvel
        thrust, torque = rng.uniform(0, 20, n), rng.normal(0, 0.5, (n, 3))
        d_site.ctrl[:] = np.concatenate([thrust[:, None], torque], axis=1).ravel()
        mujoco.mj_kinematics(xfrc.model, d_xfrc)  # xmat for R
        R = d_xfrc.xmat[xfrc.body_rows] if k % 2 else d_xfrc.xmat[xfrc.body_id].reshape(n, 3, 3)  # view, copy
        F.apply_body_wrench(d_xfrc, xfrc, thrust, torque, R)
        mujoco.mj_forward(site.model, d_site)
        mujoco.mj_forward(xfrc.model, d_xfrc)
        np.testing.assert_allclose(d_xfrc.qacc, d_site.qacc, atol=1e-9)


def test_leader_colour_differs(fleet):
    m = fleet.model
    rgba = np.array([m.material(names.scoped(i, names.HULL_MATERIAL)).rgba for i in range(fleet.n_agents)])
    assert not np.allclose(rgba[0], rgba[1])
    np.testing.assert_array_equal(rgba[1:], np.broadcast_to(rgba[1], rgba[1:].shape))
    np.testing.assert_allclose(rgba[0], F.LEADER_RGBA)


@pytest.mark.parametrize("contacts, expect_any", [(False, False), (True, True)])
def test_vehicle_contacts(contacts, expect_any):
    spec = F.FleetSpec(positions=[[0, 0, 5], [0.05, 0, 5.02]], vehicle_contacts=contacts)
    fleet = F.build(spec)
    data = fleet.make_data()
    assert (data.ncon > 0) == expect_any


def test_vehicle_touches_floor():
    fleet = F.build(F.FleetSpec(positions=[[0, 0, -1.95]]))  # hull half-height 0.06 below a floor at -2
    data = fleet.make_data()
    floor = fleet.model.geom(names.FLOOR_GEOM).id
    assert data.ncon > 0 and floor in set(data.contact.geom.ravel())


@pytest.mark.parametrize("limits", [False, True])
def test_actuator_limits_switch(limits):
    model = F.build(_spec(2, actuator_limits=limits)).model
    np.testing.assert_array_equal(model.actuator_ctrllimited, int(limits))
    np.testing.assert_allclose(model.actuator_ctrlrange[0], [0, 24.0128])


@pytest.mark.parametrize(
    "kw, fragment",
    [
        (dict(positions=np.zeros((0, 3))), "positions"),
        (dict(positions=np.zeros((2, 2))), "positions"),
        (dict(positions=[[0, 0, np.nan]]), "positions"),
        (dict(positions=np.zeros((2, 3)), euler=np.zeros((3, 3))), "euler"),
        (dict(positions=np.zeros((1, 3)), timestep=0.0), "timestep"),
        (dict(positions=np.zeros((1, 3)), gravity=-9.8), "gravity"),
        (dict(positions=np.zeros((1, 3)), integrator="RK45"), "integrator"),
        (dict(positions=np.zeros((1, 3)), actuation="propellers"), "actuation"),
        (dict(positions=np.zeros((1, 3)), vehicle="blimp"), "fleet.vehicle = 'blimp': unknown vehicle; expected one of"),
    ],
)
def test_bad_spec_is_a_one_line_config_error(kw, fragment):
    with pytest.raises(ConfigError, match=fragment) as info:
        F.FleetSpec(**kw)
    assert "\n" not in str(info.value)


def test_write_xml_compiles_in_plain_mujoco(tmp_path):
    spec = _spec(3)
    path = tmp_path / "fleet.xml"
    F.write_xml(spec, path)
    model = mujoco.MjModel.from_xml_path(str(path))
    built = F.build(spec).model
    assert (model.nq, model.nv, model.nu, model.nbody) == (built.nq, built.nv, built.nu, built.nbody)


def _run_model(sc):
    """The compiled model a run of ``sc`` steps (mismatch applied as the run applies it)."""
    from mjquad.sim import loop

    lp = loop._Loop(loop.resolve(sc), None)
    return lp.plant.model


@pytest.mark.parametrize("name, sets", [
    ("thesis-f", []),
    ("thesis-f-realistic", []),  # rotors, lag, limits, [mismatch] of the inertia
    ("thesis-f", ["mismatch.mass=0.05", "mismatch.spread=0.02", "mismatch.com_spread=0.004"]),  # drawn per vehicle
    ("crazyflie-f", ["fleet.vehicle_contacts=true"]),
    ("thesis-ring6", ["fleet.transmission=xfrc"]),
])
def test_cli_model_writes_the_compiled_model_a_run_of_the_scenario_steps(name, sets, tmp_path, capsys):
    out = tmp_path / "f.xml"
    argv = ["model", name, "-o", str(out)] + [x for kv in sets for x in ("--set", kv)]
    assert cli_main(argv) == 0
    written = mujoco.MjModel.from_xml_path(str(out))
    ran = _run_model(override_assignments(scenario.preset(name), sets))
    for f in ("nq", "nv", "nu", "na", "nbody", "ngeom", "nsensor"):
        assert getattr(written, f) == getattr(ran, f), f
    for f in ("body_mass", "body_inertia", "body_ipos", "actuator_gear", "actuator_dynprm", "actuator_ctrlrange",
              "actuator_ctrllimited", "geom_contype", "geom_conaffinity"):
        np.testing.assert_allclose(getattr(written, f), getattr(ran, f), rtol=1e-12, atol=1e-15, err_msg=f)
    assert (written.opt.timestep, written.opt.integrator) == (ran.opt.timestep, ran.opt.integrator)
    # plain mj_step runs it from the hover keyframe
    d = mujoco.MjData(written)
    mujoco.mj_resetDataKeyframe(written, d, 0)
    mujoco.mj_step(written, d, 10)
    assert np.isfinite(d.qpos).all()


@pytest.mark.parametrize("argv, words", [
    (["model", "nope", "-o", "f.xml"], "scenario 'nope'"),
    (["model", "thesis-f", "-o", "f.mjb"], "ending in .xml"),
    (["model", "thesis-f", "-o", "no/such/f.xml"], "does not exist"),
    (["model", "thesis-f", "-o", "f.xml", "--plant", "reference"], "plant = 'reference'"),
    (["model", "thesis-f", "-o", "f.xml", "--set", "fleet.transmission=wires"], "fleet.transmission"),
])
def test_cli_model_bad_input_exit_2(argv, words, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli_main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_cli_model_keeps_an_existing_file_without_force(tmp_path, capsys):
    out = tmp_path / "f.xml"
    out.write_text("mine")
    assert cli_main(["model", "thesis-f", "-o", str(out)]) == 2
    assert out.read_text() == "mine" and "--force" in capsys.readouterr().err
    assert cli_main(["model", "thesis-f", "-o", str(out), "--force"]) == 0
    assert mujoco.MjModel.from_xml_path(str(out)).nbody == 9


def test_fleet_track_camera_follows_the_fleet_centre(site_fleet):
    m = site_fleet.model
    data = site_fleet.make_data()
    cam = m.camera(names.FLEET_TRACK_CAMERA).id
    offset = data.cam_xpos[cam] - data.subtree_com[0]
    data.qpos.reshape(4, 7)[:, :3] += [3.0, -2.0, 1.0]
    mujoco.mj_forward(m, data)
    np.testing.assert_allclose(data.cam_xpos[cam] - data.subtree_com[0], offset, atol=1e-12)
    np.testing.assert_allclose(data.subtree_com[0], 
                               np.mean(site_fleet.spec.positions, axis=0) + [3.0, -2.0, 1.0], atol=1e-12)


def test_cli_model_help_shows_an_example(capsys):
    with pytest.raises(SystemExit) as info:
        cli_main(["model", "--help"])
    assert info.value.code == 0
    assert "mjquad model thesis-f -o fleet.xml" in capsys.readouterr().out
