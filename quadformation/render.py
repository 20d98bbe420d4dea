"""Off-screen video of a logged run: MuJoCo's renderer in, an H.264 MP4 out.

The renderer replays a log; it never touches the simulation. It works on its own copy of
the scene's model (so render-only settings such as multisampling and shadow casting do not
leak into the physics model) and its own ``MjData``, into which it writes each frame's
logged free-joint ``qpos`` and runs kinematics only. It imports neither numba nor the
simulation loop: a saved run re-renders from its ``trajectory.npz`` and ``scenario.toml``
alone (:func:`load_saved_run`, ``quadformation render RUN_DIR``).

What a frame shows (every part a :class:`VideoOptions` field, i.e. a ``[video]`` key)
------------------------------------------------------------------------------------
* The drones in their hull colours, each trail fading over its last ``trail_seconds``,
  leader-to-follower links, a drop-line from each drone to the floor with a ground marker
  (altitude reads without shadows), the leader's reference path for the next
  ``path_ahead`` seconds drawn faintly, and the target circle of radius R around the leader.
* A HUD drawn with MuJoCo's own overlay (``mjr_overlay``, ``mjr_label``): scenario name and
  case, simulated time, the leader's speed and altitude, the live formation radius and
  neighbour errors, the run's status, and the wind speed when the log carries a wind array;
  a legend of the drones' colours and names.
* Cameras: ``chase`` follows the formation with a first-order lag (motion reads against the
  floor grid), ``tracking`` follows it without lag, ``overview`` is fixed and fitted to the
  whole flight's bounding box, ``top`` looks straight down on that box, and ``composite``
  (the default) is the chase view with a top-down inset map that shows the formation
  against its target polygon.

Time base: one second of simulated time is one second of video. Frame ``k`` shows the
logged sample nearest to ``k / fps`` (frames are sampled, not every log row is drawn).

Cost on a CPU (Mesa llvmpipe, 2 cores, 1280x720; ``benchmarks/bench_render.py``)
------------------------------------------------------------------------------
* Ground planes: MuJoCo subdivides a plane into grid cells of its third size parameter
  (up to 200 x 200 cells) for per-vertex lighting; under directional lights the subdivision
  changes nothing visible (max 2/255 per pixel measured), so the render copy draws each
  finite plane with :data:`PLANE_RENDER_CELLS` cells per side (~2x faster).
* Multisample anti-aliasing roughly halves the frame rate, whatever the sample count
  (1, 2 or 4), so the default renders without it (``VideoOptions.antialias_samples=0``).
* Shadows need a shadow-map pass per frame and the scene's light to cast shadows (~3x
  slower): they are off by default and drop-lines with ground markers give the altitude
  cue instead. ``shadows=True`` turns shadow casting on for the scene's lights on the
  render copy, with a shadow map of at most :data:`SHADOW_MAP_SIZE` px.
* The inset map is a second ``mjr_render`` into a sub-viewport of the same framebuffer;
  the HUD is MuJoCo's bitmap-font overlay (a few draw calls, well under 1 ms a frame).
* x264's default preset ("medium") encodes 1280x720 at about the rate llvmpipe renders it;
  ``"veryfast"`` is ~1.8x faster at a similar size for these scenes and is the default.
* Every trail or link segment is one MuJoCo geom, i.e. one draw call (~5-10 us each on
  llvmpipe); trails are thinned to at most :data:`TRAIL_SEGMENT_BUDGET` segments in all.

OpenGL: ``MUJOCO_GL`` is chosen once, in ``quadformation/__init__.py`` (EGL by default).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from quadformation.config.video import CAMERAS, X264_PRESETS, VideoOptions  # noqa: F401
from quadformation.errors import ParameterError, RenderError
from quadformation.scene import Scene


#: Free-camera elevation, deg (negative looks down) of each camera.
TRACKING_ELEVATION = -25.0
CHASE_ELEVATION = -22.0
OVERVIEW_ELEVATION = -35.0
#: Almost straight down (exactly -90 deg leaves MuJoCo's free camera without an up axis).
TOP_ELEVATION = -89.9
#: Free-camera azimuth, deg: looks from the +x/-y quadrant, so the paper's formation
#: (leader ahead on +x, followers either side) reads left to right.
CAMERA_AZIMUTH = 135.0
#: Azimuth of the top-down views, deg: +x to the right and +y up in the picture.
TOP_AZIMUTH = 90.0
#: Tracking distance = FRAME_MARGIN * spread / tan(fovy / 2) + MIN_CAMERA_DISTANCE, m;
#: spread is the largest drone distance from the centroid: a margin of 1 fits that sphere
#: in the vertical field of view; the minimum keeps one drone (0.45 m across) readable.
FRAME_MARGIN = 1.0
MIN_CAMERA_DISTANCE = 2.0
#: Fixed cameras (overview, top) fit every logged position inside this fraction of the
#: half-width and half-height of the picture.
FIT_FILL = 0.9
#: Width (standard deviation) of the camera's zero-phase smoothing, s: removes jitter
#: faster than this, adds no lag.
CAMERA_SMOOTHING = 0.5
#: The inset map spans this many formation radii R from the leader to its edge (or the
#: farthest follower times INSET_MARGIN, if farther).
INSET_RADII = 2.0
INSET_MARGIN = 1.25
#: At most this many trail segments (geoms) in a frame, all drones together; the trail is
#: thinned to a coarser stride to stay within it (~5 ms of rendering on llvmpipe at 720p).
TRAIL_SEGMENT_BUDGET = 1000
#: Line widths at 720 px image height, px; scaled with the image height.
TRAIL_WIDTH_720 = 3.0
LINK_WIDTH_720 = 2.0
GUIDE_WIDTH_720 = 2.0
#: Opacity of leader-to-follower links, of drop-lines and of the oldest point of a fading
#: trail (its newest is opaque).
LINK_ALPHA = 0.6
DROP_ALPHA = 0.45
TRAIL_MIN_ALPHA = 0.1
#: The leader's path ahead: one point every PATH_AHEAD_STEP s, RGBA (faint dark red).
PATH_AHEAD_STEP = 0.1
PATH_AHEAD_RGBA = (0.55, 0.1, 0.1, 0.45)
#: Waypoints of the leader's path: small faint spheres, m and RGBA.
WAYPOINT_RADIUS = 0.04
WAYPOINT_RGBA = (0.55, 0.1, 0.1, 0.3)
#: Target circle of radius R around the leader (and the inset's target polygon), RGBA, and
#: segments per circle.
TARGET_RGBA = (0.15, 0.15, 0.15, 0.55)
CIRCLE_SEGMENTS = 48
#: Ground marker under each drone: a flat disc, radius and half-height m, opacity.
MARKER_RADIUS = 0.14
MARKER_HALF_HEIGHT = 0.002
MARKER_ALPHA = 0.55
#: Height of the floor, m (the scene's floor plane is z = 0).
FLOOR_Z = 0.0
#: Grid cells per side of a finite ground plane on the render copy (see module docstring);
#: planes already coarser keep their spacing.
PLANE_RENDER_CELLS = 8
#: Largest shadow map, px, when shadows are on (MuJoCo's default 4096 costs ~1.5x more on
#: llvmpipe and the drones' shadows read the same at 2048).
SHADOW_MAP_SIZE = 2048
#: MuJoCo font scale (mjtFontScale, %) for a 720 px high picture; scaled with the height
#: to the nearest of MuJoCo's steps (50 ... 300).
FONT_SCALE_720 = 150
#: Largest macroblock tried when the size allows (no rescaling is ever done).
_MACRO_BLOCKS = (16, 8, 4, 2)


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


@dataclass(frozen=True)
class Annotation:
    """What a video says about its run, beyond the drones' motion (HUD, legend, guides).

    Attributes
    ----------
    title : str, scenario name (HUD, first line).
    case : str, one line saying what the run is (the scenario's description).
    names : tuple of str, drone names, leader first (legend).
    radius : float, m, the formation radius R (target circle; nan: none drawn).
    neighbour_distance : float, m, d between adjacent followers (nan: not shown).
    status : str, the run's status (``completed``, ``diverged``, ``interrupted``).
    leader_ref : (T, 3) m, world frame, the leader's reference position at each logged
        time, or None (no path ahead).
    waypoints : (K, 3) m, world frame, waypoints of the leader's path, or None.
    wind : (T, N, 3) m/s, world frame, wind at each drone at each logged time, or None
        (the HUD then has no wind field).
    """

    title: str = ""
    case: str = ""
    names: tuple[str, ...] = ()
    radius: float = math.nan
    neighbour_distance: float = math.nan
    status: str = ""
    leader_ref: np.ndarray | None = None
    waypoints: np.ndarray | None = None
    wind: np.ndarray | None = None


def annotation_for(scenario, *, status: str = "", names=(), leader_ref=None,
                   wind=None) -> Annotation:
    """The :class:`Annotation` of a run of ``scenario`` (a ``scenario.Scenario``).

    Parameters
    ----------
    scenario : the run's resolved scenario (name, description, R, d, the leader's path).
    status : the run's status.
    names : drone names, leader first (default ``leader``, ``follower1``, ...).
    leader_ref : (T, 3) m, the leader's logged reference position, or None.
    wind : (T, N, 3) m/s, the logged wind, or None.
    """
    n = 1 + scenario.n_followers
    names = tuple(names) or tuple(["leader"] + [f"follower{i}" for i in range(1, n)])
    try:
        waypoints = np.asarray(scenario.leader_path().waypoints, dtype=float)
    except AttributeError:  # a sine path has none
        waypoints = None
    return Annotation(title=scenario.name, case=scenario.description, names=names,
                      radius=float(scenario.formation.radius),
                      neighbour_distance=float(scenario.d), status=status,
                      leader_ref=None if leader_ref is None else np.asarray(leader_ref, float),
                      waypoints=waypoints,
                      wind=None if wind is None else np.asarray(wind, dtype=float))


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


def _lag(x: np.ndarray, fps: float, tau: float) -> np.ndarray:
    """Causal first-order lag along axis 0: y' = (x - y) / tau, exact for a piecewise
    constant input; starts at ``x[0]``. ``tau = 0`` returns ``x``."""
    x = np.asarray(x, dtype=float)
    if tau <= 0 or len(x) < 2:
        return x.copy()
    a = 1.0 - math.exp(-1.0 / (fps * tau))
    y = np.empty_like(x)
    y[0] = x[0]
    for k in range(1, len(x)):
        y[k] = y[k - 1] + a * (x[k] - y[k - 1])
    return y


def camera_axes(azimuth: float, elevation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward, right and up unit vectors (world frame) of MuJoCo's free camera.

    MuJoCo (``mjv_cameraInModel``): forward = (cos a cos e, sin a cos e, sin e),
    up = (-cos a sin e, -sin a sin e, cos e), right = forward x up; the camera sits at
    ``lookat - distance * forward``.
    """
    a, e = math.radians(azimuth), math.radians(elevation)
    fwd = np.array([math.cos(a) * math.cos(e), math.sin(a) * math.cos(e), math.sin(e)])
    up = np.array([-math.cos(a) * math.sin(e), -math.sin(a) * math.sin(e), math.cos(e)])
    return fwd, np.cross(fwd, up), up


