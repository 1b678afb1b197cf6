"""Off-screen replay (EGL on the CPU): frames, leader colour, motion, camera, errors, video files."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from mjquad.viz import render

from mjquad.vehicles import names
from mjquad.core.errors import ConfigError

pytestmark = pytest.mark.render

SMALL = dict(width=192, height=108)


@pytest.fixture(scope="module")
def result(thesis_f_3s):
    return thesis_f_3s


@pytest.fixture(scope="module")
def result_dir(thesis_f_3s_dir):
    return thesis_f_3s_dir


@pytest.fixture(scope="module")
def frames(result):
    """Frames 0, 1 and the last of the 3 s run, 8x speed at 30 fps (12 frames); no text (its
    legend is orange too)."""
    with render.Replay(result, overlay=False, **SMALL) as rep:
        return [rep.frame_at(k) for k in (0, 1, len(rep) - 1)], len(rep)


def _orange(frame):
    """Pixels close to the leader's orange (fleet.LEADER_RGBA = 0.95, 0.55, 0.10)."""
    f = frame.astype(int)
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    return (r > 140) & (g > 0.4 * r) & (g < 0.75 * r) & (b < 0.5 * g)


def test_frame_is_not_blank(frames):
    f = frames[0][0]
    assert f.shape == (108, 192, 3) and f.dtype == np.uint8
    assert f.std() > 15  # a uniform (blank, all-sky, all-floor) frame has a tiny spread
    assert len(np.unique(f.reshape(-1, 3), axis=0)) > 200


def test_leader_colour_is_present_and_followers_are_not_orange(result, frames):
    assert _orange(frames[0][0]).sum() >= 4
    # Control: the same frame with the leader recoloured like a follower has no orange left.
    with render.Replay(result, overlay=False, **SMALL) as rep:
        rep.colors[0] = rep.colors[1]
        rep.model.mat_rgba[rep.model.material(names.scoped(0, names.HULL_MATERIAL)).id] = rep.colors[1]
        assert _orange(rep.frame_at(0)).sum() < _orange(frames[0][0]).sum() / 4


def test_consecutive_frames_differ_while_the_fleet_moves(result, frames):
    f0, f1 = frames[0][0].astype(int), frames[0][1].astype(int)
    changed = np.abs(f1 - f0).max(axis=2) > 8
    assert changed.sum() >= 20  # the vehicles, their halos and links moved by a few pixels
    # Control: a fleet that does not move gives identical frames (no camera drift, no jitter).
    still = dataclasses.replace(result, states=np.repeat(result.states[:1], len(result.times), axis=0))
    with render.Replay(still, overlay=False, **SMALL) as rep:
        assert np.array_equal(rep.frame_at(1), rep.frame_at(2))


def test_tracking_camera_keeps_the_fleet_in_frame_without_jumps():
    opts = render.RenderOptions(fps=30, smoothing=0.6)
    t = np.arange(90)
    pos = np.zeros((90, 2, 3))
    pos[:, 1, 0] = np.where(t < 30, 10.0, 2.0)  # a follower teleports 8 m closer at frame 30
    look, dist = render.camera_path(pos, opts, fovy_deg=45.0)
    step = np.linalg.norm(np.diff(look, axis=0), axis=1)
    assert step.max() < 0.1 * 8.0  # exponential smoothing: a small fraction of the jump per frame
    assert abs(np.log(dist[31] / dist[29])) < 0.2
    half = np.radians(45.0) / 2
    for f in range(90):  # every vehicle inside the view cone at every frame
        r = np.linalg.norm(pos[f] - look[f], axis=1).max()
        assert r < dist[f] * np.sin(half)
    assert dist[-1] < dist[0]  # it zooms in once the fleet has shrunk


def test_bad_camera_name_gives_a_clear_error(result):
    with pytest.raises(ConfigError) as exc:
        render.Replay(result, camera="nope", **SMALL)
    msg = str(exc.value)
    assert "'nope'" in msg and "fleet" in msg and "workspace" in msg and "track" in msg and "\n" not in msg


