"""Off-screen video of a logged run: MuJoCo's renderer in, an H.264 MP4 out.

The renderer replays a log; it never touches the simulation. It works on its own copy of
the scene's model (so render-only settings such as multisampling and shadow casting do not
leak into the physics model) and its own ``MjData``, into which it writes each frame's
logged free-joint ``qpos`` and runs kinematics only.

Time base: one second of simulated time is one second of video. Frame ``k`` shows the
logged sample nearest to ``k / fps`` (frames are sampled, not every log row is drawn).

Cost on a CPU (Mesa llvmpipe, 2 cores, 1280x720; ``benchmarks/bench_render.py``)
------------------------------------------------------------------------------
* Ground planes: MuJoCo subdivides a plane into grid cells of its third size parameter
  (up to 200 x 200 cells) for per-vertex lighting; a 0.1 m spacing means 40 000 cells
  that cost more than everything else in the frame. The scene builder now uses a coarse
  spacing itself; the render copy still coarsens any plane a user's model brings. Under
  directional lights
  the subdivision changes nothing visible (max 2/255 per pixel measured), so the render copy
  draws each finite plane with :data:`PLANE_RENDER_CELLS` cells per side (~2x faster).
* Multisample anti-aliasing roughly halves the frame rate, whatever the sample count
  (1, 2 or 4), so the default renders without it (``VideoOptions.antialias_samples=0``).
* Shadows need a shadow-map pass per frame and the scene's light to cast shadows; they are
  off by default (~3x slower). ``shadows=True`` turns shadow casting on for the scene's
  lights on the render copy, with a shadow map of at most :data:`SHADOW_MAP_SIZE` px.
* x264's default preset ("medium") encodes 1280x720 at about the rate llvmpipe renders it;
  ``"veryfast"`` is ~1.8x faster at a similar size for these scenes and is the default.
* Every trail or link segment is one MuJoCo geom, i.e. one draw call (~5-10 us each on
  llvmpipe); trails are thinned to at most :data:`TRAIL_SEGMENT_BUDGET` segments in all,
  and finished segments are kept in the scene's geom buffer instead of being rebuilt in
  Python every frame (``_Decoration``).

OpenGL: ``MUJOCO_GL`` is chosen once, in ``quadformation/__init__.py`` (EGL by default).
"""

from __future__ import annotations

import importlib
import math
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from quadformation.errors import RenderError
from quadformation.scene import Scene

#: Camera modes of :class:`VideoOptions`.
CAMERAS = ("tracking", "overview")

#: Free-camera elevation, deg (negative looks down): tracking and overview views.
TRACKING_ELEVATION = -25.0
OVERVIEW_ELEVATION = -35.0
#: Free-camera azimuth, deg: looks from the +x/-y quadrant, so the paper's formation
#: (leader ahead on +x, followers either side) reads left to right.
CAMERA_AZIMUTH = 135.0
#: Tracking distance = FRAME_MARGIN * spread / tan(fovy / 2) + MIN_CAMERA_DISTANCE, m;
#: spread is the largest drone distance from the centroid: a margin of 1 fits that sphere
#: in the vertical field of view (viewed from above, the group fills less of it); the
#: minimum keeps one drone (0.45 m across) a readable size.
FRAME_MARGIN = 1.0
MIN_CAMERA_DISTANCE = 2.0
#: Overview distance = OVERVIEW_MARGIN * R / sin(fovy / 2) + MIN_CAMERA_DISTANCE, m, with R
#: the half-diagonal of the trajectory's bounding box (the sphere of radius R fits the view).
OVERVIEW_MARGIN = 1.05
#: Width (standard deviation) of the camera's zero-phase smoothing, s: removes jitter
#: faster than this, adds no lag.
CAMERA_SMOOTHING = 0.5
#: At most this many trail segments (geoms) in a frame, all drones together; the trail is
#: thinned to a coarser stride to stay within it (~5 ms of rendering on llvmpipe at 720p).
TRAIL_SEGMENT_BUDGET = 1000
#: Line widths at 720 px image height, px; scaled with the image height.
TRAIL_WIDTH_720 = 3.0
LINK_WIDTH_720 = 2.0
#: Opacity of leader-to-follower links (trails are opaque).
LINK_ALPHA = 0.6
#: Grid cells per side of a finite ground plane on the render copy (see module docstring);
#: planes already coarser keep their spacing.
PLANE_RENDER_CELLS = 8
#: Largest shadow map, px, when shadows are on (MuJoCo's default 4096 costs ~1.5x more on
#: llvmpipe and the drones' shadows read the same at 2048).
SHADOW_MAP_SIZE = 2048
#: x264 presets, fastest first (``VideoOptions.preset``).
X264_PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow",
                "slower", "veryslow")