def fit_distance(points: np.ndarray, lookat: np.ndarray, *, azimuth: float, elevation: float,
                 fovy: float, aspect: float, fill: float = FIT_FILL) -> float:
    """Smallest camera distance at which every point projects inside the picture.

    Parameters
    ----------
    points : (P, 3) m, world frame.
    lookat : (3,) m, where the camera looks.
    azimuth, elevation : deg, MuJoCo free-camera angles.
    fovy : deg, vertical field of view; the horizontal one follows from ``aspect``.
    aspect : width / height of the picture.
    fill : each point lands within this fraction of the half-width and half-height.

    Returns
    -------
    float, m: for a point at (x, y) right/up of the view axis and z ahead of ``lookat``,
    the distance d needs |x| <= fill tan(hfov/2) (d + z) and the same for y.
    """
    fwd, right, up = camera_axes(azimuth, elevation)
    rel = np.asarray(points, dtype=float).reshape(-1, 3) - np.asarray(lookat, dtype=float)
    z, x, y = rel @ fwd, rel @ right, rel @ up
    tan_v = fill * math.tan(math.radians(fovy) / 2)
    tan_h = tan_v * aspect
    need = np.maximum(np.abs(x) / tan_h, np.abs(y) / tan_v) - z
    return float(max(need.max(initial=0.0), MIN_CAMERA_DISTANCE))


