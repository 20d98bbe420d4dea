"""Free cameras of a video: where each camera looks and from how far, frame by frame, and
where a world point lands in the picture."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from quadformation.errors import RenderError
from quadformation.rendering.geometry import FLOOR_Z
from quadformation.config.video import CAMERAS
from quadformation.rendering.timebase import _lag, _running_max, _smooth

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
#: The chase camera aims this fraction of the formation's height above the floor below its
#: centroid (between the drones and their ground markers).
LOOKAT_DROP = 0.35
#: The bottom band of the picture that the legend and the caption cover, as a fraction of
#: its height: the moving cameras keep the drones and their ground markers above it (the legend is 30 px + 8 px gap at 720 px, a caption wrapped onto two lines ~75 px).
BOTTOM_BAND = 0.11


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


def camera_axes(azimuth: float, elevation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward, right and up unit vectors (world frame) of MuJoCo's free camera.

    MuJoCo (``mjv_cameraInModel``): forward = (cos a cos e, sin a cos e, sin e),
    up = (-cos a sin e, -sin a sin e, cos e), right = forward x up; the camera sits at
    ``lookat - distance * forward``.
    """
    return tuple(v.copy() for v in _axes(float(azimuth), float(elevation)))


@functools.lru_cache(maxsize=64)
def _axes(azimuth: float, elevation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`camera_axes`, read-only and computed once per pair of angles: a video's plan
    fits its camera to every frame at one pair (``np.cross`` alone took 2/3 of a fit)."""
    a, e = math.radians(azimuth), math.radians(elevation)
    fwd = np.array([math.cos(a) * math.cos(e), math.sin(a) * math.cos(e), math.sin(e)])
    up = np.array([-math.cos(a) * math.sin(e), -math.sin(a) * math.sin(e), math.cos(e)])
    axes = fwd, np.cross(fwd, up), up
    for v in axes:
        v.setflags(write=False)
    return axes


def project(points: np.ndarray, *, lookat: np.ndarray, distance: float, azimuth: float,
            elevation: float, fovy: float, width: int, height: int) -> np.ndarray:
    """Where world points land in a picture of MuJoCo's free camera, px.

    Parameters
    ----------
    points : (P, 3) m, world frame.
    lookat, distance, azimuth, elevation : the free camera (m, m, deg, deg).
    fovy : deg, vertical field of view (the horizontal follows from width / height).
    width, height : px, the viewport.

    Returns
    -------
    (P, 2) px from the viewport's bottom-left corner (x right, y up; OpenGL's convention,
    as ``mjr_rectangle`` takes them); nan for points behind the camera.
    """
    fwd, right, up = _axes(float(azimuth), float(elevation))
    rel = np.asarray(points, float).reshape(-1, 3) - (np.asarray(lookat, float)
                                                      - distance * fwd)
    z = rel @ fwd
    tan_half = math.tan(math.radians(fovy) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc_x = (rel @ right) / (z * tan_half * width / height)
        ndc_y = (rel @ up) / (z * tan_half)
    out = np.stack([(ndc_x + 1) / 2 * width, (ndc_y + 1) / 2 * height], axis=1)
    out[z <= 0] = np.nan
    return out


def fit_distance(points: np.ndarray, lookat: np.ndarray, *, azimuth: float, elevation: float,
                 fovy: float, aspect: float, fill: float = FIT_FILL,
                 bottom_fill: float | None = None) -> float:
    """Smallest camera distance at which every point projects inside the picture.

    Parameters
    ----------
    points : (P, 3) m, world frame.
    lookat : (3,) m, where the camera looks.
    azimuth, elevation : deg, MuJoCo free-camera angles.
    fovy : deg, vertical field of view; the horizontal one follows from ``aspect``.
    aspect : width / height of the picture.
    fill : each point lands within this fraction of the half-width and half-height.
    bottom_fill : the same fraction for points below the view axis (default ``fill``):
        smaller keeps a band at the bottom of the picture clear.

    Returns
    -------
    float, m: for a point at (x, y) right/up of the view axis and z ahead of ``lookat``,
    the distance d needs |x| <= fill tan(hfov/2) (d + z) and the same for y.
    """
    return float(fit_distances(np.asarray(points, dtype=float).reshape(1, -1, 3),
                               np.asarray(lookat, dtype=float).reshape(1, 3), azimuth=azimuth,
                               elevation=elevation, fovy=fovy, aspect=aspect, fill=fill,
                               bottom_fill=bottom_fill)[0])


def fit_distances(points: np.ndarray, lookat: np.ndarray, *, azimuth: float, elevation: float,
                  fovy: float, aspect: float, fill: float = FIT_FILL,
                  bottom_fill: float | None = None) -> np.ndarray:
    """:func:`fit_distance` of every frame at once: ``points`` (F, P, 3) m and ``lookat``
    (F, 3) m give (F,) m (a video's plan fits its camera to every frame; one frame at a
    time cost 20 us a frame in NumPy's per-call overhead)."""
    fwd, right, up = _axes(float(azimuth), float(elevation))
    rel = np.asarray(points, dtype=float) - np.asarray(lookat, dtype=float)[:, None, :]
    z, x, y = rel @ fwd, rel @ right, rel @ up
    tan_half = math.tan(math.radians(fovy) / 2)
    tan_h = fill * tan_half * aspect
    tan_v = np.where(y < 0, fill if bottom_fill is None else bottom_fill, fill) * tan_half
    need = np.maximum(np.abs(x) / tan_h, np.abs(y) / tan_v) - z
    return np.maximum(need.max(axis=1, initial=0.0), MIN_CAMERA_DISTANCE)


def camera_path(pos_frames: np.ndarray, pos_all: np.ndarray, *, fps: float, camera: str,
                fovy: float, aspect: float = 16 / 9, lag: float = 0.0,
                keep_in_view: np.ndarray | None = None) -> CameraPath:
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
    keep_in_view : (F, P, 3) m, more points per frame the moving cameras (tracking, chase)
        fit into the picture, e.g. the ends of the leg the leader flies; None: none.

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
        # Aim below the formation, toward its ground markers: a high flight then fits the
        # drones and their markers from a shorter distance (the drones stay larger).
        aim = centroid.copy()
        aim[:, 2] -= LOOKAT_DROP * np.maximum(aim[:, 2] - FLOOR_Z, 0.0)
        lookat = _smooth(_lag(aim, fps, lag), fps, CAMERA_SMOOTHING / 2)
        elevation = CHASE_ELEVATION
        behind = np.linalg.norm(aim - lookat, axis=-1)
    need = FRAME_MARGIN * (spread + behind) / math.tan(half_fov) + MIN_CAMERA_DISTANCE
    # ... and far enough that every drone and its ground marker land in the picture above
    # the legend's band (a high flight, e.g. the xyz case at 8 m, needs the larger).
    bottom = 1.0 - 2 * BOTTOM_BAND  # the band's top edge, from the centre (NDC)
    ground = pos_frames.copy()
    ground[..., 2] = FLOOR_Z
    pts = np.concatenate([pos_frames, ground] + ([] if keep_in_view is None else
                                                 [np.asarray(keep_in_view, float)]), axis=1)
    need_ground = fit_distances(pts, lookat, azimuth=CAMERA_AZIMUTH, elevation=elevation,
                                fovy=fovy, aspect=aspect, bottom_fill=min(FIT_FILL, bottom))
    need = np.maximum(need, need_ground)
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