#: Largest macroblock tried when the size allows (no rescaling is ever done).
_MACRO_BLOCKS = (16, 8, 4, 2)


def _is_int(value) -> bool:
    """An integer (Python or NumPy), not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


@dataclass(frozen=True)
class VideoOptions:
    """How a run is rendered.

    Attributes
    ----------
    width, height : int, px; even (H.264 with yuv420p), at most the scene's off-screen
        framebuffer (``build_scene(..., render_size=(w, h))``).
    fps : float, frames per second of video and of simulated time (1 s sim = 1 s video).
    camera : ``"tracking"`` follows the formation's centroid at a distance that fits its
        spread (smoothed, no jitter); ``"overview"`` is fixed and sees the bounding box of
        the whole trajectory.
    shadows : bool, the scene's lights cast shadows (a shadow-map pass per frame; ~3x
        slower on llvmpipe).
    trails : bool, each drone's path so far as a line in its hull colour.
    links : bool, leader-to-follower lines.
    trail_stride : int, use every k-th frame's position as a trail point (further thinned
        to stay within :data:`TRAIL_SEGMENT_BUDGET`).
    crf : int or None, x264 constant rate factor 0 (lossless) .. 51 (worst); None keeps
        the encoder's default (23).
    antialias_samples : int, multisample anti-aliasing samples (MuJoCo's
        ``vis.quality.offsamples``, set on the render copy of the model); 0 is off, the
        fast default on CPU renderers; 4 gives smooth edges at about half the frame rate.
    preset : str, x264 speed preset, one of :data:`X264_PRESETS`; ``"veryfast"`` encodes
        1280x720 about 1.8x faster than x264's default ``"medium"`` at a similar file size
        for these scenes, which matters when rendering and encoding share a CPU.
    """

    width: int = 1280
    height: int = 720
    fps: float = 30.0
    camera: str = "tracking"
    shadows: bool = False
    trails: bool = True
    links: bool = True
    trail_stride: int = 1
    crf: int | None = None
    antialias_samples: int = 0
    preset: str = "veryfast"

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if not _is_int(value) or value <= 0:
                raise RenderError(f"video {name} must be a positive integer (px), got {value!r}")
            if value % 2:
                raise RenderError(f"video {name} must be even for H.264 with yuv420p, got "
                                  f"{value}; use {value - 1} or {value + 1}")
        if (isinstance(self.fps, bool) or not isinstance(self.fps, (int, float))
                or not math.isfinite(self.fps) or self.fps <= 0):
            raise RenderError(f"video fps must be a finite number > 0 (frames/s), "
                              f"got {self.fps!r}")
        if self.camera not in CAMERAS:
            raise RenderError(f"video camera must be one of {', '.join(map(repr, CAMERAS))}, "
                              f"got {self.camera!r}")
        for name in ("shadows", "trails", "links"):
            if not isinstance(getattr(self, name), bool):
                raise RenderError(f"video {name} must be true or false, "
                                  f"got {getattr(self, name)!r}")
        if not _is_int(self.trail_stride) or self.trail_stride < 1:
            raise RenderError(f"video trail_stride must be an integer >= 1 (frames), "
                              f"got {self.trail_stride!r}")
        if self.crf is not None and (not _is_int(self.crf) or not 0 <= self.crf <= 51):
            raise RenderError(f"video crf must be an integer in 0..51 (x264: 0 lossless, "
                              f"23 default, 51 worst) or unset, got {self.crf!r}")
        if not _is_int(self.antialias_samples) or not 0 <= self.antialias_samples <= 16:
            raise RenderError(f"video antialias_samples must be an integer in 0..16 "
                              f"(0 off, 4 smooth), got {self.antialias_samples!r}")
        if self.preset not in X264_PRESETS:
            raise RenderError(f"video preset must be one of {', '.join(X264_PRESETS)}, "
                              f"got {self.preset!r}")


@dataclass(frozen=True)
class VideoInfo:
    """What :func:`render_video` wrote.

    Attributes
    ----------
    path : Path of the MP4 file.
    frames : int, number of frames.
    width, height : int, px.
    fps : float, frames per second.
    seconds_wall : float, s of wall-clock time spent rendering and encoding.
    """

    path: Path
    frames: int
    width: int
    height: int
    fps: float
    seconds_wall: float


@dataclass(frozen=True)
class CameraPath:
    """The free camera of every frame.

    Attributes
    ----------
    lookat : (F, 3) m, world frame, point the camera looks at.
    distance : (F,) m, from ``lookat`` to the camera.
    azimuth, elevation : float, deg (MuJoCo free-camera convention).
    """

    lookat: np.ndarray
    distance: np.ndarray
    azimuth: float
    elevation: float


# --- pure helpers -------------------------------------------------------------------------
def frame_times(t_end: float, fps: float) -> np.ndarray:
    """Times of the video frames, s: ``k / fps`` for k = 0, 1, ... while ``<= t_end``.

    Parameters
    ----------
    t_end : float, s, last logged time (>= 0).
    fps : float, frames per second (> 0).

    Returns
    -------
    (F,) s, F = floor(t_end * fps + 1e-9 fps) + 1; the tolerance of 1e-9 s keeps a frame
    that lands on ``t_end`` up to rounding.
    """
    if not (math.isfinite(t_end) and t_end >= 0):
        raise RenderError(f"video end time must be finite and >= 0 s, got {t_end!r}")
    if not (math.isfinite(fps) and fps > 0):
        raise RenderError(f"video fps must be finite and > 0, got {fps!r}")
    n = int(math.floor((t_end + 1e-9) * fps)) + 1
    k = np.arange(n + 1)
    t = k / fps
    return t[t <= t_end + 1e-9]


def nearest_samples(times: np.ndarray, t_query: np.ndarray) -> np.ndarray:
    """Index of the logged sample nearest to each query time (ties go to the earlier one).

    Parameters
    ----------
    times : (T,) s, increasing.
    t_query : (F,) s.

    Returns
    -------
    (F,) int indices into ``times``.
    """
    times = np.asarray(times, dtype=float)
    t_query = np.asarray(t_query, dtype=float)
    if len(times) == 1:
        return np.zeros(len(t_query), dtype=int)
    right = np.clip(np.searchsorted(times, t_query), 1, len(times) - 1)
    left = right - 1
    take_left = (t_query - times[left]) <= (times[right] - t_query)
    return np.where(take_left, left, right)


def _smooth(x: np.ndarray, fps: float, tau: float) -> np.ndarray:
    """Gaussian-weighted local-linear smoothing along axis 0 (zero phase, no lag).

    Each frame is replaced by the value at that frame of a straight line fitted, with
    Gaussian weights of standard deviation ``tau`` s, to the samples around it. Straight
    flight is reproduced exactly, up to the first and last frames; jitter faster than
    ~``tau`` is removed.

    Parameters
    ----------
    x : (F, ...) samples at ``fps``.
    fps : sample rate, 1/s.
    tau : float, s.
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    sigma = tau * fps  # frames
    half = int(math.ceil(3 * sigma))
    if n < 2 or half < 1:
        return x.copy()
    j = np.arange(-half, half + 1, dtype=float)
    g = np.exp(-0.5 * (j / sigma) ** 2)
    flat = x.reshape(n, -1)

    def corr(a: np.ndarray, kernel: np.ndarray) -> np.ndarray:
        # sum_j kernel[j] a[k + j] with a = 0 outside [0, n): the weights vanish there.
        return np.convolve(a, kernel[::-1], mode="full")[half:half + n]

    ones = np.ones(n)
    s0, s1, s2 = corr(ones, g), corr(ones, g * j), corr(ones, g * j * j)
    det = s0 * s2 - s1 * s1
    out = np.empty_like(flat)
    for c in range(flat.shape[1]):
        t0, t1 = corr(flat[:, c], g), corr(flat[:, c], g * j)
        out[:, c] = (s2 * t0 - s1 * t1) / det
    return out.reshape(x.shape)