def camera_path(pos_frames: np.ndarray, pos_all: np.ndarray, *, fps: float, camera: str,
                fovy: float, aspect: float = 16 / 9, lag: float = 0.0) -> CameraPath:
    """Free camera for every frame (the main view of ``composite`` is ``chase``).

    Parameters
    ----------
    pos_frames : (F, N, 3) m, world frame, drone positions at the frames.
    pos_all : (T, N, 3) m, every logged position (the fixed cameras frame them all).
    fps : frames per second.
    camera : one of :data:`CAMERAS`.
    fovy : vertical field of view, deg (``model.vis.global_.fovy``).
    aspect : width / height of the picture.
    lag : s, time constant of the chase camera's lag behind the formation's centroid.

    Returns
    -------
    CameraPath
    """
    if camera not in CAMERAS:
        raise RenderError(f"camera must be one of {', '.join(map(repr, CAMERAS))}, "
                          f"got {camera!r}")
    half_fov = math.radians(fovy) / 2
    n_frames = len(pos_frames)
    if camera in ("overview", "top"):
        pts = pos_all.reshape(-1, 3)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre = 0.5 * (lo + hi)
        box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
        if camera == "overview":
            az, el = CAMERA_AZIMUTH, OVERVIEW_ELEVATION
        else:
            az, el = TOP_AZIMUTH, TOP_ELEVATION
        dist = fit_distance(box, centre, azimuth=az, elevation=el, fovy=fovy, aspect=aspect)
        return CameraPath(lookat=np.tile(centre, (n_frames, 1)),
                          distance=np.full(n_frames, dist), azimuth=az, elevation=el)
    centroid = pos_frames.mean(axis=1)
    spread = np.linalg.norm(pos_frames - centroid[:, None, :], axis=-1).max(axis=1)
    if camera == "tracking":
        lookat, elevation, behind = _smooth(centroid, fps, CAMERA_SMOOTHING), \
            TRACKING_ELEVATION, 0.0
    else:  # chase, composite: the group runs ahead of a lagging camera, so motion reads
        lookat = _smooth(_lag(centroid, fps, lag), fps, CAMERA_SMOOTHING / 2)
        elevation = CHASE_ELEVATION
        behind = np.linalg.norm(centroid - lookat, axis=-1)
    need = FRAME_MARGIN * (spread + behind) / math.tan(half_fov) + MIN_CAMERA_DISTANCE
    # Hold the largest need over the smoothing window first, so smoothing does not dip
    # below what a frame needs when the group spreads quickly.
    need = _running_max(need, int(round(2 * CAMERA_SMOOTHING * fps)))
    return CameraPath(lookat=lookat, distance=_smooth(need, fps, CAMERA_SMOOTHING),
                      azimuth=CAMERA_AZIMUTH, elevation=elevation)


def inset_camera_path(pos_frames: np.ndarray, *, fps: float, fovy: float,
                      radius: float) -> CameraPath:
    """Top-down camera of the inset map: centred on the leader, +x right, +y up.

    The map's half-height is ``INSET_RADII * R``, or ``INSET_MARGIN`` times the farthest
    follower's horizontal distance from the leader when that is larger (smoothed).
    """
    leader = pos_frames[:, 0]
    reach = np.linalg.norm((pos_frames[:, 1:, :2] - leader[:, None, :2]), axis=-1)
    reach = reach.max(axis=1) if pos_frames.shape[1] > 1 else np.zeros(len(leader))
    r = radius if math.isfinite(radius) and radius > 0 else 1.0
    half = np.maximum(INSET_RADII * r, INSET_MARGIN * reach)
    half = _smooth(_running_max(half, int(round(2 * CAMERA_SMOOTHING * fps))), fps,
                   CAMERA_SMOOTHING)
    # Perspective from above: the plane of the leader is `half` from the centre to the top.
    dist = half / math.tan(math.radians(fovy) / 2)
    return CameraPath(lookat=leader.copy(), distance=dist, azimuth=TOP_AZIMUTH,
                      elevation=TOP_ELEVATION)


