"""Physical collisions: the collision geometry, contact events read from MuJoCo, the
``collided`` status and its exit code."""

import dataclasses
import json
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from mjquad.scenario import config as S
from mjquad.sim import loop as sim
from mjquad.vehicles import contacts, fleet as fleet_mod
from mjquad.vehicles.registry import vehicle

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def test_collision_geometry_is_hull_arms_and_four_rotor_disks():
    m = mujoco.MjModel.from_xml_path(str(vehicle("hummingbird").vehicle_xml))
    col = [m.geom(g) for g in range(m.ngeom) if m.geom_group[g] == 3]
    names = sorted(g.name for g in col)
    assert names == sorted(["hull_collision", "arm_x_collision", "arm_y_collision", "rotor_front_collision",
                            "rotor_left_collision", "rotor_back_collision", "rotor_right_collision"])
    disks = [g for g in col if g.name.startswith("rotor_")]
    tips = [np.hypot(*g.pos[:2]) + g.size[0] for g in disks]
    np.testing.assert_allclose(tips, vehicle("hummingbird").radius)  # the disks reach the rotor tips, 0.27 m
    assert all(m.geom_contype[g.id] == 2 and m.geom_conaffinity[g.id] == 0 for g in col)


def _pair(distance: float, contacts_on: bool = True, z: float = 1.0):
    spec = fleet_mod.FleetSpec(positions=[[0, 0, z], [distance, 0, z]], vehicle_contacts=contacts_on)
    f = fleet_mod.build(spec)
    data = f.make_data()
    mon = contacts.ContactMonitor(f.model, data, contacts.agent_of_body(f.model, f.body_id),
                                  data.qvel.reshape(-1, 6), 1e-3)
    return f, data, mon


def test_no_contact_between_vehicles_apart_or_with_contacts_off():
    for d, on in ((0.6, True), (0.3, False)):  # rotor tips 0.27 m: 0.6 apart never touch
        f, data, mon = _pair(d, on)
        data.ctrl[:] = f.hover_ctrl.ravel()
        for k in range(20):
            mujoco.mj_step(f.model, data)
            mon.tick(k * 1e-3)
        assert mon.summary()["contact_events"] == 0


def test_two_vehicles_closing_make_one_event_with_speed_and_impulse():
    f, data, mon = _pair(0.6)
    data.ctrl[:] = f.hover_ctrl.ravel()
    data.qvel.reshape(2, 6)[0, 0], data.qvel.reshape(2, 6)[1, 0] = 0.5, -0.5  # closing at 1 m/s
    for k in range(200):
        mujoco.mj_step(f.model, data)
        mon.tick((k + 1) * 1e-3)
    s = mon.summary()
    assert s["vehicle_contacts_count"] >= 1 and s["floor_contacts_count"] == 0
    ev = s["collision_events"][0]
    assert ev["bodies"] == [1, 0] and ev["collision"]
    # first touch when the rotor disks meet: centres 2 x 0.27 m apart, after (0.6 - 0.54) / 1 s
    assert ev["time"] == pytest.approx(0.06, abs=0.003)
    assert ev["relative_speed"] == pytest.approx(1.0, rel=0.05)
    assert ev["impulse"] > 0
    assert s["first_collision_time"] == ev["time"] and s["collision_pairs"] == [[1, 0]]


def test_a_vehicle_dropped_on_the_floor_is_a_floor_collision():
    f, data, mon = _pair(5.0, z=-1.8)  # floor at z = -2 m
    data.ctrl[:] = 0.0  # rotors off (the hover keyframe holds m g)
    for k in range(400):  # no thrust: it falls 0.2 m - hull half-height in about 0.17 s
        mujoco.mj_step(f.model, data)
        mon.tick((k + 1) * 1e-3)
    s = mon.summary()
    assert s["floor_contacts_count"] >= 2 and s["collision_events"][0]["bodies"][1] == "floor"
    assert s["collision_events"][0]["collision"] and s["first_collision_time"] < 0.3


def test_thesis_f_with_contacts_collides_and_reports_it(tmp_path):
    sc = dataclasses.replace(S.preset("thesis-f"), duration=9.0, fleet=S.FleetConfig(vehicle_contacts=True))
    r = sim.run(sc)
    s = r.summary()
    assert s["status"] == "collided" and s["status_time"] == pytest.approx(7.323, abs=1e-9)  # the tick the contact sensor first finds it
    assert s["collision_count"] >= 1 and s["first_collision_time"] == s["status_time"]
    assert [2, 1] in s["collision_pairs"] and "agent 2 hit agent 1" in s["reason"]
    assert s["collision_events"][0]["relative_speed"] > contacts.COLLISION_SPEED
    assert s["min_separation_control_rate"] < s["safety_distance"] and s["time_below_safety_distance"] > 0
    # the same figures in the saved summary.json
    r.save(tmp_path / "r")
    saved = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert saved["status"] == "collided" and saved["collision_pairs"] == s["collision_pairs"]
    # the renderer flashes red at the contact: red pixels just after it, none just before
    from PIL import Image

    from mjquad.viz import render

    def red(t):
        img = np.asarray(Image.open(render.render_still(r, t, tmp_path / f"{t}.png"))).astype(int)
        return int(((img[..., 0] > 180) & (img[..., 1] < 90) & (img[..., 2] < 90)).sum())

    assert red(7.0) == 0 and red(7.4) > 20
    # the inset chase view of agent 1 shows the vehicles themselves in the bottom-right third
    plain = np.asarray(Image.open(tmp_path / "7.4.png")).astype(int)
    chase = np.asarray(Image.open(render.render_still(r, 7.4, tmp_path / "chase.png", chase=1))).astype(int)
    h, w = plain.shape[:2]
    assert np.abs(chase[2 * h // 3 :, 2 * w // 3 :] - plain[2 * h // 3 :, 2 * w // 3 :]).mean() > 5
    assert np.abs(chase[: h // 2, : w // 2] - plain[: h // 2, : w // 2]).mean() < 1  # the rest as it was


def test_collided_exits_1_under_strict_and_0_without(tmp_path):
    from mjquad.cli.run import _exit_code

    sc = dataclasses.replace(S.preset("thesis-f"), duration=0.01)
    r = sim.run(sc)
    r.status = "collided"
    assert _exit_code(r, strict=True) == 1 and _exit_code(r, strict=False) == 0