def _running_max(x: np.ndarray, half_window: int) -> np.ndarray:
    """Max of ``x`` over [k - half_window, k + half_window] for each k, (F,)."""
    if half_window < 1:
        return x.copy()
    padded = np.pad(x, half_window, mode="edge")
    return np.lib.stride_tricks.sliding_window_view(padded, 2 * half_window + 1).max(axis=1)


def camera_path(pos_frames: np.ndarray, pos_all: np.ndarray, *, fps: float, camera: str,
                fovy: float) -> CameraPath:
    """Free camera for every frame.

    Parameters
    ----------
    pos_frames : (F, N, 3) m, world frame, drone positions at the frames.
    pos_all : (T, N, 3) m, every logged position (the overview camera frames them all).
    fps : frames per second.
    camera : one of :data:`CAMERAS`.
    fovy : vertical field of view, deg (``model.vis.global_.fovy``).

    Returns
    -------
    CameraPath
    """
    half_fov = math.radians(fovy) / 2
    n_frames = len(pos_frames)
    if camera == "overview":
        lo = pos_all.reshape(-1, 3).min(axis=0)
        hi = pos_all.reshape(-1, 3).max(axis=0)
        radius = 0.5 * float(np.linalg.norm(hi - lo))
        dist = OVERVIEW_MARGIN * radius / math.sin(half_fov) + MIN_CAMERA_DISTANCE
        return CameraPath(lookat=np.tile(0.5 * (lo + hi), (n_frames, 1)),
                          distance=np.full(n_frames, dist), azimuth=CAMERA_AZIMUTH,
                          elevation=OVERVIEW_ELEVATION)
    centroid = pos_frames.mean(axis=1)
    spread = np.linalg.norm(pos_frames - centroid[:, None, :], axis=-1).max(axis=1)
    need = FRAME_MARGIN * spread / math.tan(half_fov) + MIN_CAMERA_DISTANCE
    # Hold the largest need over the smoothing window first, so smoothing does not dip
    # below what a frame needs when the group spreads quickly.
    need = _running_max(need, int(round(2 * CAMERA_SMOOTHING * fps)))
    return CameraPath(lookat=_smooth(centroid, fps, CAMERA_SMOOTHING),
                      distance=_smooth(need, fps, CAMERA_SMOOTHING),
                      azimuth=CAMERA_AZIMUTH, elevation=TRACKING_ELEVATION)


