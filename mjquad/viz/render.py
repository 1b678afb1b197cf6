"""Off-screen replay of a recorded :class:`~mjquad.result.Result`: H.264 videos and PNG stills.

The fleet model is rebuilt from the result's initial states (:func:`mjquad.fleet.build`) and
posed from the recorded states frame by frame (``qpos`` + ``mj_kinematics``); the physics loop
is never involved. On top of MuJoCo's scene each frame gets:

- a translucent halo at each vehicle, sized to a minimum on-screen diameter (the vehicles have
  0.17 m arms in a 20 m workspace and would be a few pixels otherwise); the leader in orange;
- a fading trail per vehicle (capsule segments whose alpha falls with age);
- the communication links between vehicles that talk (``result.channels`` receivers/senders),
  dimmed while a channel drops packets when the result records losses;
- an overlay with time, consensus error and delay.

The default camera, ``fleet``, is a free camera whose look-at point and distance follow the
fleet's bounding sphere with exponential smoothing, so the whole fleet stays in frame without
jumps. The model's own cameras (``workspace``, ``track``) can be chosen instead.

Backend: mujoco picks its OpenGL backend once, when it is first imported, from ``MUJOCO_GL``.
Importing this module changes nothing (no environment variable, no mujoco import); the entry
points (:class:`Replay`, :func:`render_video`, :func:`render_still`) and the ``mjquad`` command
call :func:`choose_gl_backend`, which picks EGL (Mesa's llvmpipe on a machine without a GPU) only
when the user set no ``MUJOCO_GL``, and then import mujoco. Videos are written by mediapy's
``VideoWriter`` (H.264, yuv420p) through imageio-ffmpeg's own ffmpeg binary, named to mediapy with
its public ``set_ffmpeg`` (the only library setting touched); they are read back through
imageio-ffmpeg, since mediapy's reader passes ``-vsync``, which that ffmpeg (9.x) refuses.
In a notebook: ``mediapy.show_video(result.frames())`` (:func:`frames`) or ``result.video()``
(:func:`video`, an mp4 that displays itself).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from functools import lru_cache
from pathlib import Path
from typing import Iterator

import numpy as np

from mjquad.core import metrics
from mjquad.core.errors import ConfigError, MjquadError
from mjquad.core.progress import Progress
from mjquad.core.result import Result, provide_view, release_pages, take
from mjquad.core.rotation import euler_to_quat


def choose_gl_backend(environ=None) -> str:
    """Headless OpenGL unless the user chose: ``MUJOCO_GL=egl`` (and ``PYOPENGL_PLATFORM``) when unset.

    Call before mujoco or dm_control is first imported (they read the variable then). A value the
    user set (glfw, osmesa, egl) is left alone. Returns the backend in effect.
    """
    env = os.environ if environ is None else environ
    if not env.get("MUJOCO_GL"):
        env["MUJOCO_GL"] = "egl"
    if env["MUJOCO_GL"] in ("egl", "osmesa") and not env.get("PYOPENGL_PLATFORM"):
        env["PYOPENGL_PLATFORM"] = env["MUJOCO_GL"]
    return env["MUJOCO_GL"]


_MJ = None


def _mujoco():
    """The mujoco module, imported on first use after :func:`choose_gl_backend`."""
    global _MJ
    if _MJ is None:
        choose_gl_backend()
        import mujoco

        _MJ = mujoco
    return _MJ


def _fleet():
    _mujoco()  # the backend first: fleet imports mujoco and dm_control
    from mjquad.vehicles import fleet

    return fleet


def __getattr__(name: str):
    """``render.mujoco``, ``render.fleet_mod`` and ``render.LEADER_RGBA``, imported on first access."""
    if name == "mujoco":
        return _mujoco()
    if name == "fleet_mod":
        return _fleet()
    if name == "LEADER_RGBA":
        return _fleet().LEADER_RGBA
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


FLEET_CAMERA = "fleet"  # the smoothed bounding-sphere camera of this module
# Followers: hues far from the leader's orange (and from each other), cycled for large fleets.
FOLLOWER_RGBA = (
    (0.25, 0.55, 0.95, 1.0), (0.20, 0.78, 0.60, 1.0), (0.72, 0.45, 0.95, 1.0),
    (0.95, 0.40, 0.60, 1.0), (0.30, 0.85, 0.95, 1.0), (0.60, 0.85, 0.25, 1.0),
)
LINK_RGBA = (0.92, 0.95, 1.0, 0.55)
LOSS_KEYS = ("lost", "dropped", "loss")  # result.extra keys that may hold (T, E) loss flags
VEHICLE_RADIUS = 0.27  # m: the Hummingbird's rotor-tip radius; a Replay uses its vehicle spec's `radius`


class RenderError(MjquadError):
    """The off-screen OpenGL context could not be created."""


@dataclasses.dataclass(frozen=True)
class RenderOptions:
    """How to replay a result.

    Attributes:
        width, height: frame size [px]; even (H.264 with yuv420p needs even sizes).
        fps: video frame rate [frames per second of video].
        speed: simulated seconds per second of video (8: a 120 s run plays in 15 s).
        camera: ``fleet`` (smoothed tracking camera) or a camera of the model (``workspace``, ``track``).
        trail: length of each vehicle's trail [s of simulated time]; 0 turns trails off.
        trail_segments: capsule segments per trail (more: smoother fade, more geoms).
        links: draw the communication links.
        overlay: draw the time / consensus error / delay text.
        halo_px: minimum on-screen diameter of each vehicle's halo [px].
        smoothing: time constant of the tracking camera [s of video]; longer is calmer but lags
            more (a lagging look-at widens the view, so the fleet looks smaller).
        min_radius: smallest bounding-sphere radius the tracking camera zooms to [m], so a
            converged fleet (all vehicles on one point) is still framed with its surroundings.
        azimuth, elevation: tracking camera direction [deg] (MuJoCo's free-camera convention).
        start, end: replayed interval [s of simulated time]; None: the whole result.
        chase: agent index of an inset chase view (bottom right, a third of the frame) that
            follows that vehicle from CHASE_DISTANCE, so the vehicle itself is seen at any fleet
            size; None: no inset.
    """

    width: int = 640
    height: int = 360
    fps: float = 30.0
    speed: float = 8.0
    camera: str = FLEET_CAMERA
    trail: float = 8.0
    trail_segments: int = 24
    links: bool = True
    overlay: bool = True
    halo_px: float = 14.0
    smoothing: float = 0.35
    min_radius: float = 0.8
    azimuth: float = -130.0
    elevation: float = -22.0
    start: float | None = None
    end: float | None = None
    chase: int | None = None

    def __post_init__(self):
        if self.chase is not None and (isinstance(self.chase, bool) or not isinstance(self.chase, (int, np.integer))
                                       or self.chase < 0):
            raise ConfigError(f"chase = {self.chase!r}: expected an agent index >= 0 (0 = the leader)")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 16 <= v <= 4096 or v % 2:
                raise ConfigError(f"{name} = {v!r}: expected an even number of pixels in [16, 4096]")
        for name, unit in (("fps", "frames/s"), ("speed", "x real time"), ("halo_px", "px"),
                           ("smoothing", "s"), ("min_radius", "m")):
            _positive(name, getattr(self, name), unit)
        if isinstance(self.trail, bool) or not isinstance(self.trail, (int, float)) or not (self.trail >= 0):
            raise ConfigError(f"trail = {self.trail!r}: expected a number >= 0 s")
        if isinstance(self.trail_segments, bool) or not isinstance(self.trail_segments, int) or not 1 <= self.trail_segments <= 200:
            raise ConfigError(f"trail_segments = {self.trail_segments!r}: expected an integer in [1, 200]")
        if not -90.0 < self.elevation < 90.0:
            raise ConfigError(f"elevation = {self.elevation!r}: expected degrees in (-90, 90)")


def _positive(name: str, v, unit: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise ConfigError(f"{name} = {v!r}: expected a number > 0 {unit}")
    return float(v)


# --------------------------------------------------------------------------- replay data
def _load(result: Result | str | os.PathLike) -> Result:
    return result if isinstance(result, Result) else Result.load(result)


def _finite_rows(result: Result) -> int:
    """Number of leading samples with finite states (a diverged run may end in inf/nan); a
    memory-mapped (streamed) result is scanned a block at a time."""
    return result.finite_rows()


def frame_times(result: Result, opts: RenderOptions) -> np.ndarray:
    """Simulated instants [s] of the video frames: ``speed / fps`` apart over the replayed interval."""
    n = _finite_rows(result)
    if n < 1:
        raise ConfigError("result has no finite states to render")
    t0 = float(result.times[0]) if opts.start is None else float(opts.start)
    t1 = float(result.times[n - 1]) if opts.end is None else float(opts.end)
    t1 = min(t1, float(result.times[n - 1]))
    if t1 < t0:
        raise ConfigError(f"start = {t0!r} s is after the end of the result ({t1:g} s)")
    step = opts.speed / opts.fps
    return t0 + step * np.arange(int(math.floor((t1 - t0) / step + 1e-9)) + 1)


def _sample_index(times: np.ndarray, t: np.ndarray, n: int) -> np.ndarray:
    """Index of the recorded sample nearest each ``t`` (recording at 100 Hz is finer than frames)."""
    i = np.clip(np.searchsorted(times[:n], t), 1, max(n - 1, 1))
    return np.where(np.abs(times[i - 1] - t) <= np.abs(times[np.minimum(i, n - 1)] - t), i - 1, i).clip(0, n - 1)


def _delay_text(result: Result, k: int) -> str:
    """Delay at sample k: per-channel recorded delays if any, else the scenario's nominal delay."""
    d = result.extra.get("delays")
    if d is not None and np.ndim(d) == 2 and d.shape[0] == len(result.times) and d.shape[1] > 0:
        row = np.asarray(d[k], dtype=float)
        return f"tau  {np.nanmean(row) * 1e3:5.0f} ms mean, {np.nanmax(row) * 1e3:.0f} max"
    tau = result.meta.get("delay")
    return f"tau  {float(tau) * 1e3:5.0f} ms" if isinstance(tau, (int, float)) else "tau  n/a"


def _loss_flags(result: Result, index: np.ndarray | None = None) -> np.ndarray | None:
    """(T, E) True while a channel drops packets, if the result records it; with ``index``, only
    those samples' rows (a long memory-mapped result is never read whole)."""
    for key in LOSS_KEYS:
        v = result.extra.get(key)
        if v is not None and np.ndim(v) == 2 and v.shape[0] == len(result.times):
            return (np.asarray(v) if index is None else take(v, index)) > 0
    return None


COLLISION_FLASH = 0.6  # s of simulated time a contact's red flash lasts
CHASE_DISTANCE = 1.2  # m from the chased vehicle: its 0.54 m rotor span fills a good part of the inset


def _collision_marks(result: Result) -> tuple[np.ndarray, np.ndarray]:
    """Onset times [s] and positions [m] of the result's contact events (``collision_events``)."""
    return collision_marks(result.meta.get("collision_events") or [])


def collision_marks(ev: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Onset times [s] and positions [m] of contact events (the contact monitor's)."""
    times = np.array([e["time"] for e in ev], dtype=float)
    where = np.array([e["position"] for e in ev], dtype=float).reshape(-1, 3)
    return times, where


def _link_pairs(result: Result) -> tuple[np.ndarray, list[np.ndarray]]:
    return link_pairs(result.channels.get("receivers", []), result.channels.get("senders", []))


def link_pairs(receivers, senders) -> tuple[np.ndarray, list[np.ndarray]]:
    """Unordered vehicle pairs that talk, and for each pair the channel indices it carries."""
    rx = np.asarray(receivers, dtype=int)
    tx = np.asarray(senders, dtype=int)
    pairs: dict[tuple[int, int], list[int]] = {}
    for e, (a, b) in enumerate(zip(rx, tx)):
        if a != b:
            pairs.setdefault((min(a, b), max(a, b)), []).append(e)
    keys = np.array(sorted(pairs), dtype=int).reshape(-1, 2)
    return keys, [np.array(pairs[tuple(k)]) for k in keys]


# --------------------------------------------------------------------------- camera
def _fit_half_angle(fovy_deg: float, aspect: float) -> float:
    """Half of the narrower field of view [rad] (vertical fovy, horizontal from the aspect)."""
    half_v = math.radians(fovy_deg) / 2
    return min(half_v, math.atan(math.tan(half_v) * aspect))


def camera_path(positions: np.ndarray, opts: RenderOptions, fovy_deg: float,
                vehicle_radius: float = VEHICLE_RADIUS) -> tuple[np.ndarray, np.ndarray]:
    """Look-at points (F, 3) [m] and distances (F,) [m] of the tracking camera for frame positions (F, N, 3).

    The target sphere is centred on the fleet's bounding box; its radius is measured from the
    smoothed look-at point, so a lagging look-at widens the view instead of cutting vehicles off.
    The distance grows four times faster than it shrinks (zooming out late would crop).
    """
    lo, hi = positions.min(axis=1), positions.max(axis=1)
    centre = 0.5 * (lo + hi)
    fit = _fit_half_angle(fovy_deg, opts.width / opts.height)
    a = 1.0 - math.exp(-1.0 / (opts.fps * opts.smoothing))
    a_grow = 1.0 - math.exp(-4.0 / (opts.fps * opts.smoothing))
    look = np.empty_like(centre)
    dist = np.empty(len(centre))
    cur = centre[0].copy()
    cur_d = None
    for f in range(len(centre)):
        cur = centre[f] if f == 0 else cur + a * (centre[f] - cur)
        radius = max(float(np.max(np.linalg.norm(positions[f] - cur, axis=1))) + vehicle_radius, opts.min_radius)
        target = 1.15 * radius / math.sin(fit)  # 15% margin around the sphere
        if cur_d is None:
            cur_d = target
        else:  # smooth in log-distance: zoom speed proportional to the zoom level
            rate = a_grow if target > cur_d else a
            cur_d = math.exp(math.log(cur_d) + rate * (math.log(target) - math.log(cur_d)))
        look[f], dist[f] = cur, cur_d
    return look, dist


def free_camera_pos(look: np.ndarray, dist: float, azimuth: float, elevation: float) -> np.ndarray:
    """World position [m] of MuJoCo's free camera (mjv_cameraInModel conventions)."""
    az, el = math.radians(azimuth), math.radians(elevation)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    return look - dist * forward


# --------------------------------------------------------------------------- overlay text
@lru_cache(maxsize=4)
def _font(px: int):
    from matplotlib import font_manager  # the bundled DejaVu fonts: no system font needed
    from PIL import ImageFont

    return ImageFont.truetype(font_manager.findfont("DejaVu Sans Mono"), px)


def _text_panel(lines: list[tuple[str, tuple]], px: int) -> np.ndarray:
    """An RGBA (h, w, 4) float panel: a dark translucent box with the lines, colours (r, g, b) in [0, 1]."""
    from PIL import Image, ImageDraw

    font = _font(px)
    pad, gap = px // 2, px // 4
    widths = [font.getbbox(s)[2] for s, _ in lines]
    w, h = max(widths) + 2 * pad, len(lines) * (px + gap) - gap + 2 * pad
    img = Image.new("RGBA", (w, h), (12, 16, 24, 165))
    draw = ImageDraw.Draw(img)
    for i, (s, rgb) in enumerate(lines):
        draw.text((pad, pad + i * (px + gap)), s, font=font, fill=tuple(int(255 * c) for c in rgb[:3]) + (255,))
    return np.asarray(img, dtype=np.float32) / 255.0


def _blend(frame: np.ndarray, panel: np.ndarray, x: int, y: int) -> None:
    """Alpha-blend ``panel`` into ``frame`` (H, W, 3 uint8) at (x, y), clipped to the frame."""
    h = min(panel.shape[0], frame.shape[0] - y)
    w = min(panel.shape[1], frame.shape[1] - x)
    if h <= 0 or w <= 0:
        return
    p = panel[:h, :w]
    region = frame[y:y + h, x:x + w].astype(np.float32)
    alpha = p[..., 3:4]
    frame[y:y + h, x:x + w] = (region * (1 - alpha) + 255.0 * p[..., :3] * alpha + 0.5).astype(np.uint8)


# --------------------------------------------------------------------------- the replay
def camera_names(model) -> list[str]:
    """Cameras a replay accepts: ``fleet`` and the model's named cameras."""
    return [FLEET_CAMERA] + [model.camera(i).name for i in range(model.ncam) if model.camera(i).name]


def _active_backend() -> str:
    """The GL backend mujoco actually chose (read once, when mujoco was first imported)."""
    mod = sys.modules.get("mujoco.rendering.classic.gl_context")
    chosen = getattr(mod, "_MUJOCO_GL", None)
    return str(chosen if chosen is not None else os.environ.get("MUJOCO_GL", "")).lower()


def _make_renderer(model, height: int, width: int, max_geom: int):
    """mujoco.Renderer, or a one-line RenderError naming the cause and the remedy."""
    mujoco = _mujoco()
    backend = _active_backend()
    try:
        return mujoco.Renderer(model, height=height, width=width, max_geom=max_geom)
    except Exception as exc:  # EGL/OSMesa failures surface as ImportError, RuntimeError, AttributeError...
        cause = " ".join(str(exc).split()) or type(exc).__name__
        if backend != os.environ.get("MUJOCO_GL", "").lower():
            raise RenderError(
                f"cannot start off-screen OpenGL: mujoco was imported before MUJOCO_GL was set and chose "
                f"{backend or 'glfw'!r} ({cause}); import mjquad.viz.render before mujoco, or export MUJOCO_GL=egl"
            ) from None
        raise RenderError(
            f"cannot start off-screen OpenGL (MUJOCO_GL={backend or 'unset'}): {cause}; install the "
            "Debian packages libegl1 libgl1-mesa-dri libegl-mesa0 (apt-get install libegl1 libgl1-mesa-dri "
            "libegl-mesa0), or set MUJOCO_GL=osmesa with libosmesa6 installed"
        ) from None


def update_scene(renderer, model, data, camera) -> None:
    """``renderer.update_scene(data, camera)`` with the scene's camera placed first.

    mjv_updateScene draws an infinite plane (the floor) as a patch snapped to a grid under the
    scene's camera as it stood *before* the call moves that camera, so a frame's floor would depend
    on the frame rendered before it (a still then differs from the same video frame by up to 20
    levels on the floor). Placing the camera first makes each frame a function of its own pose."""
    mujoco = _mujoco()
    if not isinstance(camera, mujoco.MjvCamera):
        cam = mujoco.MjvCamera()
        cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, int(camera)
        camera = cam
    mujoco.mjv_updateCamera(model, data, camera, renderer.scene)
    renderer.update_scene(data, camera=camera)


def fleet_colors(n: int) -> np.ndarray:
    """``(n, 4)`` RGBA: the leader orange, the followers in turn from FOLLOWER_RGBA."""
    return np.array([_fleet().LEADER_RGBA] + [FOLLOWER_RGBA[i % len(FOLLOWER_RGBA)] for i in range(n - 1)])


class Decorations:
    """What a frame adds to MuJoCo's scene: links between the vehicles that talk, a fading trail
    per vehicle, a halo where a vehicle is too small to see (the leader in orange), a flash at each
    contact. Drawn into any ``MjvScene`` (a video frame's, the live viewer's user scene) from the
    samples ``times`` (K,) [s] and ``states`` (K, N, 12) given to :meth:`draw`."""

    def __init__(self, colors: np.ndarray, pairs, hits, vehicle_radius: float, opts: RenderOptions, fovy_deg: float):
        self.colors, self.pairs, self.hits = colors, pairs, hits
        self.vehicle_radius, self.opts, self.fovy = vehicle_radius, opts, fovy_deg
        self.n_agents = len(colors)
        self.line_px = max(1.0, opts.height / 360)  # link width [px]; trails are twice as wide

    def metres_per_px(self, cam_pos: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Size of one pixel [m] at each point's distance from the camera."""
        d = np.linalg.norm(points - cam_pos, axis=-1)
        return 2.0 * d * math.tan(math.radians(self.fovy) / 2) / self.opts.height

    def draw(self, scn, times: np.ndarray, states: np.ndarray, i: int, n: int, cam_pos: np.ndarray,
             dropping: np.ndarray | None = None) -> None:
        """Sample ``i`` of the first ``n`` (finite) ones; ``dropping``: per pair, its channel drops packets."""
        o = self.opts
        pos = states[i, :, :3]
        mpp = self.metres_per_px(cam_pos, pos)
        if o.links and len(self.pairs):
            for p, (a, b) in enumerate(self.pairs):
                rgba = np.array(LINK_RGBA)
                if dropping is not None and dropping[p]:
                    rgba[3] *= 0.25  # dimmed while the channel drops packets
                _connector(scn, pos[a], pos[b], self.line_px, rgba)
        if o.trail > 0:
            self._trails(scn, times, states, i, n)
        # A halo where the vehicle itself is too small to see; it fades out as the vehicle grows
        # on screen (full up to the halo size, gone at twice that) so it never hides the vehicle.
        radius = np.maximum(self.vehicle_radius, 0.5 * o.halo_px * mpp)
        vehicle_px = 2 * self.vehicle_radius / mpp
        fade = np.clip(2.0 - vehicle_px / o.halo_px, 0.0, 1.0)
        for a in np.nonzero(fade > 0)[0]:
            rgba = np.array(self.colors[a])
            rgba[3] = (0.75 if a == 0 else 0.45) * fade[a]  # the leader's more opaque: it reads as orange
            _sphere(scn, pos[a], radius[a], rgba)
        self._collision_flash(scn, times[i], cam_pos)

    def _collision_flash(self, scn, t: float, cam_pos: np.ndarray) -> None:
        """A red flash at each contact for COLLISION_FLASH s after it began (grows and fades)."""
        times, where = self.hits
        if not len(times):
            return
        age = t - times
        recent = np.nonzero((age >= 0) & (age < COLLISION_FLASH))[0]
        for e in recent:
            grow = age[e] / COLLISION_FLASH
            mpp = self.metres_per_px(cam_pos, where[e][None])[0]
            radius = max(2.0 * self.vehicle_radius, 0.6 * self.opts.halo_px * mpp) * (0.6 + 0.8 * grow)
            _sphere(scn, where[e], radius, np.array([1.0, 0.1, 0.05, 0.7 * (1.0 - grow)]))

    def _trails(self, scn, times: np.ndarray, states: np.ndarray, i: int, n: int) -> None:
        o = self.opts
        ts = times[i] - o.trail * np.arange(o.trail_segments + 1) / o.trail_segments
        ts = ts[ts >= times[0] - 1e-12]
        if len(ts) < 2:
            return
        idx = _sample_index(times, ts, n)
        idx[0] = i
        pts = states[idx, :, :3]  # (S+1, N, 3), newest first
        fade = 1.0 - np.arange(len(ts) - 1) / o.trail_segments
        width = 2.0 * self.line_px
        for a in range(self.n_agents):
            for j in range(len(ts) - 1):
                rgba = np.array(self.colors[a])
                rgba[3] = 0.9 * fade[j]
                _connector(scn, pts[j, a], pts[j + 1, a], width, rgba)


class Replay:
    """Frames of one result, rendered off-screen. Use as a context manager (frees the GL context).

    ``frame_at(k)`` renders video frame k (simulated time ``times[k]`` [s]); ``frames()`` yields
    them in order. The camera path is computed for the whole video up front (cheap, no rendering),
    so a still at time T looks exactly like the video frame at T.
    """

    def __init__(self, result: Result | str | os.PathLike, options: RenderOptions | None = None, *,
                 offscreen: bool = True, **overrides):
        mujoco, fleet_mod = _mujoco(), _fleet()
        self.result = _load(result)
        self.opts = dataclasses.replace(options or RenderOptions(), **overrides)
        r, o = self.result, self.opts
        if r.states.ndim != 3 or r.states.shape[0] < 1:
            raise ConfigError("result has no recorded states to render")
        self.n_agents = r.states.shape[1]
        self._n = _finite_rows(r)
        s0 = r.states[0]
        self.fleet = fleet_mod.build(fleet_mod.FleetSpec(positions=s0[:, :3], euler=s0[:, 3:6],
                                                         vehicle=r.meta.get("vehicle", "hummingbird")))
        self.vehicle_radius = self.fleet.spec.vehicle.radius  # m, rotor tip, from the compiled vehicle
        self.model = self.fleet.model
        valid = camera_names(self.model)
        if o.camera not in valid:
            raise ConfigError(f"camera = {o.camera!r}: expected one of {', '.join(valid)}")
        # The off-screen buffer must hold the frame; the scene asks for 1920x1080 only.
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, o.width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, o.height)
        # The spot light's shadow map puts a dark box near the horizon when the camera is close
        # (seen at t = 120 s of thesis-f); the sun's shadow below each vehicle is the depth cue kept.
        self.model.light_castshadow[self.model.light_type != mujoco.mjtLightType.mjLIGHT_DIRECTIONAL] = 0
        self.data = mujoco.MjData(self.model)
        self.times = frame_times(r, o)
        self.index = _sample_index(r.times, self.times, self._n)
        frame_states = take(r.states, self.index)  # (F, N, 12): the frames' samples only, however long the result
        self.frame_error = metrics.consensus_error(frame_states, getattr(r, "formation", None))  # e_c at each video frame
        self.pairs, self.pair_channels = _link_pairs(r)
        self.hits = _collision_marks(r)  # (times (K,), positions (K, 3)) of contact events, for the flash
        self.loss = _loss_flags(r, self.index)  # (F, E) at each video frame, or None
        self.colors = fleet_colors(self.n_agents)
        extra_geoms = self.n_agents * (o.trail_segments + 1) + len(self.pairs) + len(self.hits[0])
        # offscreen=False: no GL context (a window shows the model: mjquad.viz.viewer)
        self.renderer = _make_renderer(self.model, o.height, o.width, max_geom=2000 + extra_geoms) if offscreen else None
        self._cam = None
        if o.chase is not None and o.chase >= self.n_agents:
            raise ConfigError(f"chase = {o.chase}: expected an agent index in 0..{self.n_agents - 1}")
        if o.chase is not None:
            self._chase = mujoco.MjvCamera()
            self._chase.type = mujoco.mjtCamera.mjCAMERA_FREE
            self._chase.azimuth, self._chase.elevation, self._chase.distance = o.azimuth, -20.0, CHASE_DISTANCE
        if o.camera == FLEET_CAMERA:
            self._fovy = float(self.model.vis.global_.fovy)
            self.look, self.dist = camera_path(frame_states[:, :, :3], o, self._fovy, self.vehicle_radius)
            self._cam = mujoco.MjvCamera()
            self._cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            self._cam.azimuth, self._cam.elevation = o.azimuth, o.elevation
        else:
            self._cam_id = self.model.camera(o.camera).id
            self._fovy = float(self.model.cam_fovy[self._cam_id])
        self.decor = Decorations(self.colors, self.pairs, self.hits, self.vehicle_radius, o, self._fovy)
        self._px = max(11, round(o.height * 0.042))  # text height [px]: 15 at 360p, 30 at 720p
        self._legend = _text_panel([("\u25cf leader", fleet_mod.LEADER_RGBA), ("\u25cf followers", FOLLOWER_RGBA[0]),
                                    ("\u2014 link", LINK_RGBA)] if len(self.pairs) else
                                   [("\u25cf leader", fleet_mod.LEADER_RGBA), ("\u25cf followers", FOLLOWER_RGBA[0])],
                                   max(10, int(self._px * 0.8)))

    # -- lifecycle
    def __enter__(self) -> "Replay":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if getattr(self, "renderer", None) is not None:
            self.renderer.close()
            self.renderer = None

    def __len__(self) -> int:
        return len(self.times)

    # -- per frame
    @property
    def n_finite(self) -> int:
        """The leading samples with finite states (those a frame may show)."""
        return self._n

    def pose(self, k: int) -> None:
        """Set the model to the recorded state of frame k (kinematics only, no dynamics)."""
        self.pose_sample(self.index[k])

    def pose_sample(self, i: int) -> None:
        """Set the model to recorded sample i (kinematics only, no dynamics)."""
        st = self.result.states[i]
        q = self.data.qpos.reshape(self.n_agents, 7)
        q[:, :3] = st[:, :3]
        q[:, 3:] = euler_to_quat(st[:, 3:6])
        mujoco = _mujoco()
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)  # fixed/tracking cameras and lights follow the bodies

    def camera(self, k: int):
        """The camera argument for update_scene at frame k, and the camera position [m]."""
        if self._cam is None:
            return self._cam_id, self.data.cam_xpos[self._cam_id].copy()
        self._cam.lookat[:] = self.look[k]
        self._cam.distance = float(self.dist[k])
        return self._cam, free_camera_pos(self.look[k], float(self.dist[k]), self.opts.azimuth, self.opts.elevation)

    def frame_at(self, k: int) -> np.ndarray:
        """Render video frame k: (height, width, 3) uint8."""
        if not 0 <= k < len(self.times):
            raise ConfigError(f"frame {k}: expected 0 <= frame < {len(self.times)}")
        self.pose(k)
        cam, cam_pos = self.camera(k)
        update_scene(self.renderer, self.model, self.data, cam)
        self._decorate(self.renderer.scene, k, cam_pos)
        frame = self.renderer.render()
        if self.opts.chase is not None:
            self._chase_inset(frame, k)
        if self.opts.overlay:
            self._draw_overlay(frame, k)
        if k % 64 == 0:  # a streamed result: the trails' pages read so far go back to the page cache
            release_pages(self.result.states)
        return frame

    def _chase_inset(self, frame: np.ndarray, k: int) -> None:
        """Render the chase view of agent ``opts.chase`` (no decorations) and paste it, a third of
        the size (3 x 3 pixel means), into the bottom-right corner with a thin frame."""
        self._chase.lookat[:] = self.result.states[self.index[k], self.opts.chase, :3]
        update_scene(self.renderer, self.model, self.data, self._chase)
        view = self.renderer.render().astype(np.float32)
        h, w = (view.shape[0] // 3) // 2 * 2, (view.shape[1] // 3) // 2 * 2
        small = view[: 3 * h, : 3 * w].reshape(h, 3, w, 3, 3).mean(axis=(1, 3)).astype(np.uint8)
        m = max(2, self._px // 3)
        y, x = frame.shape[0] - h - m, frame.shape[1] - w - m
        frame[y - 2 : y + h + 2, x - 2 : x + w + 2] = 230
        frame[y : y + h, x : x + w] = small

    def frames(self) -> Iterator[np.ndarray]:
        for k in range(len(self.times)):
            yield self.frame_at(k)

    def frame_index(self, t: float) -> int:
        """The video frame nearest simulated time t [s]."""
        return int(np.argmin(np.abs(self.times - t)))

    def _decorate(self, scn, k: int, cam_pos: np.ndarray) -> None:
        dropping = None
        if self.loss is not None and len(self.pairs):
            dropping = np.array([self.loss[k, ch].any() for ch in self.pair_channels])
        self.decor.draw(scn, self.result.times, self.result.states, self.index[k], self._n, cam_pos, dropping)

    def _draw_overlay(self, frame: np.ndarray, k: int) -> None:
        i = self.index[k]
        r = self.result
        lines = [
            (f"t    {self.times[k]:6.1f} s   ({self.opts.speed:g}x)", (1, 1, 1)),
            (f"e_c  {self.frame_error[k]:9.3f} m", (1, 1, 1)),
            (_delay_text(r, i), (1, 1, 1)),
        ]
        m = max(4, self._px // 2)
        info = _text_panel(lines, self._px)
        _blend(frame, info, m, m)
        title = " ".join(str(x) for x in (r.meta.get("scenario", ""), f"topology {r.meta['topology']}"
                                           if "topology" in r.meta else "", f"N={self.n_agents}") if x)
        panel = _title_panel(title, self._px)
        h, w = frame.shape[:2]
        # Title and legend only where they fit beside the main panel (small frames keep the numbers).
        if w - panel.shape[1] - m > info.shape[1] + 2 * m:
            _blend(frame, panel, w - panel.shape[1] - m, m)
        if h - self._legend.shape[0] - m > info.shape[0] + 2 * m:
            _blend(frame, self._legend, m, h - self._legend.shape[0] - m)


@lru_cache(maxsize=8)
def _title_panel(text: str, px: int) -> np.ndarray:
    return _text_panel([(text, (0.85, 0.9, 1.0))], int(px * 0.85))


def _add_geom(scn):
    if scn.ngeom >= scn.maxgeom:
        return None  # scene full: drop decorations rather than fail the render
    g = scn.geoms[scn.ngeom]
    scn.ngeom += 1
    return g


_EYE = np.eye(3).ravel()
_ZERO3 = np.zeros(3)


def _connector(scn, a: np.ndarray, b: np.ndarray, width_px: float, rgba: np.ndarray) -> None:
    """A line width_px [px] wide from a to b (skipped when a and b coincide).

    Lines, not capsules: a capsule is hundreds of triangles drawn again in the shadow and floor
    reflection passes, which cost 25% of the frame for 100 trail segments on llvmpipe."""
    if np.dot(b - a, b - a) < 1e-12:
        return
    g = _add_geom(scn)
    if g is None:
        return
    mujoco = _mujoco()
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, _ZERO3, _ZERO3, _EYE, rgba.astype(np.float32))
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width_px, a, b)
    g.emission = 0.4  # trails and links stay bright on the shaded side
    g.category = mujoco.mjtCatBit.mjCAT_DECOR


def _sphere(scn, p: np.ndarray, radius: float, rgba: np.ndarray) -> None:
    g = _add_geom(scn)
    if g is None:
        return
    mujoco = _mujoco()
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, radius), p, _EYE, rgba.astype(np.float32))
    g.emission = 0.25
    g.category = mujoco.mjtCatBit.mjCAT_DECOR


# --------------------------------------------------------------------------- outputs
def _ffmpeg_exe() -> str:
    """imageio-ffmpeg's own ffmpeg binary (no system ffmpeg needed)."""
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


VIDEO_CRF = 15  # x264's constant rate factor: visually lossless for these scenes (18 is the usual "transparent")


def _mediapy():
    """mediapy, told to use imageio-ffmpeg's binary (no system ffmpeg needed)."""
    import mediapy

    mediapy.set_ffmpeg(_ffmpeg_exe())
    return mediapy


def write_video(frames, out_path: str | os.PathLike, width: int, height: int, fps: float) -> Path:
    """Encode ``frames`` ((height, width, 3) uint8 each) as an H.264 (yuv420p) mp4 at ``out_path``.

    The frames stream into ffmpeg (mediapy's ``VideoWriter``) and go to a hidden sibling of
    ``out_path`` renamed into place at the end, so a reader never sees half a video and a failure
    leaves no file behind (an earlier video at ``out_path`` survives it).
    """
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        with _mediapy().VideoWriter(tmp, (height, width), codec="h264", fps=fps, crf=VIDEO_CRF,
                                    ffmpeg_args=["-f", "mp4"]) as writer:  # the container whatever the suffix
            for frame in frames:
                f = np.ascontiguousarray(frame, dtype=np.uint8)
                if f.shape != (height, width, 3):
                    raise ValueError(f"frame of shape {f.shape}: expected ({height}, {width}, 3)")
                writer.add_image(f)
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out


def read_video(path: str | os.PathLike) -> tuple[np.ndarray, dict]:
    """Frames (F, H, W, 3) uint8 and ffmpeg's metadata (``fps``, ``size``...) of a video file."""
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    frames = [np.frombuffer(b, dtype=np.uint8).reshape(h, w, 3) for b in gen]
    return (np.stack(frames) if frames else np.zeros((0, h, w, 3), np.uint8)), meta

FRAMES_MAX_BYTES = 2 << 30  # frames() holds the whole video in memory; longer videos go to a file


class Frames(np.ndarray):
    """``(F, H, W, 3)`` uint8 frames with mediapy's ``metadata`` (its frame rate), which
    ``mediapy.show_video`` reads; numpy operations return plain arrays' behaviour."""

    metadata = None


def frames(result: Result | str | os.PathLike, **options) -> Frames:
    """Every video frame of ``result`` (as :func:`render_video` would encode them), in memory;
    refused (one line) where they would exceed :data:`FRAMES_MAX_BYTES`."""
    result = _load(result)
    o = dataclasses.replace(RenderOptions(), **options)
    n = len(frame_times(result, o))
    need = n * o.height * o.width * 3
    if need > FRAMES_MAX_BYTES:
        raise ConfigError(f"frames(): {n} frames of {o.width}x{o.height} need {need / 2**30:.1f} GiB, over "
                          f"{FRAMES_MAX_BYTES / 2**30:g} GiB; use video() (a file), a smaller size, or a higher speed")
    out = np.empty((n, o.height, o.width, 3), np.uint8).view(Frames)
    with Replay(result, o) as rep:
        for k in range(n):
            out[k] = rep.frame_at(k)
    out.metadata = _mediapy().VideoMetadata(n, (o.height, o.width), o.fps, None)
    return out


@dataclasses.dataclass(frozen=True, repr=False)
class Video:
    """An encoded H.264 mp4: ``data`` its bytes, ``fps`` its frame rate, ``path`` where it was
    written (or None). A notebook shows it inline (``_repr_html_``); ``mediapy.show_video(v)``
    plays its frames (iterated, decoded) at ``metadata.fps``."""

    data: bytes
    fps: float
    width: int
    height: int
    path: Path | None = None

    @property
    def metadata(self):
        return _mediapy().VideoMetadata(-1, (self.height, self.width), self.fps, None)

    def __iter__(self):
        import tempfile

        with tempfile.NamedTemporaryFile(suffix=".mp4") as f:
            f.write(self.data)
            f.flush()
            yield from read_video(f.name)[0]

    def __repr__(self) -> str:
        return f"Video({self.width}x{self.height}, {self.fps:g} fps, {len(self.data)} bytes, path={self.path})"

    def _repr_html_(self) -> str:
        import base64

        src = base64.b64encode(self.data).decode("ascii")
        return (f'<video controls loop muted width="{self.width}" height="{self.height}" '
                f'src="data:video/mp4;base64,{src}"></video>')


def video(result: Result | str | os.PathLike, path: str | os.PathLike | None = None, **options) -> Video:
    """``result``'s video (:func:`render_video`'s), as a :class:`Video`; written to ``path`` too
    when given (else only held in memory)."""
    import tempfile

    o = dataclasses.replace(RenderOptions(), **options)
    if path is not None:
        out = render_video(result, path, **options)
        return Video(out.read_bytes(), o.fps, o.width, o.height, out)
    with tempfile.TemporaryDirectory(prefix="mjquad-video-") as tmp:
        out = render_video(result, Path(tmp) / "video.mp4", **options)
        return Video(out.read_bytes(), o.fps, o.width, o.height, None)



def render_video(result: Result | str | os.PathLike, out_path: str | os.PathLike, *, progress: bool = False,
                 **options) -> Path:
    """Replay ``result`` (a Result or a result directory) into an H.264 mp4 at ``out_path``.

    ``options`` are :class:`RenderOptions` fields (width, height, fps, speed, camera, ...).
    Returns the path written. ``progress`` forces the progress bar (it shows on a terminal anyway).
    """
    with Replay(result, **options) as rep:
        o = rep.opts
        with Progress(len(rep), "render", " frames", force=progress) as bar:
            def frames():
                for k in range(len(rep)):
                    yield rep.frame_at(k)
                    bar.update(k + 1)

            return write_video(frames(), out_path, o.width, o.height, o.fps)


def render_still(result: Result | str | os.PathLike, t: float, out_path: str | os.PathLike, **options) -> Path:
    """The video frame nearest simulated time ``t`` [s], written as a PNG (same camera as the video)."""
    r = _load(result)
    with Replay(r, **options) as rep:
        if not rep.times[0] - 1e-9 <= t <= r.times[rep._n - 1] + 1e-9:
            raise ConfigError(f"--frame {t!r}: expected a time in [{rep.times[0]:g}, {r.times[rep._n - 1]:g}] s")
        frame = rep.frame_at(rep.frame_index(t))
    from PIL import Image

    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        Image.fromarray(frame).save(tmp, format="PNG")
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


provide_view("frames", frames)
provide_view("video", video)
