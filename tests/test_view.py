"""``mjquad view``: the mujoco.viewer window under Xvfb (Debian's xvfb), seen by a screenshot."""

import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from mjquad.cli.app import main

pytestmark = pytest.mark.render


@pytest.fixture(scope="module")
def display():
    """A private X server on a free display number (tried upwards from one of this process's own,
    so that parallel test processes do not meet), killed at the end."""
    exe = shutil.which("Xvfb")
    assert exe, "Debian's xvfb package is not installed (.ci/run installs it)"
    first = 100 + 10 * (os.getpid() % 500)
    for number in range(first, first + 10):
        if os.path.exists(f"/tmp/.X{number}-lock"):
            continue
        # -noreset: the server does not reset when its last client leaves (a grab during a reset fails)
        proc = subprocess.Popen([exe, f":{number}", "-screen", "0", "1024x768x24", "-nolisten", "tcp", "-noreset"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(100):  # up to 10 s for the server to listen
            if proc.poll() is not None or os.path.exists(f"/tmp/.X11-unix/X{number}"):
                break
            time.sleep(0.1)
        if proc.poll() is None:
            _grab(f":{number}")  # it answers
            yield f":{number}"
            proc.kill()
            proc.wait()
            return
    pytest.fail(f"no Xvfb display could be started on :{first}..:{first + 9}")


def _grab(display: str) -> np.ndarray:
    from PIL import ImageGrab

    for attempt in range(20):  # a connection refused while the server starts: try again shortly
        try:
            return np.asarray(ImageGrab.grab(xdisplay=display).convert("RGB")).astype(int)
        except OSError:
            if attempt == 19:
                raise
            time.sleep(0.25)


def _leader_pixels(img: np.ndarray) -> int:
    """Pixels near the leader's orange (fleet.LEADER_RGBA = 0.95, 0.55, 0.10), as in test_render."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(((r > 140) & (g > 0.4 * r) & (g < 0.75 * r) & (b < 0.5 * g)).sum())


def _watch(display: str, args: list[str], timeout: float = 120):
    """Run ``mjquad view ARGS`` on ``display``, grabbing the screen every 0.3 s while it runs;
    returns its exit code, output, the grab that shows most (the leader's orange, then colours) and
    the wall time. (Polling, since how long the window takes to open depends on the machine's load.)"""
    env = {**os.environ, "DISPLAY": display}
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "mjquad", "view", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    best, score = None, (-1, -1)
    while proc.poll() is None and time.perf_counter() - t0 < timeout:
        shot = _grab(display)
        s = (_leader_pixels(shot), len(np.unique(shot[::2, ::2].reshape(-1, 3), axis=0)))
        if s > score:
            best, score = shot, s
        time.sleep(0.3)
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err, best, time.perf_counter() - t0


@pytest.mark.slow
def test_replay_window_shows_the_fleet_in_real_time(display, thesis_f_3s_dir):
    blank = _grab(display)
    assert len(np.unique(blank.reshape(-1, 3), axis=0)) == 1 and _leader_pixels(blank) == 0  # control: nothing yet
    rc, out, err, shot, wall = _watch(display, [str(thesis_f_3s_dir), "--close", "--speed", "0.5"])
    assert rc == 0, err
    assert len(np.unique(shot.reshape(-1, 3), axis=0)) > 1000 and shot.std() > 20  # floor, sky, vehicles
    assert _leader_pixels(shot) >= 5  # the leader's orange halo
    assert 6.0 <= wall < 60.0  # 3 s of flight at half speed: paced by the wall clock, not faster


@pytest.mark.slow
def test_live_window_flies_the_scenario_and_saves_what_a_run_gives(display, tmp_path):
    import mjquad
    from mjquad.core.result import Result

    out = tmp_path / "live"
    rc, stdout, err, shot, wall = _watch(display, ["thesis-f", "--set", "duration=4", "--close", "--out", str(out)])
    assert rc == 0, err
    assert "thesis-f: completed at 4.00 s" in stdout
    assert len(np.unique(shot.reshape(-1, 3), axis=0)) > 1000 and _leader_pixels(shot) >= 5
    live = Result.load(out)
    alone = mjquad.run("thesis-f", duration=4)
    assert live.states.shape == alone.states.shape
    # The window only watches: the flight is the run's (ticked from Python, the same code as the chunks).
    np.testing.assert_allclose(live.states, alone.states, rtol=0, atol=1e-9)


def test_view_without_a_display_is_one_line_exit_2(monkeypatch, capsys, thesis_f_3s_dir):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    for args, msg in ((["thesis-f"], "no display: DISPLAY and WAYLAND_DISPLAY are unset"),
                      ([str(thesis_f_3s_dir)], "no display"),
                      (["thesis-f", "--speed", "0"], "--speed 0.0: expected simulated seconds per wall second"),
                      (["thesis-f", "--follow", "-2"], "--follow -2: expected a vehicle index >= 0"),
                      (["nonesuch"], "unknown preset")):
        assert main(["view", *args]) == 2
        err = capsys.readouterr().err
        assert msg in err and err.count("\n") == 1, err


def test_keys_pause_change_the_speed_and_cycle_what_the_camera_follows(capsys):
    from mjquad.viz.viewer import SPEEDS, Controls

    c = Controls(speed=1.0, n_agents=3)
    c.key(32)
    assert c.paused and "paused, 1x, following fleet" in capsys.readouterr().err
    c.key(32)
    assert not c.paused
    for _ in range(8):
        c.key(ord("="))
    assert c.speed == SPEEDS[1] == 64.0  # doubled up to the bound, not beyond
    c.key(ord("-"))
    assert c.speed == 32.0
    seen = []
    for _ in range(6):
        c.key(ord("L"))
        seen.append(c.follow)
    assert seen == [0, 1, 2, None, -1, 0]  # each vehicle, the free camera, the fleet again
    c.key(ord("Q"))  # any other key: MuJoCo's own, nothing here
    assert (c.paused, c.speed, c.follow) == (False, 32.0, 0)