def trail_stride(n_frames: int, n_drones: int, requested: int) -> int:
    """Frame stride of trail points that keeps every frame within the segment budget.

    One stride for the whole video, so trail points never jump between frames.
    """
    per_drone = max(1, TRAIL_SEGMENT_BUDGET // max(1, n_drones))
    return max(int(requested), math.ceil(n_frames / per_drone))


def hull_colours(scene: Scene) -> np.ndarray:
    """(N, 4) float32 RGBA of each drone's hull geom (``<name>/hull``)."""
    m = scene.model
    return np.array([m.geom_rgba[m.geom(f"{name}/hull").id] for name in scene.names],
                    dtype=np.float32)


def _macro_block(width: int, height: int) -> int:
    for mb in _MACRO_BLOCKS:
        if width % mb == 0 and height % mb == 0:
            return mb
    return 1


def _gl_backend() -> str | None:
    """The OpenGL backend MuJoCo chose when it was imported (egl, osmesa, glfw, ...)."""
    try:
        module = importlib.import_module("mujoco.gl_context").GLContext.__module__
    except Exception:  # no backend at all: the error text below says what failed
        return None
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "mujoco" else None


def _gl_error(err: BaseException) -> RenderError:
    env = os.environ.get("MUJOCO_GL")
    backend = _gl_backend() or env or "<unset>"
    late = ""
    if env and backend != env.lower().strip():
        late = (f" (MUJOCO_GL is now {env!r}, but MuJoCo was imported before it was set and "
                f"uses {backend!r}: import quadformation before mujoco, or export MUJOCO_GL)")
    return RenderError(
        f"MuJoCo could not start off-screen OpenGL via MUJOCO_GL={backend}{late}; install "
        "Mesa's EGL with `apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri` (or set "
        "MUJOCO_GL=osmesa, which needs `apt-get install libosmesa6`), or run without video "
        f"using `--no-video`. Original error: {type(err).__name__}: {err}")


def _make_renderer(model: mujoco.MjModel, height: int, width: int,
                   max_geom: int) -> mujoco.Renderer:
    try:
        return mujoco.Renderer(model, height=height, width=width, max_geom=max_geom)
    except Exception as err:  # any failure here is the GL stack; sizes are checked before
        raise _gl_error(err) from err


def check_gl() -> None:
    """Raise :class:`RenderError` if an off-screen OpenGL context cannot be made.

    Cheap (a 16x16 framebuffer of an empty model); call it before a long run that ends in
    a video so a missing EGL fails in seconds, not after the simulation.
    """
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><visual><global offwidth="16" offheight="16"/>'
        '<quality offsamples="0" shadowsize="0"/></visual></mujoco>')
    data = mujoco.MjData(model)
    renderer = _make_renderer(model, 16, 16, max_geom=10)
    try:
        renderer.update_scene(data)
        renderer.render()
    except Exception as err:
        raise _gl_error(err) from err
    finally:
        renderer.close()


