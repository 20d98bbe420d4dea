"""Geoms a frame adds to MuJoCo's scene: trails, links (or a communication graph's edges),
drop-lines with ground markers, the leader's path ahead and waypoints, the target circle
(and a declared target shape's slots), and the inset map's guides."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from quadformation.rendering.annotation import Annotation
from quadformation.rendering.colours import (DROP_ALPHA, EDGE_FADED_FRACTION, EDGE_RGBA,
                                             LINK_ALPHA, MARKER_ALPHA, PATH_AHEAD_RGBA,
                                             PLANE_TICK_RGBA, TARGET_RGBA, TRAIL_MIN_ALPHA,
                                             WAYPOINT_RGBA, WIND_RGBA)
from quadformation.rendering.geometry import FLOOR_Z, target_polygon
from quadformation.config.video import VideoOptions
from quadformation.rendering.timebase import nearest_samples

#: At most this many trail segments (geoms) in a frame, all drones together; the trail is
#: thinned to a coarser stride to stay within it (~5 ms of rendering on llvmpipe at 720p).
TRAIL_SEGMENT_BUDGET = 1000
#: Line widths at 720 px image height, px; scaled with the image height.
TRAIL_WIDTH_720 = 3.0
LINK_WIDTH_720 = 2.0
GUIDE_WIDTH_720 = 2.0
#: The leader's path ahead: one point every PATH_AHEAD_STEP s.
PATH_AHEAD_STEP = 0.1
#: Waypoints of the leader's path: small spheres, radius m.
WAYPOINT_RADIUS = 0.04
#: A declared target shape's slots in the main view: spheres, radius m.
SLOT_RADIUS = 0.06
#: Segments per circle.
CIRCLE_SEGMENTS = 48
#: Ground marker under each drone: a flat disc, radius and half-height m.
MARKER_RADIUS = 0.14
MARKER_HALF_HEIGHT = 0.002
#: Tick at the leader's height on each follower's drop-line: a flat disc, radius m; drawn
#: with a connecting line when the follower is farther than PLANE_TICK_MIN from that plane.
PLANE_TICK_RADIUS = 0.09
PLANE_TICK_MIN = 0.02
#: Wind arrow of the inset map: its length and shaft width as fractions of the map's
#: half-height, and its tail's place (fractions of the half-height left of and above the
#: leader, in the map's top-left quarter).
WIND_ARROW_LENGTH = 0.5
WIND_ARROW_WIDTH = 0.06
WIND_ARROW_TAIL = (-0.68, 0.42)


def trail_stride(n_frames: int, n_drones: int, requested: int) -> int:
    """Frame stride of trail points that keeps every frame within the segment budget.

    One stride for the whole video, so trail points never jump between frames.
    """
    per_drone = max(1, TRAIL_SEGMENT_BUDGET // max(1, n_drones))
    return max(int(requested), math.ceil(n_frames / per_drone))



_EYE3 = np.eye(3).ravel()
_ZERO3 = np.zeros(3)


def _new_geom(scn: mujoco.MjvScene, kind: int, size: np.ndarray, pos: np.ndarray,
              rgba: np.ndarray) -> mujoco.MjvGeom:
    """The scene's next geom (``scn.geoms[scn.ngeom]``; the caller counts it), every field
    set: ``mjv_initGeom`` leaves ``camdist``, ``category``, ``objtype``, ``objid``,
    ``segid`` and ``transparent`` as they were, and a scene's geom buffer is not cleared
    when MuJoCo allocates it, so those held whatever the memory held before. Garbage in
    ``transparent`` or ``camdist`` moves a decoration between the renderer's opaque and
    transparent passes or in their order: the same frame drawn twice in one process could
    differ in a few pixels. They are set to the values a fresh process's zeroed memory gave
    (the frames `quadformation render` drew so far), no shadow cast."""
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(g, kind, size, pos, _EYE3, rgba)
    g.camdist = 0.0
    g.category = 0
    g.objtype = 0
    g.objid = 0
    g.segid = 0
    g.transparent = 0
    g.castshadow = 0
    return g


def _add_line(scn: mujoco.MjvScene, p0: np.ndarray, p1: np.ndarray, rgba: np.ndarray,
              width: float) -> bool:
    """Append one line geom from p0 to p1 (m, world); False if the scene is full."""
    if scn.ngeom >= scn.maxgeom:
        return False
    if not np.any(p0 != p1):  # a zero-length connector has no direction
        return True
    g = _new_geom(scn, mujoco.mjtGeom.mjGEOM_NONE, _ZERO3, _ZERO3, rgba)
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width, p0, p1)
    g.specular = 0.0  # no highlight: the drone's colour reads as it is
    scn.ngeom += 1
    return True


def _add_shape(scn: mujoco.MjvScene, kind: int, size: np.ndarray, pos: np.ndarray,
               rgba: np.ndarray) -> bool:
    """Append one axis-aligned geom of a MuJoCo type; False if the scene is full."""
    if scn.ngeom >= scn.maxgeom:
        return False
    g = _new_geom(scn, kind, size, pos, rgba)
    g.specular = 0.0  # no highlight: the drone's colour reads as it is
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
    samples : (F,) int, the log row of each frame (the graph's edges and the target's
        slots at the frames); may be None when ``annotation`` has neither.
    """

    def __init__(self, pos_frames: np.ndarray, t_frames: np.ndarray, stride: int,
                 colours: np.ndarray, options: VideoOptions, annotation: Annotation,
                 ref_times: np.ndarray, samples: np.ndarray | None = None):
        self.pos = pos_frames
        graph = annotation.graph
        # the communication graph's edges (drone pairs) and their strengths at the frames,
        # drawn instead of the leader-follower links
        self.pairs = None if graph is None else graph.pairs
        self.edge_strength = None if graph is None else graph.strength[samples]
        # a declared target shape's slots at the frames (None: the polygon of radius R)
        self.slots = (None if annotation.target_slots is None
                      else annotation.target_slots[samples])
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
            self._links(scn, frame)
        if opts.drop_lines:
            size = np.array([MARKER_RADIUS, MARKER_HALF_HEIGHT, 0.0])
            for i in range(n):
                ground = np.array([now[i, 0], now[i, 1], FLOOR_Z + MARKER_HALF_HEIGHT])
                _add_line(scn, now[i], ground, self.drop_colours[i], self.guide_width)
                _add_shape(scn, mujoco.mjtGeom.mjGEOM_CYLINDER, size, ground,
                           self.marker_colours[i])
            # the leader's height on each follower's line: a follower off the leader's
            # plane (e.g. sagging under a steady vertical force) reads at a glance
            tick = np.array([PLANE_TICK_RADIUS, MARKER_HALF_HEIGHT, 0.0])
            for i in range(1, n):
                level = np.array([now[i, 0], now[i, 1], now[0, 2]])
                if abs(now[i, 2] - now[0, 2]) > PLANE_TICK_MIN:
                    _add_line(scn, now[i], level, np.array(PLANE_TICK_RGBA), self.guide_width)
                _add_shape(scn, mujoco.mjtGeom.mjGEOM_CYLINDER, tick, level,
                           np.array(PLANE_TICK_RGBA))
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
        if opts.target_circle and self.slots is not None:
            self._slots(scn, frame, SLOT_RADIUS)

    def _slots(self, scn: mujoco.MjvScene, frame: int, radius: float,
               outline: float = 0.0) -> None:
        """The declared target shape at a frame: a sphere of ``radius`` m at each slot and,
        with an ``outline`` width (px), the slots joined in the order of their bearing
        about their centre (a polygon's outline; a line's segment)."""
        slots = self.slots[frame]
        if not np.isfinite(slots).all():
            return
        rgba = np.array(TARGET_RGBA)
        if outline > 0 and len(slots) > 1:
            rel = slots[:, :2] - slots[:, :2].mean(axis=0)
            order = np.argsort(np.arctan2(rel[:, 1], rel[:, 0]), kind="stable")
            _add_polyline(scn, slots[order], rgba, outline, closed=len(slots) > 2)
        for p in slots:
            _add_shape(scn, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0.0, 0.0]), p,
                       rgba)

    def add_inset(self, scn: mujoco.MjvScene, frame: int, *, half: float = math.nan,
                  wind: np.ndarray | None = None) -> None:
        """The inset map's guides: target circle and polygon (or the declared target
        shape), links or graph edges, and an arrow along the horizontal ``wind`` (m/s,
        world frame) when given, sized by the map's half-height ``half`` (m)."""
        now = self.pos[frame]
        n = self.pos.shape[1]
        if wind is not None and math.isfinite(half) and np.hypot(wind[0], wind[1]) > 1e-6:
            heading = np.array([wind[0], wind[1], 0.0]) / np.hypot(wind[0], wind[1])
            tail = now[0] + half * np.array([WIND_ARROW_TAIL[0], WIND_ARROW_TAIL[1], 0.0])
            tail = tail - 0.5 * WIND_ARROW_LENGTH * half * heading  # centred on its place
            head = tail + WIND_ARROW_LENGTH * half * heading
            if scn.ngeom < scn.maxgeom:
                g = _new_geom(scn, mujoco.mjtGeom.mjGEOM_NONE, _ZERO3, _ZERO3,
                              np.array(WIND_RGBA))
                mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW,
                                     WIND_ARROW_WIDTH * half, tail, head)
                scn.ngeom += 1
        if n > 1 and math.isfinite(self.radius):
            _add_polyline(scn, _circle(now[0], self.radius), np.array(TARGET_RGBA),
                          self.guide_width, closed=True)
        if n > 1 and self.slots is not None:  # the declared shape, as the metrics fit it
            self._slots(scn, frame, 0.05 * self.radius if math.isfinite(self.radius)
                        else SLOT_RADIUS, outline=self.guide_width * 1.5)
        elif n > 1 and math.isfinite(self.radius):
            poly = target_polygon(now, self.radius)
            _add_polyline(scn, poly, np.array(TARGET_RGBA), self.guide_width * 1.5,
                          closed=True)
            for p in poly:
                _add_shape(scn, mujoco.mjtGeom.mjGEOM_SPHERE,
                           np.array([0.05 * self.radius, 0, 0]), p, np.array(TARGET_RGBA))
        self._links(scn, frame)

    def _links(self, scn: mujoco.MjvScene, frame: int) -> None:
        """The leader-follower links, or the communication graph's edges: each pair with
        a strength > 0 at the frame, its opacity rising with the strength (a link lost to
        the range or to dropped packets fades out), an edge to the leader in the
        follower's colour and one between followers in :data:`EDGE_RGBA`."""
        now = self.pos[frame]
        if self.pairs is None:
            for i in range(1, now.shape[0]):
                _add_line(scn, now[0], now[i], self.link_colours[i], self.link_width)
            return
        strength = self.edge_strength[frame]
        for e in np.flatnonzero(strength > 0):
            a, b = self.pairs[e]
            rgba = (self.link_colours[b] if a == 0 else np.array(EDGE_RGBA, np.float32)).copy()
            rgba[3] *= EDGE_FADED_FRACTION + (1 - EDGE_FADED_FRACTION) * float(strength[e])
            _add_line(scn, now[a], now[b], rgba, self.link_width)


#: Keep finished trail segments in the geom buffer between frames (see _Decoration).
_REUSE_TRAIL_GEOMS = True