def test_cli_bad_camera_is_exit_2_one_line(result_dir):
    p = subprocess.run([sys.executable, "-m", "mjquad", "render", str(result_dir), "--camera", "nope"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "camera" in lines[0] and "workspace" in lines[0], p.stderr


def test_backend_failure_names_cause_and_remedy(monkeypatch, result):
    def broken(*a, **k):
        raise RuntimeError("eglInitialize failed\nno device")

    monkeypatch.setattr(render.mujoco, "Renderer", broken)
    monkeypatch.setattr(render, "_active_backend", lambda: "egl")
    monkeypatch.setenv("MUJOCO_GL", "egl")
    with pytest.raises(render.RenderError) as exc:
        render.Replay(result, **SMALL)
    msg = str(exc.value)
    assert "\n" not in msg and "eglInitialize failed" in msg
    assert "libegl1" in msg and "libgl1-mesa-dri" in msg and "MUJOCO_GL=osmesa" in msg


def test_video_reads_back_with_frame_count_size_fps_and_content(tmp_path, result):
    opts = dict(width=160, height=96, fps=10, speed=1.5)
    out = render.render_video(result, tmp_path / "v.mp4", **opts)
    expected = len(render.frame_times(result, render.RenderOptions(fps=10, speed=1.5)))
    assert expected == 21  # 3 s at 1.5x and 10 fps: frames at 0, 0.15, ..., 3.0 s
    video, meta = render.read_video(out)  # imageio-ffmpeg's binary, passed explicitly (no global)
    assert video.shape == (expected, 96, 160, 3)
    assert meta["fps"] == pytest.approx(10)
    assert "h264" in meta["codec"]
    with render.Replay(result, **opts) as rep:
        truth = np.stack([rep.frame_at(k) for k in range(len(rep))]).astype(float)
    err = np.abs(video.astype(float) - truth)
    psnr = 10 * np.log10(255.0 ** 2 / np.mean(err ** 2))
    assert err.mean() < 3.0 and psnr > 30, (err.mean(), psnr)  # H.264 + yuv420p chroma subsampling
    # Control: the same frames in reverse order are far from the video (the check can fail).
    assert np.abs(video.astype(float) - truth[::-1]).mean() > 2 * err.mean()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]  # no temporary file left beside it


def test_video_writer_touches_nothing_but_its_output(tmp_path, monkeypatch):
    """mediapy's writer through the bundled ffmpeg: no shim in $TMPDIR, a failed encode leaves the
    earlier file."""
    scratch = tmp_path / "tmpdir"
    scratch.mkdir()
    monkeypatch.setenv("TMPDIR", str(scratch))
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)  # re-read TMPDIR
    frames = [np.full((32, 48, 3), 16 * k, np.uint8) for k in range(8)]
    out = render.write_video(frames, tmp_path / "out" / "g.mp4", 48, 32, 8.0)
    video, _ = render.read_video(out)
    assert video.shape == (8, 32, 48, 3)
    assert np.allclose(video[:, 8:-8, 8:-8].mean(axis=(1, 2, 3)), [16 * k for k in range(8)], atol=3)
    assert list(scratch.iterdir()) == [] and sorted(p.name for p in out.parent.iterdir()) == ["g.mp4"]
    before = out.read_bytes()

    def failing():
        yield frames[0]
        raise RuntimeError("render failed")

    with pytest.raises(RuntimeError, match="render failed"):
        render.write_video(failing(), out, 48, 32, 8.0)
    assert out.read_bytes() == before and sorted(p.name for p in out.parent.iterdir()) == ["g.mp4"]