# --- scene decoration -----------------------------------------------------------------
_EYE3 = np.eye(3).ravel()
_ZERO3 = np.zeros(3)


def _add_line(scn: mujoco.MjvScene, p0: np.ndarray, p1: np.ndarray, rgba: np.ndarray,
              width: float) -> bool:
    """Append one line geom from p0 to p1 (m, world); False if the scene is full."""
    if scn.ngeom >= scn.maxgeom:
        return False
    if not np.any(p0 != p1):  # a zero-length connector has no direction
        return True
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_NONE, _ZERO3, _ZERO3, _EYE3, rgba)
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width, p0, p1)
    g.castshadow = 0
    scn.ngeom += 1
    return True


class _Decoration:
    """Trails and links, added to the scene after ``update_scene`` and before ``render``.

    A trail's finished segments do not change from frame to frame, and
    ``mjv_updateScene`` rewrites only the model's own geoms at the front of the geom
    buffer. So finished segments stay in the buffer after those, and each frame only
    appends the segments finished since the last frame, then the live ones (last trail
    point to each drone, and the links), which the next frame overwrites. If the number
    of model geoms changes (other visual options), every segment is written again.

    Parameters
    ----------
    pos_frames : (F, N, 3) m, world frame, drone positions at the frames.
    stride : int, frames between trail points (points at frames 0, stride, 2 stride, ...).
    colours : (N, 4) float32 RGBA of the drones.
    options : VideoOptions (trails, links, height for the line widths).
    """

    def __init__(self, pos_frames: np.ndarray, stride: int, colours: np.ndarray,
                 options: VideoOptions):
        self.pos = pos_frames
        self.stride = stride
        self.colours = colours
        self.link_colours = colours.copy()
        self.link_colours[:, 3] = LINK_ALPHA
        self.trails = options.trails
        self.links = options.links
        scale = options.height / 720.0
        self.trail_width = max(1.0, TRAIL_WIDTH_720 * scale)
        self.link_width = max(1.0, LINK_WIDTH_720 * scale)
        self._base = -1  # model geoms in the scene when the finished segments were written
        self._points_done = 0  # trail points whose segment to the next point is written
        self._segments = 0  # finished segments in the buffer after the model's geoms

    def add(self, scn: mujoco.MjvScene, frame: int) -> None:
        now = self.pos[frame]
        n = self.pos.shape[1]
        if self.trails:
            if scn.ngeom != self._base or not _REUSE_TRAIL_GEOMS:
                self._base, self._points_done, self._segments = scn.ngeom, 0, 0
            scn.ngeom = self._base + self._segments
            last = frame // self.stride  # index of the newest trail point
            for k in range(self._points_done, last):
                a = self.pos[k * self.stride]
                b = self.pos[(k + 1) * self.stride]
                for i in range(n):
                    _add_line(scn, a[i], b[i], self.colours[i], self.trail_width)
            self._points_done = last
            self._segments = scn.ngeom - self._base
            tail = self.pos[last * self.stride]
            for i in range(n):
                _add_line(scn, tail[i], now[i], self.colours[i], self.trail_width)
        if self.links:
            for i in range(1, n):
                _add_line(scn, now[0], now[i], self.link_colours[i], self.link_width)


#: Keep finished trail segments in the geom buffer between frames (see _Decoration).
_REUSE_TRAIL_GEOMS = True


