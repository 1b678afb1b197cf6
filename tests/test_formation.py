"""Formation offsets: shapes, the lifted offsets, the formation error, TOML and errors,
and the closed-loop acceptance runs (formation-v, formation-helix, an explicit 3-D shape)."""

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from mjquad.control import formation as fm
from mjquad.control.leaders import Helix
from mjquad.core import metrics
from mjquad.core.errors import ConfigError
from mjquad.scenario import config as S
from mjquad.sim import loop as sim

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


@pytest.mark.parametrize("shape", ["line", "v", "circle", "grid"])
def test_named_shapes_leader_zero_and_spacing(shape):
    off = fm.shape_offsets(shape, 7, 2.0)
    assert off.shape == (7, 3) and np.all(off[0] == 0)
    d = np.linalg.norm(off[:, None] - off[None], axis=-1)[np.triu_indices(7, 1)]
    assert d.min() >= 2.0 * 2 * math.sin(math.pi / 6) - 1e-12  # no two slots closer than the circle's chord
    if shape == "line":
        np.testing.assert_allclose(off[1:, 0], -2.0 * np.arange(1, 7), atol=1e-12)
    if shape == "circle":
        np.testing.assert_allclose(np.linalg.norm(off[1:], axis=1), 2.0, atol=1e-12)
    if shape == "v":  # slots 2 m apart along each wing, wings at +-45 deg from the backward axis
        np.testing.assert_allclose(np.linalg.norm(off[1]), 2.0, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(off[3] - off[1]), 2.0, atol=1e-12)
        assert off[1, 1] > 0 > off[2, 1]


def test_leader_frame_offsets_turn_with_a_helix_and_their_derivatives_are_exact():
    h = Helix(radius=10.0, period=60.0, climb=0.1)
    f = fm.Formation(fm.shape_offsets("circle", 4, 3.0), "leader")
    t = np.array([5.0, 17.3])
    d = f.derivatives(t, h)  # (2, 5, N, 3)
    w = 2 * math.pi / 60.0
    yaw = math.pi / 2 + w * t  # the helix's velocity direction
    want = fm.rotate(f.offsets, yaw)
    np.testing.assert_allclose(d[:, 0], want, atol=1e-12)
    # a rigid turn at rate w: D' = w ez x D, D'' = -w^2 D_xy, D'''' = w^4 D_xy (5-point stencils)
    ez_cross = np.stack([-want[..., 1], want[..., 0], 0 * want[..., 2]], axis=-1)
    np.testing.assert_allclose(d[:, 1], w * ez_cross, atol=1e-6)
    np.testing.assert_allclose(d[:, 2, :, :2], -w**2 * want[..., :2], atol=1e-6)
    np.testing.assert_allclose(d[:, 4, :, :2], w**4 * want[..., :2], atol=1e-5)


def test_formation_error_is_zero_on_the_slots_and_the_distance_otherwise():
    off = fm.shape_offsets("v", 4, 2.0)
    states = np.zeros((3, 4, 12))
    states[:, 0, :3] = [1.0, 2.0, 3.0]
    states[:, :, :3] = states[:, :1, :3] + off
    states[2, 3, 2] += 0.3  # one follower 0.3 m above its slot
    e = metrics.consensus_error(states, {"offsets": off.tolist(), "frame": "world"})
    np.testing.assert_allclose(e, [0.0, 0.0, 0.1], atol=1e-12)
    assert metrics.consensus_error(states)[0] > 1.0  # the plain (5.5) error is not zero there


def test_thesis_law_without_formation_is_untouched():
    """No [formation]: the context carries None and the controller has no formation terms."""
    setup = sim.resolve(S.preset("thesis-f"))
    ctx = sim.controller_context(setup)
    assert ctx.formation is None
    assert sim.make_controller(setup).formation is None


def test_world_offsets_move_only_the_position_coordinates_of_the_network_sum():
    setup = sim.resolve(dataclasses.replace(S.preset("thesis-f"), formation=S.FormationConfig(shape="line")))
    terms = sim.make_controller(setup).formation
    off, ff = terms(0.0, np.full(setup.topology.n_channels, 0.5))
    assert ff is None
    assert np.all(off[:, [1, 3, 4, 5, 7, 8, 9]] == 0)  # zd, xd, v, vd, yd, w, wd untouched
    np.testing.assert_allclose(off[:4, 2], [0, -2, -4, -6])