def test_notebook_frames_and_video_play_in_mediapy(result):
    """Result.frames() and Result.video() as a notebook uses them: mediapy.show_video's page holds
    an mp4 whose frames are the replay's, at the video's frame rate."""
    import base64
    import re

    import mediapy

    opts = dict(width=160, height=96, fps=10, speed=1.5)
    frames = result.frames(**opts)
    assert frames.shape == (21, 96, 160, 3) and frames.metadata.fps == 10
    with render.Replay(result, **opts) as rep:  # a frame is a function of its own pose: any order
        assert all(np.array_equal(frames[k], rep.frame_at(k)) for k in reversed(range(len(frames))))
    for shown in (frames, result.video(**opts)):
        page = mediapy.show_video(shown, return_html=True)
        mp4 = base64.b64decode(re.search(r'src="data:video/mp4;base64,([^"]+)"', page).group(1))
        import tempfile

        with tempfile.NamedTemporaryFile(suffix=".mp4") as f:
            f.write(mp4)
            f.flush()
            video, meta = render.read_video(f.name)
        assert video.shape == frames.shape and meta["fps"] == pytest.approx(10)
        assert np.abs(video.astype(float) - frames).mean() < 4.0  # two H.264 encodes (crf 15, then mediapy's qp 20)
        assert np.abs(video.astype(float) - frames[::-1]).mean() > 8.0  # control: the order matters
    v = result.video(**opts)
    assert 'src="data:video/mp4;base64,' in v._repr_html_()  # shown inline as a cell's last line


def test_frames_refuses_what_memory_cannot_hold(result):
    with pytest.raises(ConfigError, match=r"frames\(\): .* GiB, over 2 GiB; use video\(\)"):
        result.frames(width=4096, height=4096, fps=200)


def test_still_at_time_via_cli(tmp_path, result_dir):
    from PIL import Image

    png = tmp_path / "still.png"
    p = subprocess.run([sys.executable, "-m", "mjquad", "render", str(result_dir), "--frame", "1.5",
                        "--width", "160", "--height", "90", "--camera", "workspace", "--out", str(png)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    img = np.asarray(Image.open(png))
    assert img.shape == (90, 160, 3) and img.std() > 10
    # Two processes' GL contexts need not shade every pixel alike (seen on CI: the same code, one
    # worker's frame off from the CLI's), so the still must match the frame at 1.5 s to within 2
    # levels on 99.5 % of its pixels, and its neighbours (0.27 s away, ~7 % of pixels moved) must not.
    with render.Replay(result_dir, width=160, height=90, camera="workspace") as rep:
        k = rep.frame_index(1.5)
        off = [(np.abs(rep.frame_at(j).astype(int) - img).max(axis=2) > 2).mean() for j in (k - 1, k, k + 1)]
    assert off[1] <= 0.005 and min(off[0], off[2]) > 0.02, off


@pytest.mark.parametrize("out, needle", [("doc.txt", ".mp4"), ("sub", ".mp4")])
def test_cli_render_refuses_an_out_that_is_not_a_video(tmp_path, result_dir, out, needle):
    target = tmp_path / out
    if out == "sub":
        target = tmp_path / "sub.mp4"
        target.mkdir()
        (target / "keep").write_text("mine")
    else:
        target.write_text("my document")
    p = subprocess.run([sys.executable, "-m", "mjquad", "render", str(result_dir), "--out", str(target), "-q"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and needle in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    assert (target / "keep").read_text() == "mine" if target.is_dir() else target.read_text() == "my document"


@pytest.mark.parametrize("bad", [dict(width=161), dict(fps=0), dict(speed=-1.0), dict(trail=-1.0), dict(height=8)])
def test_bad_options_are_config_errors(bad):
    with pytest.raises(ConfigError):
        render.RenderOptions(**bad)


def test_still_outside_the_run_is_an_error(tmp_path, result):
    with pytest.raises(ConfigError, match="--frame"):
        render.render_still(result, 99.0, tmp_path / "x.png", **SMALL)


def test_a_frame_does_not_depend_on_the_frame_rendered_before_it(result):
    """With a chase inset two cameras render each frame; a frame rendered cold, or after any other,
    is the video's frame bit for bit (MuJoCo centres the floor under the scene's previous camera
    unless the camera is placed first: render.update_scene)."""
    opts = dict(width=160, height=96, fps=10, speed=1.5, chase=1)
    with render.Replay(result, **opts) as rep:
        video = list(rep.frames())
    order = [20, 3, 12, 0, 19, 7]
    with render.Replay(result, **opts) as rep:
        assert all(np.array_equal(rep.frame_at(k), video[k]) for k in order)