# --- rendering ----------------------------------------------------------------------------
def _check_inputs(scene: Scene, times: np.ndarray, qpos: np.ndarray,
                  options: VideoOptions) -> None:
    if times.ndim != 1 or len(times) < 1:
        raise RenderError(f"render times must be a (T,) array with T >= 1, got {times.shape}")
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
        raise RenderError("render times must be finite and strictly increasing (s)")
    if qpos.shape != (len(times), scene.n_drones, 7):
        raise RenderError(f"render qpos must be (T, N, 7) = ({len(times)}, {scene.n_drones}, 7) "
                          f"(free-joint position and quaternion per drone), got {qpos.shape}")
    if not np.all(np.isfinite(qpos)):
        raise RenderError("render qpos holds NaN or inf; the run diverged before the end of "
                          "the log (truncate the log or fix the run)")
    vis = scene.model.vis.global_
    if options.width > vis.offwidth or options.height > vis.offheight:
        raise RenderError(
            f"video size {options.width}x{options.height} px exceeds the scene's off-screen "
            f"framebuffer {vis.offwidth}x{vis.offheight} px (model.vis.global_.offwidth/"
            f"offheight); build the scene with build_scene(..., render_size=({options.width}, "
            f"{options.height})) or lower VideoOptions.width/height")


