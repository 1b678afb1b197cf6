"""Render throughput: the full replay frame (trails, links, halos, overlay) against a bare
``mujoco.Renderer`` on the same model, poses, camera and size, measured in the same run.

The two are interleaved frame by frame so that load from other processes hits both alike;
the medians of the per-frame times give the frames per second and their ratio.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from mjquad.viz import render  # first: it chooses the GL backend before mujoco is imported

import mujoco  # noqa: E402

BENCH_SCENARIO = "thesis-f"
BENCH_DURATION = 20.0  # s simulated: the first 20 s of thesis-f, where the fleet moves most


def _result():
    from mjquad.scenario import config as scenario
    from mjquad.sim import loop as sim

    return sim.run(dataclasses.replace(scenario.preset(BENCH_SCENARIO), duration=BENCH_DURATION))


def bench(frames: int = 60, width: int = 640, height: int = 360) -> dict:
    """Frames per second of the replay and of a bare Renderer (medians over ``frames`` frames).

    Returns ``{"frames", "width", "height", "fps_replay", "fps_bare", "ratio", ...}``; the issue
    asks for ``ratio >= 0.8``.
    """
    result = _result()
    with render.Replay(result, width=width, height=height) as rep:
        bare = mujoco.Renderer(rep.model, height=height, width=width)
        try:
            ks = np.linspace(0, len(rep) - 1, frames).round().astype(int)
            rep.frame_at(int(ks[0]))  # warm both contexts (shader compile, texture upload)
            rep.pose(int(ks[0]))
            render.update_scene(bare, rep.model, rep.data, rep.camera(int(ks[0]))[0])
            bare.render()
            t_rep, t_bare = [], []
            for k in ks:
                t0 = time.perf_counter()
                rep.frame_at(int(k))
                t1 = time.perf_counter()
                rep.pose(int(k))  # the same pose and camera, nothing added
                render.update_scene(bare, rep.model, rep.data, rep.camera(int(k))[0])
                bare.render()
                t2 = time.perf_counter()
                t_rep.append(t1 - t0)
                t_bare.append(t2 - t1)
        finally:
            bare.close()
        extra = rep.renderer.scene.ngeom
    fps_rep, fps_bare = 1.0 / float(np.median(t_rep)), 1.0 / float(np.median(t_bare))
    return {
        "frames": int(frames), "width": width, "height": height,
        "fps_replay": fps_rep, "fps_bare": fps_bare, "ratio": fps_rep / fps_bare,
        "scene_geoms_last_frame": int(extra), "backend": render._active_backend(),
    }


if __name__ == "__main__":  # python -m mjquad.bench_render
    import json

    print(json.dumps(bench(), indent=2))