BAD = [
    ("wrong-length", "[formation]\noffsets = [[0, 0, 0], [1, 0, 0]]\n", "formation.offsets"),
    ("wrong-columns", "[formation]\noffsets = [[0, 0], [1, 0], [2, 0], [3, 0]]\n", "formation.offsets"),
    ("leader-not-zero", "[formation]\noffsets = [[1, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]]\n", "formation.offsets[0]"),
    ("unknown-shape", '[formation]\nshape = "star"\n', "formation.shape"),
    ("zero-spacing", '[formation]\nshape = "v"\nspacing = 0\n', "formation.spacing"),
    ("unknown-frame", '[formation]\nshape = "v"\nframe = "body"\n', "formation.frame"),
    ("distance-zero", '[safety]\nmode = "delay-aware"\ndistance = 0.0\n', "safety.distance"),
    ("distance-negative", '[safety]\nmode = "delay-aware"\ndistance = -1.0\n', "safety.distance"),
    ("unknown-safety-mode", '[safety]\nmode = "always"\n', "safety.mode"),
]


CLI_CHECKED = ("formation.offsets[0]", "formation.shape", "safety.distance")


@pytest.mark.parametrize("text, key", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_formation_or_safety_is_one_line_naming_the_key_exit_2(tmp_path, text, key):
    f = tmp_path / "bad.toml"
    f.write_text('base = "thesis-f"\n' + text)
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")) as exc:
        S.load_toml(f)
    assert "\n" not in str(exc.value)
    if key not in CLI_CHECKED:  # the CLI's exit 2 is the same path for every ConfigError: three suffice
        return
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "mjquad", "run", str(f), "--out", str(out)],
                          capture_output=True, text=True, env=ENV, timeout=300)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr and key in lines[0], proc.stderr
    assert not out.exists()


def test_formation_and_safety_tables_round_trip_through_toml(tmp_path):
    for name in ("formation-v", "formation-helix", "rendezvous-avoid"):
        sc = S.preset(name)
        f = tmp_path / f"{name}.toml"
        f.write_text(S.to_toml(sc))
        assert S.load_toml(f) == sc


EXPLICIT = [[0, 0, 0], [-1.5, 2.5, 1.0], [2.0, -1.0, -0.75], [-3.0, -2.0, 2.5]]  # none of the named shapes, 3-D


@pytest.mark.slow
def test_explicit_3d_offsets_from_a_toml_file_fly_to_exactly_that_shape(tmp_path):
    f = tmp_path / "shape.toml"
    f.write_text('base = "thesis-f"\nduration = 100.0\n[formation]\nshape = "explicit"\noffsets = '
                 + str(EXPLICIT) + "\n")
    r = sim.run(S.load_toml(f))
    rel = r.states[-1, :, :3] - r.states[-1, :1, :3]
    np.testing.assert_allclose(rel, EXPLICIT, atol=0.01)  # every follower within 1 cm of its 3-D slot
    assert r.summary()["formation"] == {"offsets": [[float(x) for x in row] for row in EXPLICIT], "frame": "world"}


@pytest.mark.slow
def test_formation_v_within_5_cm_at_120_s_and_no_contacts(tmp_path):
    r = sim.run(S.preset("formation-v"))
    s = r.summary()
    slots = metrics.slots(r.states[-1], np.array(s["formation"]["offsets"]))
    err = np.linalg.norm(r.states[-1, 1:, :3] - slots[1:], axis=1)
    assert r.times[-1] == 120.0 and err.max() < 0.05, err
    assert s["status"] == "completed" and s["contact_events"] == 0 and s["collision_count"] == 0
    # the saved result's summary uses the formation error too
    r.save(tmp_path / "v")
    again = type(r).load(tmp_path / "v").summary()
    assert again["final_error"] == pytest.approx(s["final_error"], rel=1e-12) and again["final_error"] < 0.05


@pytest.mark.slow
def test_formation_helix_within_10_cm_after_120_s():
    r = sim.run(S.preset("formation-helix"))
    s = r.summary()
    slots = metrics.slots(r.states, np.array(s["formation"]["offsets"]), "leader")
    err = np.linalg.norm(r.states[:, 1:, :3] - slots[:, 1:], axis=2)
    assert err[-1].max() < 0.10, err[-1]
    assert s["status"] == "completed" and s["collision_count"] == 0
    assert s["t_c"] is not None and s["t_c"] < 120.0