def formation_errors(pos: np.ndarray, radius: float,
                     neighbour_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Live formation errors at each instant, m.

    Parameters
    ----------
    pos : (F, N, 3) m, drone positions, leader first.
    radius : R, m.
    neighbour_distance : d, m.

    Returns
    -------
    radius_error : (F,) max over followers of | |p_i - p_0| - R |.
    neighbour_error : (F,) max over followers of |(distance to the nearest other follower)
        - d|; nan with fewer than two followers.
    """
    pos = np.asarray(pos, dtype=float)
    f = pos[:, 1:]
    n_f = f.shape[1]
    if n_f == 0:
        nan = np.full(len(pos), np.nan)
        return nan, nan.copy()
    r0 = np.linalg.norm(f - pos[:, :1], axis=-1)
    radius_error = np.abs(r0 - radius).max(axis=1)
    if n_f < 2:
        return radius_error, np.full(len(pos), np.nan)
    dist = np.linalg.norm(f[:, :, None] - f[:, None], axis=-1)
    dist[:, np.arange(n_f), np.arange(n_f)] = np.inf
    neighbour_error = np.abs(dist.min(axis=2) - neighbour_distance).max(axis=1)
    return radius_error, neighbour_error


def target_polygon(pos: np.ndarray, radius: float) -> np.ndarray:
    """Vertices of the regular polygon of radius R around the leader that best fits the
    followers' bearings (the shape the potential fields aim for; its rotation is free).

    Parameters
    ----------
    pos : (N, 3) m, drone positions at one instant, leader first.
    radius : R, m.

    Returns
    -------
    (N - 1, 3) m, in the leader's horizontal plane, in the followers' bearing order; the
    phase is the circular mean of each follower's bearing minus its vertex's angle.
    """
    pos = np.asarray(pos, dtype=float)
    rel = pos[1:, :2] - pos[0, :2]
    n = len(rel)
    if n == 0:
        return np.zeros((0, 3))
    bearing = np.arctan2(rel[:, 1], rel[:, 0])
    order = np.argsort(bearing, kind="stable")
    step = 2 * np.pi * np.arange(n) / n
    phase = float(np.angle(np.exp(1j * (bearing[order] - step)).sum()))
    angles = phase + step
    out = np.empty((n, 3))
    out[:, 0] = pos[0, 0] + radius * np.cos(angles)
    out[:, 1] = pos[0, 1] + radius * np.sin(angles)
    out[:, 2] = pos[0, 2]
    return out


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


def _add_shape(scn: mujoco.MjvScene, kind: int, size: np.ndarray, pos: np.ndarray,
               rgba: np.ndarray) -> bool:
    """Append one axis-aligned geom of a MuJoCo type; False if the scene is full."""
    if scn.ngeom >= scn.maxgeom:
        return False
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(g, kind, size, pos, _EYE3, rgba)
    g.castshadow = 0
    scn.ngeom += 1
    return True


def _add_polyline(scn: mujoco.MjvScene, pts: np.ndarray, rgba: np.ndarray, width: float,
                  closed: bool = False) -> None:
    for k in range(len(pts) - 1):
        _add_line(scn, pts[k], pts[k + 1], rgba, width)
    if closed and len(pts) > 2:
        _add_line(scn, pts[-1], pts[0], rgba, width)


def _circle(centre: np.ndarray, radius: float, n: int = CIRCLE_SEGMENTS) -> np.ndarray:
    a = 2 * np.pi * np.arange(n) / n
    return centre + radius * np.stack([np.cos(a), np.sin(a), np.zeros(n)], axis=1)


class _Decoration:
    """Trails, links, drop-lines, the path ahead and the target circle, added to a scene
    after ``mjv_updateScene`` and before ``mjr_render``.

    Full-flight opaque trails (``trail_seconds = 0``, no fade) do not change from frame
    to frame, and ``mjv_updateScene`` rewrites only the model's own geoms at the front of
    the geom buffer: so their finished segments stay in the buffer after those, and each
    frame only appends the segments finished since the last frame, then everything live,
    which the next frame overwrites. Windowed or fading trails are written every frame.

    Parameters
    ----------
    pos_frames : (F, N, 3) m, world frame, drone positions at the frames.
    t_frames : (F,) s, the frames' times.
    stride : int, frames between trail points (points at frames 0, stride, 2 stride, ...).
    colours : (N, 4) float32 RGBA of the drones.
    options : VideoOptions.
    annotation : Annotation (R, the leader's reference and waypoints).
    ref_times : (T,) s, times of ``annotation.leader_ref``.
    """

    def __init__(self, pos_frames: np.ndarray, t_frames: np.ndarray, stride: int,
                 colours: np.ndarray, options: VideoOptions, annotation: Annotation,
                 ref_times: np.ndarray):
        self.pos = pos_frames
        self.stride = stride
        self.colours = colours
        self.link_colours = colours.copy()
        self.link_colours[:, 3] = LINK_ALPHA
        self.drop_colours = colours.copy()
        self.drop_colours[:, 3] = DROP_ALPHA
        self.marker_colours = colours.copy()
        self.marker_colours[:, 3] = MARKER_ALPHA
        self.options = options
        self.window = (int(round(options.trail_seconds * options.fps))
                       if options.trail_seconds > 0 else 0)
        self.static_trails = self.window == 0 and not options.trail_fade
        scale = options.height / 720.0
        self.trail_width = max(1.0, TRAIL_WIDTH_720 * scale)
        self.link_width = max(1.0, LINK_WIDTH_720 * scale)
        self.guide_width = max(1.0, GUIDE_WIDTH_720 * scale)
        self.radius = annotation.radius
        self.waypoints = annotation.waypoints
        self.ahead = None
        if options.path_ahead > 0 and annotation.leader_ref is not None:
            # The reference every PATH_AHEAD_STEP s, and for each frame the first and last
            # of those points within [t, t + path_ahead].
            t_ref = np.arange(ref_times[0], ref_times[-1] + 1e-9, PATH_AHEAD_STEP)
            self.ahead = annotation.leader_ref[nearest_samples(ref_times, t_ref)]
            self.ahead_lo = np.searchsorted(t_ref, t_frames)
            self.ahead_hi = np.searchsorted(t_ref, t_frames + options.path_ahead,
                                            side="right")
        self._base = -1  # model geoms in the scene when the finished segments were written
        self._points_done = 0  # trail points whose segment to the next point is written
        self._segments = 0  # finished segments in the buffer after the model's geoms

    def _trails(self, scn: mujoco.MjvScene, frame: int) -> None:
        now = self.pos[frame]
        n = self.pos.shape[1]
        last = frame // self.stride  # index of the newest trail point
        if self.static_trails:
            if scn.ngeom != self._base or not _REUSE_TRAIL_GEOMS:
                self._base, self._points_done, self._segments = scn.ngeom, 0, 0
            scn.ngeom = self._base + self._segments
            for k in range(self._points_done, last):
                a = self.pos[k * self.stride]
                b = self.pos[(k + 1) * self.stride]
                for i in range(n):
                    _add_line(scn, a[i], b[i], self.colours[i], self.trail_width)
            self._points_done = last
            self._segments = scn.ngeom - self._base
        else:
            first = 0 if self.window == 0 else max(0, -(-(frame - self.window) // self.stride))
            span = max(1, frame - first * self.stride)
            rgba = self.colours.copy()
            for k in range(first, last):
                a = self.pos[k * self.stride]
                b = self.pos[(k + 1) * self.stride]
                if self.options.trail_fade:  # opacity rises linearly with the point's time
                    age = (frame - k * self.stride) / span
                    rgba[:, 3] = TRAIL_MIN_ALPHA + (1 - TRAIL_MIN_ALPHA) * (1 - age)
                for i in range(n):
                    _add_line(scn, a[i], b[i], rgba[i], self.trail_width)
        tail = self.pos[last * self.stride]
        for i in range(n):
            _add_line(scn, tail[i], now[i], self.colours[i], self.trail_width)

    def add(self, scn: mujoco.MjvScene, frame: int) -> None:
        now = self.pos[frame]
        n = self.pos.shape[1]
        opts = self.options
        if opts.trails:
            self._trails(scn, frame)
        if opts.links:
            for i in range(1, n):
                _add_line(scn, now[0], now[i], self.link_colours[i], self.link_width)
        if opts.drop_lines:
            size = np.array([MARKER_RADIUS, MARKER_HALF_HEIGHT, 0.0])
            for i in range(n):
                ground = np.array([now[i, 0], now[i, 1], FLOOR_Z + MARKER_HALF_HEIGHT])
                _add_line(scn, now[i], ground, self.drop_colours[i], self.guide_width)
                _add_shape(scn, mujoco.mjtGeom.mjGEOM_CYLINDER, size, ground,
                           self.marker_colours[i])
        if self.ahead is not None:
            lo, hi = self.ahead_lo[frame], self.ahead_hi[frame]
            pts = np.vstack([now[:1], self.ahead[lo:hi]])
            _add_polyline(scn, pts, np.array(PATH_AHEAD_RGBA), self.guide_width)
            if self.waypoints is not None:
                size = np.array([WAYPOINT_RADIUS, 0.0, 0.0])
                for w in self.waypoints:
                    _add_shape(scn, mujoco.mjtGeom.mjGEOM_SPHERE, size, w,
                               np.array(WAYPOINT_RGBA))
        if opts.target_circle and math.isfinite(self.radius) and n > 1:
            _add_polyline(scn, _circle(now[0], self.radius), np.array(TARGET_RGBA),
                          self.guide_width, closed=True)

    def add_inset(self, scn: mujoco.MjvScene, frame: int) -> None:
        """The inset map's guides: target circle and polygon, links, short trails."""
        now = self.pos[frame]
        n = self.pos.shape[1]
        if n > 1 and math.isfinite(self.radius):
            _add_polyline(scn, _circle(now[0], self.radius), np.array(TARGET_RGBA),
                          self.guide_width, closed=True)
            poly = target_polygon(now, self.radius)
            _add_polyline(scn, poly, np.array(TARGET_RGBA), self.guide_width * 1.5,
                          closed=True)
            for p in poly:
                _add_shape(scn, mujoco.mjtGeom.mjGEOM_SPHERE,
                           np.array([0.05 * self.radius, 0, 0]), p, np.array(TARGET_RGBA))
        for i in range(1, n):
            _add_line(scn, now[0], now[i], self.link_colours[i], self.link_width)


#: Keep finished trail segments in the geom buffer between frames (see _Decoration).
_REUSE_TRAIL_GEOMS = True


# --- HUD ------------------------------------------------------------------------------
@dataclass(frozen=True)
class HudFrames:
    """The HUD's numbers at every frame.

    Attributes
    ----------
    t : (F,) s, simulated time.
    leader_speed : (F,) m/s, |v| of the leader (central differences of the logged positions).
    altitude : (F,) m, the leader's z above the floor.
    radius_error, neighbour_error : (F,) m, :func:`formation_errors` (nan where undefined).
    wind_speed : (F,) m/s, the largest wind speed over the drones, or None (no wind logged).
    """

    t: np.ndarray
    leader_speed: np.ndarray
    altitude: np.ndarray
    radius_error: np.ndarray
    neighbour_error: np.ndarray
    wind_speed: np.ndarray | None


def hud_frames(times: np.ndarray, qpos: np.ndarray, samples: np.ndarray, t_frames: np.ndarray,
               annotation: Annotation) -> HudFrames:
    """The HUD's numbers at the frames (``samples``: log row shown at each frame)."""
    pos = qpos[:, :, :3]
    if len(times) > 1:
        vel = np.gradient(pos[:, 0], times, axis=0)
    else:
        vel = np.zeros((1, 3))
    radius_error, neighbour_error = formation_errors(pos[samples], annotation.radius,
                                                     annotation.neighbour_distance)
    wind = None
    if annotation.wind is not None:
        wind = np.linalg.norm(annotation.wind[samples], axis=-1).max(axis=-1)
    return HudFrames(t=np.asarray(t_frames, float),
                     leader_speed=np.linalg.norm(vel[samples], axis=-1),
                     altitude=pos[samples, 0, 2] - FLOOR_Z, radius_error=radius_error,
                     neighbour_error=neighbour_error, wind_speed=wind)


def _cm(v: float) -> str:
    return "n/a" if not math.isfinite(v) else f"{100 * v:.1f} cm"


def hud_text(hud: HudFrames, frame: int, annotation: Annotation) -> tuple[str, str]:
    """The HUD's two columns (labels, values) at one frame, lines joined by newlines."""
    rows = [("scenario", annotation.title or "-"),
            ("time", f"{hud.t[frame]:6.2f} s"),
            ("leader speed", f"{hud.leader_speed[frame]:.2f} m/s"),
            ("leader altitude", f"{hud.altitude[frame]:.2f} m")]
    if math.isfinite(annotation.radius):
        rows.append((f"radius error (R {annotation.radius:g} m)",
                     _cm(hud.radius_error[frame])))
    if math.isfinite(annotation.neighbour_distance) and math.isfinite(
            hud.neighbour_error[frame]):
        rows.append((f"neighbour error (d {annotation.neighbour_distance:.2f} m)",
                     _cm(hud.neighbour_error[frame])))
    if hud.wind_speed is not None:
        rows.append(("wind", f"{hud.wind_speed[frame]:.2f} m/s"))
    if annotation.status:
        rows.append(("run status", annotation.status))
    return "\n".join(r[0] for r in rows), "\n".join(r[1] for r in rows)


def font_scale(height: int) -> int:
    """MuJoCo font scale (%) for a picture ``height`` px high: FONT_SCALE_720 at 720 px,
    rounded to MuJoCo's steps of 50 within 50..300."""
    return int(min(300, max(50, 50 * round(FONT_SCALE_720 * height / 720 / 50))))


# --- drawing ------------------------------------------------------------------------------
class _Canvas:
    """An off-screen OpenGL context and MuJoCo render context of one picture size: main
    view, inset map and overlays drawn into one framebuffer, read back as RGB."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int):
        self.gl = None
        self.con = None
        try:
            self.gl = mujoco.GLContext(width, height)
            self.gl.make_current()
            self.con = mujoco.MjrContext(model, font_scale(height))
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.con)
        except Exception as err:  # any failure here is the GL stack; sizes are checked before
            self.close()
            raise _gl_error(err) from err
        self.rect = mujoco.MjrRect(0, 0, width, height)
        self.buffer = np.empty((height, width, 3), dtype=np.uint8)

    def read(self) -> np.ndarray:
        mujoco.mjr_readPixels(self.buffer, None, self.rect, self.con)
        return np.flipud(self.buffer).copy()

    def close(self) -> None:
        if self.con is not None:
            self.con.free()
            self.con = None
        if self.gl is not None:
            self.gl.free()
            self.gl = None


def check_gl() -> None:
    """Raise :class:`RenderError` if an off-screen OpenGL context cannot be made.

    Cheap (a 16x16 framebuffer of an empty model); call it before a long run that ends in
    a video so a missing EGL fails in seconds, not after the simulation.
    """
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><visual><global offwidth="16" offheight="16"/>'
        '<quality offsamples="0" shadowsize="0"/></visual></mujoco>')
    data = mujoco.MjData(model)
    canvas = _Canvas(model, 16, 16)
    try:
        scn = mujoco.MjvScene(model, maxgeom=10)
        mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), None, mujoco.MjvCamera(),
                               mujoco.mjtCatBit.mjCAT_ALL, scn)
        mujoco.mjr_render(canvas.rect, scn, canvas.con)
        canvas.read()
    except Exception as err:
        raise _gl_error(err) from err
    finally:
        canvas.close()


def _draw_hud(canvas: _Canvas, options: VideoOptions, annotation: Annotation, hud: HudFrames,
              frame: int, colours: np.ndarray) -> None:
    con, rect = canvas.con, canvas.rect
    font = mujoco.mjtFont.mjFONT_NORMAL
    if options.hud:
        labels, values = hud_text(hud, frame, annotation)
        mujoco.mjr_overlay(font, mujoco.mjtGridPos.mjGRID_TOPLEFT, rect, labels, values, con)
        if annotation.case:
            mujoco.mjr_overlay(font, mujoco.mjtGridPos.mjGRID_BOTTOMRIGHT, rect,
                               annotation.case, "", con)
    if options.legend and annotation.names:
        scale = options.height / 720.0
        h = max(12, int(round(30 * scale)))
        gap = max(2, int(round(8 * scale)))
        width = max(40, int(round((16 + 11 * max(len(n) for n in annotation.names)) * scale)))
        x = gap
        for name, c in zip(annotation.names, colours):
            if x + width > options.width:
                break
            mujoco.mjr_label(mujoco.MjrRect(x, gap, width, h), font, name, float(c[0]),
                             float(c[1]), float(c[2]), 1.0, 1.0, 1.0, 1.0, con)
            x += width + gap


def _inset_rect(options: VideoOptions) -> mujoco.MjrRect:
    side = int(round(options.inset_size * options.height))
    side = max(16, min(side, options.width // 2, options.height))
    gap = max(2, int(round(10 * options.height / 720)))
    return mujoco.MjrRect(options.width - side - gap, options.height - side - gap, side, side)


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


def _check_annotation(annotation: Annotation, times: np.ndarray, n_drones: int) -> None:
    if annotation.leader_ref is not None and annotation.leader_ref.shape != (len(times), 3):
        raise RenderError(f"annotation leader_ref must be (T, 3) = ({len(times)}, 3) m, got "
                          f"{annotation.leader_ref.shape}")
    if annotation.wind is not None and annotation.wind.shape != (len(times), n_drones, 3):
        raise RenderError(f"annotation wind must be (T, N, 3) = ({len(times)}, {n_drones}, 3) "
                          f"m/s, got {annotation.wind.shape}")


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
                options: VideoOptions = VideoOptions(),
                annotation: Annotation | None = None) -> Iterator[np.ndarray]:
    """Render the frames of a logged run, one at a time, without encoding.

    Parameters
    ----------
    scene : Scene the run was simulated in (its model is copied, never modified).
    times : (T,) s, increasing, the log's sample times.
    qpos : (T, N, 7) each drone's free-joint qpos at those times: position (m, world) and
        quaternion (w, x, y, z).
    options : VideoOptions.
    annotation : Annotation for the HUD, legend and guides; None draws the legend with the
        scene's drone names and no formation guides.

    Returns
    -------
    Iterator of (height, width, 3) uint8 RGB images, one per frame at
    ``frame_times(times[-1], fps)``. Inputs are checked at once; OpenGL starts at the first
    frame and is released when the iterator is exhausted or closed.
    """
    times = np.asarray(times, dtype=float)
    qpos = np.asarray(qpos, dtype=float)
    _check_inputs(scene, times, qpos, options)
    if annotation is None:
        annotation = Annotation(names=tuple(scene.names))
    _check_annotation(annotation, times, scene.n_drones)
    return _frames(scene, times, qpos, options, annotation)


def _frames(scene: Scene, times: np.ndarray, qpos: np.ndarray, options: VideoOptions,
            annotation: Annotation) -> Iterator[np.ndarray]:
    t_frames = frame_times(float(times[-1]), float(options.fps))
    samples = nearest_samples(times, t_frames)
    pos_frames = qpos[samples, :, :3]
    n_frames, n_drones = pos_frames.shape[:2]
    fps = float(options.fps)

    # Render-only settings go on a copy: the scene's model stays as the physics built it.
    model = render_model(scene.model, options)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    qidx = (scene.qpos_adr[:, None] + np.arange(7)).ravel()
    fovy = float(model.vis.global_.fovy)

    composite = options.camera == "composite"
    cam_path = camera_path(pos_frames, qpos[..., :3], fps=fps,
                           camera="chase" if composite else options.camera, fovy=fovy,
                           aspect=options.width / options.height, lag=options.chase_lag)
    cams = [(cam_path, None)]
    if composite:
        cams.append((inset_camera_path(pos_frames, fps=fps, fovy=fovy,
                                       radius=annotation.radius), _inset_rect(options)))

    window = (int(round(options.trail_seconds * fps)) if options.trail_seconds > 0
              else n_frames)
    stride = trail_stride(window, n_drones, options.trail_stride)
    colours = hull_colours(scene)
    decoration = _Decoration(pos_frames, t_frames, stride, colours, options, annotation,
                             times)
    hud = hud_frames(times, qpos, samples, t_frames, annotation)

    # The model's own geoms (every geom is drawn once with the default visual options) plus
    # the decoration, with headroom for anything mjv_updateScene adds.
    n_trail = n_drones * (window // stride + 2) if options.trails else 0
    n_guides = (4 * n_drones + CIRCLE_SEGMENTS + 2 * n_drones
                + int(options.path_ahead / PATH_AHEAD_STEP) + 2
                + (0 if annotation.waypoints is None else len(annotation.waypoints)))
    max_geom = model.ngeom + n_trail + n_guides + 100
    opt = mujoco.MjvOption()
    cat = mujoco.mjtCatBit.mjCAT_ALL
    scenes = [mujoco.MjvScene(model, maxgeom=max_geom)]
    if composite:
        scenes.append(mujoco.MjvScene(model, maxgeom=model.ngeom + 2 * CIRCLE_SEGMENTS
                                      + 4 * n_drones + 100))
    for scn in scenes:
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = options.shadows
    cameras = []
    for path, _ in cams:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.azimuth = path.azimuth
        cam.elevation = path.elevation
        cameras.append(cam)

    canvas = _Canvas(model, options.width, options.height)
    try:
        for f in range(n_frames):
            data.qpos[qidx] = qpos[samples[f]].ravel()
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            for k, ((path, rect), cam, scn) in enumerate(zip(cams, cameras, scenes)):
                cam.lookat[:] = path.lookat[f]
                cam.distance = path.distance[f]
                mujoco.mjv_updateScene(model, data, opt, None, cam, cat, scn)
                if rect is None:
                    decoration.add(scn, f)
                    mujoco.mjr_render(canvas.rect, scn, canvas.con)
                else:
                    decoration.add_inset(scn, f)
                    edge = max(1, int(round(2 * options.height / 720)))
                    mujoco.mjr_rectangle(mujoco.MjrRect(rect.left - edge, rect.bottom - edge,
                                                        rect.width + 2 * edge,
                                                        rect.height + 2 * edge),
                                         1.0, 1.0, 1.0, 1.0)
                    mujoco.mjr_render(rect, scn, canvas.con)
                    if options.hud:
                        mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL,
                                           mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, rect,
                                           "top view, target polygon", "", canvas.con)
            _draw_hud(canvas, options, annotation, hud, f, colours)
            yield canvas.read()
    finally:
        canvas.close()


def render_video(scene: Scene, times: np.ndarray, qpos: np.ndarray, path: str | os.PathLike, *,
                 options: VideoOptions = VideoOptions(), annotation: Annotation | None = None,
                 progress: bool = True) -> VideoInfo:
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
    annotation : Annotation (HUD, legend, guides); see :func:`iter_frames`.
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
    frames = iter_frames(scene, times, qpos, options=options, annotation=annotation)
    n_frames = len(frame_times(float(times[-1]), float(options.fps)))

    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.stem + ".partial.mp4")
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
    output_params = ["-preset", options.preset, "-crf", str(options.crf)]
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


# --- saved runs ---------------------------------------------------------------------------
@dataclass(frozen=True)
class SavedRun:
    """A run read back from its output folder, everything a re-render needs.

    Attributes
    ----------
    scenario : the resolved scenario (``scenario.toml``).
    scene : Scene rebuilt from it (visual only: no physics is stepped).
    times : (T,) s.
    qpos : (T, N, 7) free-joint qpos of every drone.
    annotation : Annotation of the run (status, names, the leader's reference, wind).
    """

    scenario: object
    scene: Scene
    times: np.ndarray
    qpos: np.ndarray
    annotation: Annotation


def load_saved_run(run_dir: str | os.PathLike) -> SavedRun:
    """Read a saved run back (:meth:`SimResult.load`: ``trajectory.npz`` and
    ``scenario.toml``, or the log a killed run streamed into ``log/``): the one place a
    saved log is turned into what the renderer needs.

    Raises
    ------
    RenderError
        The folder holds no readable run.
    """
    from quadformation.disturbances import plant_params
    from quadformation.errors import QuadformationError
    from quadformation.layout import POS
    from quadformation.results import SimResult
    from quadformation.scene import build_scene

    run_dir = Path(run_dir)
    try:
        res = SimResult.load(run_dir)
    except QuadformationError as err:
        raise RenderError(f"{err}; give the output folder of a run (`quadformation run ...` "
                          "writes trajectory.npz and scenario.toml into it)") from None
    except Exception as err:  # noqa: BLE001 - a truncated or foreign file
        raise RenderError(f"{run_dir}: not a readable run ({type(err).__name__}: {err})"
                          ) from None
    sc = res.scenario
    annotation = annotation_for(sc, status=res.status, names=res.drone_names,
                                leader_ref=np.asarray(res.ref[:, 0, POS], float), wind=res.wind)
    v = sc.video
    scene = build_scene(plant_params(sc.quadrotor, sc.plant), sc.initial_positions,
                        initial_yaw=np.full(1 + sc.n_followers, np.deg2rad(sc.leader.yaw_deg)),
                        render_size=(v.width, v.height), actuation="wrench")
    return SavedRun(scenario=sc, scene=scene, times=np.asarray(res.t, float),
                    qpos=np.asarray(res.qpos, float), annotation=annotation)


def render_saved_run(run_dir: str | os.PathLike, *, camera: str | None = None,
                     out: str | os.PathLike | None = None,
                     progress: bool = True) -> VideoInfo:
    """Re-render a saved run without flying it (``quadformation render RUN_DIR``).

    Parameters
    ----------
    run_dir : output folder of a run.
    camera : one of :data:`CAMERAS`; default the scenario's ``[video] camera``.
    out : the MP4 to write; default ``<run_dir>/<name>.mp4``, or
        ``<run_dir>/<name>-<camera>.mp4`` when ``camera`` is given.
    progress : show a progress bar.
    """
    run = load_saved_run(run_dir)
    options = run.scenario.video
    if camera is not None:
        if camera not in CAMERAS:
            raise RenderError(f"--camera {camera!r}: accepted values are "
                              f"{', '.join(map(repr, CAMERAS))}")
        options = dataclasses.replace(options, camera=camera)
    name = run.scenario.name
    if out is None:
        out = Path(run_dir) / (f"{name}.mp4" if camera is None else f"{name}-{camera}.mp4")
    return render_video(run.scene, run.times, run.qpos, out, options=options,
                        annotation=run.annotation, progress=progress)
