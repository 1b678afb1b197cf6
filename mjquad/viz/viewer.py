"""A live window on ``mujoco.viewer`` (passive): a run as it flies, or a saved result replayed.

The window shows the model and data it is given, with the videos' decorations (links, trails,
the leader in orange, contact flashes: :class:`mjquad.viz.render.Decorations`) drawn into its
user scene, and paces simulated time to the wall clock times ``speed``. Keys (besides MuJoCo's
own: mouse to orbit, scroll to zoom):

    SPACE   pause / go on            -  =   half / twice the speed
    L       follow: the fleet, then each vehicle in turn (0 = the leader), then a free camera

Replay: :func:`replay` (a result directory or Result). A live run: ``mjquad view SCENARIO``,
whose loop calls :meth:`Window.show` at each record tick (the window never steps physics).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time

import numpy as np

from mjquad.core.errors import ConfigError
from mjquad.core.result import Result
from mjquad.viz import render

FRAME_PERIOD = 1.0 / 60.0  # s of wall time between window updates
SPEEDS = (1 / 64, 64.0)  # the range the - and = keys move the speed in


def check_speed(speed) -> float:
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not SPEEDS[0] <= speed <= SPEEDS[1]:
        raise ConfigError(f"--speed {speed!r}: expected simulated seconds per wall second in [{SPEEDS[0]:g}, {SPEEDS[1]:g}]")
    return float(speed)


@dataclasses.dataclass
class Controls:
    """What the keys set (read by the drawing loop; written from the viewer's thread)."""

    speed: float
    n_agents: int
    follow: int | None = -1  # -1: the whole fleet; i: vehicle i; None: the user's own camera
    paused: bool = False

    def key(self, code: int) -> None:
        before = (self.paused, self.speed, self.follow)
        self._key(code)
        if (self.paused, self.speed, self.follow) != before:  # the window has no text of its own: say it here
            who = "fleet" if self.follow == -1 else "free camera" if self.follow is None else f"vehicle {self.follow}"
            print(f"view: {'paused' if self.paused else 'playing'}, {self.speed:g}x, following {who}", file=sys.stderr)

    def _key(self, code: int) -> None:
        if code == 32:
            self.paused = not self.paused
        elif code == ord("-"):
            self.speed = max(SPEEDS[0], self.speed / 2)
        elif code == ord("="):
            self.speed = min(SPEEDS[1], self.speed * 2)
        elif code == ord("L"):
            order = [-1, *range(self.n_agents), None]
            self.follow = order[(order.index(self.follow) + 1) % len(order)]


class Window:
    """A passive MuJoCo viewer on ``model``/``data`` (which the caller poses or steps)."""

    def __init__(self, model, data, decor: render.Decorations, speed: float = 1.0, follow: int | None = -1):
        import mujoco.viewer

        n = decor.n_agents
        if follow is not None and follow != -1 and not 0 <= follow < n:
            raise ConfigError(f"--follow {follow}: expected a vehicle index in 0..{n - 1} (0 = the leader)")
        self.controls = Controls(check_speed(speed), n, follow)
        self.model, self.decor = model, decor
        self.handle = mujoco.viewer.launch_passive(model, data, key_callback=self.controls.key,
                                                   show_left_ui=False, show_right_ui=False)
        self.wall, self.t = time.perf_counter(), None  # the wall clock at sim time self.t
        self.drawn = 0.0  # the wall clock of the last frame drawn
        self._look, self._dist = None, None

    @property
    def open(self) -> bool:
        return self.handle.is_running()

    def due(self, t: float) -> float:
        """The simulated time the wall clock has reached [s] (``t``: the first time shown, when
        nothing has been yet)."""
        if self.t is None:
            self.t, self.wall = t, time.perf_counter()
        c = self.controls
        if c.paused:
            self.wall = time.perf_counter()
            return self.t
        return self.t + (time.perf_counter() - self.wall) * c.speed

    def show(self, t: float, times: np.ndarray, states: np.ndarray, i: int, n: int, pose=None) -> bool:
        """Draw sample ``i`` (of the first ``n`` of ``times`` / ``states``) as simulated time ``t``,
        after waiting until the wall clock reaches it (and while paused); ``pose()``: sets the
        data to it (called under the viewer's lock). False once the window is closed."""
        self.due(t)  # the clock starts at the first time shown
        while self.open:
            ahead = (t - self.due(t)) / self.controls.speed  # wall seconds until t is due
            if not self.controls.paused and ahead <= 0:
                break
            self._draw(times, states, i - 1 if i else i, n)  # the previous sample stays on screen meanwhile
            time.sleep(FRAME_PERIOD if self.controls.paused else min(FRAME_PERIOD, ahead))
        if not self.open:
            return False
        now = time.perf_counter()
        late = -ahead if not self.controls.paused else 0.0
        self.t, self.wall = t, now if late > 0.25 else self.wall + (t - self.t) / self.controls.speed  # behind: start again from now
        if now - self.drawn >= FRAME_PERIOD:  # at most one frame per period: the samples in between only advance the clock
            self._draw(times, states, i, n, pose)
        return True

    def hold(self, times: np.ndarray, states: np.ndarray, i: int, n: int) -> None:
        """Keep the last frame on screen until the window is closed."""
        while self.open:
            self._draw(times, states, i, n)
            time.sleep(FRAME_PERIOD)

    def _draw(self, times, states, i, n, pose=None) -> None:
        h, c = self.handle, self.controls
        self.drawn = time.perf_counter()
        with h.lock():
            if pose is not None:
                pose()
            pos = states[i, :, :3]
            if c.follow is not None:
                self._aim(h.cam, pos if c.follow == -1 else pos[c.follow:c.follow + 1])
            cam = h.cam
            cam_pos = render.free_camera_pos(np.asarray(cam.lookat), float(cam.distance), float(cam.azimuth), float(cam.elevation))
            h.user_scn.ngeom = 0
            self.decor.draw(h.user_scn, times, states, i, n, cam_pos)
        h.sync()

    def _aim(self, cam, pos: np.ndarray) -> None:
        """Look at the centre of ``pos`` from a distance that frames it (smoothed, as the video's
        tracking camera)."""
        import mujoco

        centre = pos.mean(axis=0)
        radius = max(float(np.linalg.norm(pos - centre, axis=1).max()) + self.decor.vehicle_radius, 0.5)
        dist = radius / math.sin(math.radians(self.decor.fovy) / 2) * 1.15
        a = 0.15 if self._look is not None else 1.0
        self._look = centre if self._look is None else (1 - a) * self._look + a * centre
        self._dist = dist if self._dist is None else (1 - a) * self._dist + a * dist
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self._look
        cam.distance = self._dist

    def close(self) -> None:
        """Close the window and wait until its thread has let go of the GL context (a process
        that exits while the viewer still draws can crash in the X server's GLX)."""
        self.handle.close()
        for _ in range(200):
            if not self.handle.is_running():
                break
            time.sleep(0.01)
        time.sleep(0.3)


def decorations(colors, pairs, vehicle_radius: float, fovy: float, hits=(np.zeros(0), np.zeros((0, 3)))) -> render.Decorations:
    """The videos' decorations for a window (sized for a 720-pixel-high view)."""
    return render.Decorations(colors, pairs, hits, vehicle_radius, render.RenderOptions(height=720), fovy)


def replay(result: Result | str | os.PathLike, *, speed: float = 1.0, follow: int | None = -1,
           close: bool = False, start: float = 0.0) -> str:
    """Replay ``result`` in a window from simulated time ``start`` [s]; ``close``: close at the end
    (else hold the last frame until the window is closed). Returns ``"closed"`` or ``"ended"``."""
    rep = render.Replay(result, offscreen=False)
    r, n = rep.result, rep.n_finite
    times = r.times
    win = Window(rep.model, rep.data, rep.decor, speed, follow)
    try:
        i = int(np.searchsorted(times[:n], start))
        while i < n:
            if not win.show(float(times[i]), times, r.states, i, n, lambda i=i: rep.pose_sample(i)):
                return "closed"
            due = win.due(float(times[i]))  # skip the samples the wall clock has passed
            i = max(i + 1, int(np.searchsorted(times[:n], due, side="right")) - 1)
        if not close:
            win.hold(times, r.states, n - 1, n)
        return "ended"
    finally:
        win.close()
