"""The vehicle asset and the scene: parameters, hover, classes, names (plain mujoco only)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjquad.vehicles import names

# DESIGN.md / RotorS hummingbird.xacro
MASS, INERTIA, ARM = 0.716, (0.007, 0.007, 0.012), 0.17
K_T, C_M, W_MAX, G = 8.54858e-6, 0.016, 838.0, 9.8
F_MAX = K_T * W_MAX**2  # one rotor at its speed limit [N]


@pytest.fixture(scope="module")
def vehicle():
    return mujoco.MjModel.from_xml_path(str(names.VEHICLE_XML))


@pytest.fixture(scope="module")
def scene():
    return mujoco.MjModel.from_xml_path(str(names.SCENE_XML))


def test_mass_and_inertia_are_the_parameters(vehicle):
    body = vehicle.body(names.VEHICLE_BODY)
    assert body.mass[0] == MASS
    np.testing.assert_array_equal(body.inertia, INERTIA)
    np.testing.assert_array_equal(body.ipos, 0.0)  # centre of mass at the body origin
    np.testing.assert_array_equal(vehicle.site(names.IMU_SITE).pos, body.ipos)


@pytest.mark.parametrize("which", ["vehicle", "scene"])
def test_hover_ctrl_is_m_g(which, request):
    model = request.getfixturevalue(which)
    mass = model.body_subtreemass[0]  # world subtree = the one vehicle
    g = np.linalg.norm(model.opt.gravity)
    ctrl = model.key(names.HOVER_KEY).ctrl
    assert abs(ctrl[0] - mass * g) < 1e-12
    np.testing.assert_array_equal(ctrl[1:], 0.0)


def test_options_are_the_thesis_physics(vehicle, scene):
    for model in (vehicle, scene):
        assert model.opt.timestep == 0.001
        assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
        np.testing.assert_array_equal(model.opt.gravity, [0, 0, -G])


def test_scene_hover_keyframe_hovers(scene):
    data = mujoco.MjData(scene)
    mujoco.mj_resetDataKeyframe(scene, data, scene.key(names.HOVER_KEY).id)
    z0 = data.qpos[2]
    for _ in range(round(1.0 / scene.opt.timestep)):
        mujoco.mj_step(scene, data)
    assert abs(data.qpos[2] - z0) < 1e-6
    assert np.abs(data.qpos[:3] - scene.key(names.HOVER_KEY).qpos[:3]).max() < 1e-6


def test_ctrl_ranges_follow_from_rotor_limits(vehicle):
    expected = {
        "thrust": (0.0, 4 * F_MAX),
        "roll": (-ARM * F_MAX, ARM * F_MAX),  # plus frame: one rotor full, the opposite off
        "pitch": (-ARM * F_MAX, ARM * F_MAX),
        "yaw": (-C_M * 2 * F_MAX, C_M * 2 * F_MAX),  # the two co-rotating rotors full
    }
    for name, (lo, hi) in expected.items():
        act = vehicle.actuator(name)
        assert act.ctrllimited[0] == 1
        np.testing.assert_allclose(act.ctrlrange, (lo, hi), atol=1e-4)  # 6 significant digits in the XML


def test_actuators_are_body_frame_site_motors(vehicle):
    site = vehicle.site(names.IMU_SITE).id
    for k, name in enumerate(names.ACTUATORS):
        act = vehicle.actuator(name)
        assert act.id == k and act.trntype[0] == mujoco.mjtTrn.mjTRN_SITE and act.trnid[0] == site
        expected = np.zeros(6)
        expected[2 if k == 0 else 2 + k] = 1.0
        np.testing.assert_array_equal(act.gear, expected)


def test_visual_and_collision_classes(vehicle):
    visual = [g for g in range(vehicle.ngeom) if vehicle.geom_group[g] == 2]
    collision = [g for g in range(vehicle.ngeom) if vehicle.geom_group[g] == 3]
    assert len(visual) >= 7 and len(collision) >= 1 and len(visual) + len(collision) == vehicle.ngeom
    assert all(vehicle.geom_contype[g] == 0 and vehicle.geom_conaffinity[g] == 0 for g in visual)
    assert all(vehicle.geom_contype[g] == 2 and vehicle.geom_conaffinity[g] == 0 for g in collision)


def test_scene_floor_cameras_and_framebuffer(scene):
    floor = scene.geom(names.FLOOR_GEOM)
    assert floor.type[0] == mujoco.mjtGeom.mjGEOM_PLANE and floor.pos[2] == -2.0
    assert floor.contype[0] == 1 and floor.conaffinity[0] == 2
    assert scene.cam_mode[scene.camera(names.WORKSPACE_CAMERA).id] == mujoco.mjtCamLight.mjCAMLIGHT_FIXED
    assert scene.cam_mode[scene.camera(names.TRACK_CAMERA).id] == mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    assert scene.vis.global_.offwidth >= 1280 and scene.vis.global_.offheight >= 720
    assert scene.nlight >= 1 and any(scene.tex_type == mujoco.mjtTexture.mjTEXTURE_SKYBOX)


def test_workspace_camera_sees_the_thesis_workspace(scene):
    """Every corner of x, y in [-10, 10], z in [0, 10] lies inside the fixed camera's frustum."""
    data = mujoco.MjData(scene)
    mujoco.mj_forward(scene, data)
    cam = scene.camera(names.WORKSPACE_CAMERA).id
    pos, rot = data.cam_xpos[cam], data.cam_xmat[cam].reshape(3, 3)
    half = np.radians(scene.cam_fovy[cam]) / 2
    for corner in np.array(np.meshgrid([-10, 10], [-10, 10], [0, 10])).reshape(3, -1).T:
        local = rot.T @ (corner - pos)  # camera looks along -z
        assert local[2] < 0
        assert abs(local[1] / -local[2]) < np.tan(half)  # vertical
        assert abs(local[0] / -local[2]) < np.tan(half) * 16 / 9  # horizontal, 16:9


def test_standalone_names_resolve(vehicle, scene):
    vehicle.body(names.VEHICLE_BODY), vehicle.site(names.IMU_SITE), vehicle.key(names.HOVER_KEY)
    vehicle.material(names.HULL_MATERIAL)
    for act in names.ACTUATORS:
        vehicle.actuator(act)
        scene.actuator(names.STANDALONE_PREFIX + act)
    scene.body(names.STANDALONE_BODY), scene.body(names.STANDALONE_PREFIX + names.VEHICLE_BODY)
    scene.geom(names.FLOOR_GEOM), scene.key(names.HOVER_KEY)
    assert scene.jnt_type[scene.body(names.STANDALONE_BODY).jntadr[0]] == mujoco.mjtJoint.mjJNT_FREE