def render_model(model: mujoco.MjModel, options: VideoOptions) -> mujoco.MjModel:
    """A copy of ``model`` with the render-only settings of ``options`` applied.

    Multisampling (``vis.quality.offsamples``), shadow casting of every light and the shadow
    map size, and a coarse rendering grid on finite planes (module docstring). The physics
    of the copy are untouched; the original model is not modified.
    """
    m = model.__copy__()
    m.vis.quality.offsamples = options.antialias_samples
    if options.shadows:
        m.light_castshadow[:] = 1
        m.vis.quality.shadowsize = min(int(m.vis.quality.shadowsize), SHADOW_MAP_SIZE)
    planes = np.flatnonzero(m.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
    for g in planes:
        half = float(max(m.geom_size[g, 0], m.geom_size[g, 1]))
        if half > 0:  # a zero half-size is an infinite plane, drawn without the grid
            m.geom_size[g, 2] = max(float(m.geom_size[g, 2]), 2 * half / PLANE_RENDER_CELLS)
    return m


def iter_frames(scene: Scene, times: np.ndarray, qpos: np.ndarray, *,
                options: VideoOptions = VideoOptions()) -> Iterator[np.ndarray]:
    """Render the frames of a logged run, one at a time, without encoding.

    Parameters
    ----------
    scene : Scene the run was simulated in (its model is copied, never modified).
    times : (T,) s, increasing, the log's sample times.
    qpos : (T, N, 7) each drone's free-joint qpos at those times: position (m, world) and
        quaternion (w, x, y, z).
    options : VideoOptions.

    Returns
    -------
    Iterator of (height, width, 3) uint8 RGB images, one per frame at
    ``frame_times(times[-1], fps)``. Inputs are checked at once; OpenGL starts at the first
    frame and is released when the iterator is exhausted or closed.
    """
    times = np.asarray(times, dtype=float)
    qpos = np.asarray(qpos, dtype=float)
    _check_inputs(scene, times, qpos, options)
    return _frames(scene, times, qpos, options)


def _frames(scene: Scene, times: np.ndarray, qpos: np.ndarray,
            options: VideoOptions) -> Iterator[np.ndarray]:
    t_frames = frame_times(float(times[-1]), float(options.fps))
    samples = nearest_samples(times, t_frames)
    pos_frames = qpos[samples, :, :3]
    n_frames, n_drones = pos_frames.shape[:2]

    # Render-only settings go on a copy: the scene's model stays as the physics built it.
    model = render_model(scene.model, options)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    qidx = (scene.qpos_adr[:, None] + np.arange(7)).ravel()

    cam_path = camera_path(pos_frames, qpos[..., :3], fps=float(options.fps),
                           camera=options.camera, fovy=float(model.vis.global_.fovy))
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.azimuth = cam_path.azimuth
    cam.elevation = cam_path.elevation

    stride = trail_stride(n_frames, n_drones, options.trail_stride)
    n_trail = n_drones * (n_frames // stride + 2) if options.trails else 0
    n_link = n_drones if options.links else 0
    decoration = _Decoration(pos_frames, stride, hull_colours(scene), options)

    # The model's own geoms (every geom is drawn once with the default visual options) plus
    # the decoration, with headroom for anything mjv_updateScene adds. Trails never need
    # more than this (trail_stride), so nothing is dropped.
    max_geom = model.ngeom + n_trail + n_link + 100
    renderer = _make_renderer(model, options.height, options.width, max_geom)
    try:
        scn = renderer.scene
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = options.shadows
        for f in range(n_frames):
            data.qpos[qidx] = qpos[samples[f]].ravel()
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            cam.lookat[:] = cam_path.lookat[f]
            cam.distance = cam_path.distance[f]
            renderer.update_scene(data, cam)
            decoration.add(scn, f)
            yield renderer.render()
    finally:
        renderer.close()


def render_video(scene: Scene, times: np.ndarray, qpos: np.ndarray, path: str | os.PathLike, *,
                 options: VideoOptions = VideoOptions(), progress: bool = True) -> VideoInfo:
    """Render a logged run to an H.264 MP4 (yuv420p), 1 s of simulated time per second.

    Parameters
    ----------
    scene : Scene the run was simulated in (its model is copied, never modified; no
        ``MjData`` of the caller is read or written).
    times : (T,) s, increasing, the log's sample times.
    qpos : (T, N, 7) each drone's free-joint qpos at those times: position (m, world) and
        quaternion (w, x, y, z).
    path : output file, ``.mp4``; its directory is created if missing. Written through a
        ``<name>.partial.mp4`` file that is renamed at the end, so an interrupted or
        failed render deletes the partial file and leaves ``path`` as it was (absent, or
        the previous video): never a truncated MP4.
    options : VideoOptions.
    progress : show a progress bar on stderr.

    Returns
    -------
    VideoInfo

    Raises
    ------
    RenderError
        Inputs of the wrong shape, a size beyond the scene's framebuffer (build the scene
        with ``render_size=(w, h)``), OpenGL that cannot start, or ffmpeg failing.
    """
    import imageio.v2 as imageio
    from tqdm import tqdm

    t0 = time.perf_counter()
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise RenderError(f"video path must end in .mp4 (H.264 MP4), got {str(path)!r}")
    times = np.asarray(times, dtype=float)
    qpos = np.asarray(qpos, dtype=float)
    _check_inputs(scene, times, qpos, options)
    n_frames = len(frame_times(float(times[-1]), float(options.fps)))

    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.stem + ".partial.mp4")
    frames = iter_frames(scene, times, qpos, options=options)
    writer = None
    written = 0
    try:
        with tqdm(total=n_frames, desc=f"video {path.name}", unit="frame", file=sys.stderr,
                  disable=not progress) as bar:
            # The first frame starts OpenGL: a GL failure happens before any file exists.
            for image in frames:
                if writer is None:
                    writer = _open_writer(imageio, partial, options)
                try:
                    writer.append_data(image)
                except Exception as err:
                    raise RenderError(f"ffmpeg failed while writing {partial}: {err}") from err
                written += 1
                bar.update()
        if writer is not None:
            try:
                writer.close()
            except Exception as err:
                raise RenderError(f"ffmpeg failed to finish {partial}: {err}") from err
            writer = None
        os.replace(partial, path)
    except BaseException:
        if writer is not None:
            try:
                writer.close()
            except Exception:  # already failing; the original error is the one to report
                pass
        partial.unlink(missing_ok=True)
        raise
    finally:
        frames.close()
    return VideoInfo(path=path, frames=written, width=options.width, height=options.height,
                     fps=float(options.fps), seconds_wall=time.perf_counter() - t0)


def _open_writer(imageio, path: Path, options: VideoOptions):
    output_params = ["-preset", options.preset]
    if options.crf is not None:
        output_params += ["-crf", str(options.crf)]
    try:
        return imageio.get_writer(
            path, format="FFMPEG", mode="I", fps=float(options.fps), codec="libx264",
            pixelformat="yuv420p", quality=None, output_params=output_params,
            macro_block_size=_macro_block(options.width, options.height),
            ffmpeg_log_level="error")
    except Exception as err:
        raise RenderError(f"could not start ffmpeg to write {path}: {err}; imageio-ffmpeg "
                          "ships ffmpeg (`pip install imageio-ffmpeg`), or point "
                          "IMAGEIO_FFMPEG_EXE at an ffmpeg with libx264") from err
