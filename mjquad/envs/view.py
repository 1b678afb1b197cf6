"""An environment's ``render()``: one off-screen frame of its live fleet (EGL on the CPU)."""

from __future__ import annotations

import numpy as np

HEIGHT, WIDTH = 240, 320


def frame(renderer, plant, state: np.ndarray):
    """(the renderer, reused across calls; an ``(H, W, 3)`` uint8 frame) of ``plant``'s data, from a
    free camera looking at the fleet's centre from a distance that holds every vehicle."""
    import mujoco

    from mjquad.viz.render import _make_renderer, update_scene

    if renderer is None:
        renderer = _make_renderer(plant.model, HEIGHT, WIDTH, 10_000)
    p = np.asarray(state)[:, 0:3]
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = p.mean(axis=0)
    cam.distance = 2.5 + 2.0 * float(np.linalg.norm(p - p.mean(axis=0), axis=1).max())
    cam.azimuth, cam.elevation = 135.0, -25.0
    mujoco.mj_kinematics(plant.model, plant.data)  # the poses of this state (the next mj_step recomputes them)
    update_scene(renderer, plant.model, plant.data, cam)
    return renderer, renderer.render()


class Rendering:
    """``render()`` and ``close()`` of an environment with ``render_mode``, ``episode`` (its
    :class:`~mjquad.envs.episode.Episode`) and ``_renderer``."""

    def render(self):
        if self.render_mode != "rgb_array" or self.episode is None:
            return None
        self._renderer, img = frame(self._renderer, self.episode.loop.plant, self.episode.seen.s)
        return img

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
