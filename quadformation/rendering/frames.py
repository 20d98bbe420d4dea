"""A logged run's frames, one RGB image at a time: cameras, decoration, inset map and HUD
put together (:func:`iter_frames`)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import mujoco
import numpy as np

from quadformation.errors import RenderError
from quadformation.rendering.annotation import Annotation, stopped_at
from quadformation.rendering.cameras import (BOTTOM_BAND, _axes, camera_path,
                                             inset_camera_path, project)
from quadformation.rendering.canvas import _Canvas, render_model
from quadformation.rendering.colours import drone_rgb, hull_colours
from quadformation.rendering.decoration import (CIRCLE_SEGMENTS, PATH_AHEAD_STEP, _Decoration,
                                                trail_stride)
from quadformation.rendering.hud import HudFrames, _draw_hud, _inset_rect, hud_frames
from quadformation.rendering.markers import (drone_markers, failure_mark, scale_bar,
                                              scale_bar_left, text_width, waypoint_labels)
from quadformation.config.video import VideoOptions
from quadformation.rendering.timebase import frame_times, nearest_samples
from quadformation.scene import Scene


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
    slots = annotation.target_slots
    if slots is not None and slots.shape != (len(times), n_drones - 1, 3):
        raise RenderError(f"annotation target_slots must be (T, N - 1, 3) = ({len(times)}, "
                          f"{n_drones - 1}, 3) m, got {slots.shape}")
    graph = annotation.graph
    if graph is not None and (graph.strength.shape != (len(times), len(graph.pairs))
                              or (graph.pairs.size and graph.pairs.max() >= n_drones)):
        raise RenderError(f"annotation graph must hold (T, E) = ({len(times)}, E) strengths "
                          f"of pairs of drones 0..{n_drones - 1}, got {graph.strength.shape} "
                          f"of pairs up to {graph.pairs.max(initial=0)}")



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
    :func:`video_frame_times` (``frame_times(times[-1], fps)``, and a run that stopped early
    holds its last frame for STOP_HOLD_SECONDS). Inputs are checked at once; OpenGL starts at the first
    frame and is released when the iterator is exhausted or closed.
    """
    times, qpos, annotation = _checked(scene, times, qpos, options, annotation)
    return _frames(scene, times, qpos, options, annotation)


def _checked(scene: Scene, times, qpos, options: VideoOptions, annotation: Annotation | None):
    """The inputs of a video as arrays, checked (:func:`iter_frames`), and the annotation
    (the scene's names and no guides when None)."""
    times = np.asarray(times, dtype=float)
    qpos = np.asarray(qpos, dtype=float)
    _check_inputs(scene, times, qpos, options)
    if annotation is None:
        annotation = Annotation(names=tuple(scene.names))
    _check_annotation(annotation, times, scene.n_drones)
    return times, qpos, annotation


#: A run that stopped early (diverged, interrupted) holds its last frame this long, s, so
#: the failing drone's mark and the HUD's reason can be read.
STOP_HOLD_SECONDS = 2.0


def video_frame_times(times: np.ndarray, fps: float, annotation: Annotation) -> np.ndarray:
    """Times of a video's frames, s: :func:`frame_times` to the log's end, then, for a run
    that stopped early, STOP_HOLD_SECONDS of frames held at the last logged time."""
    t_frames = frame_times(float(times[-1]), float(fps))
    if math.isfinite(stopped_at(annotation, float(times[-1]))):
        hold = int(round(STOP_HOLD_SECONDS * fps))
        t_frames = np.concatenate([t_frames, np.full(hold, float(times[-1]))])
    return t_frames


#: The inset's caption, and the shorter one where it would run into the scale bar.
INSET_CAPTIONS = ("top view, target polygon", "top view")


def _inset_caption(con, rect: mujoco.MjrRect, clear_of: int) -> str:
    """The longest of :data:`INSET_CAPTIONS` that, at the bottom left of ``rect``, ends
    (with a space's width for MuJoCo's overlay margin) left of px column ``clear_of``; the
    shortest when none does. At the videos' 720 px the long one fits (11 px to spare); at
    480 px it ran 6 px into the scale bar's label."""
    pad = text_width(con, " ")
    for caption in INSET_CAPTIONS:
        if rect.left + text_width(con, caption) + pad <= clear_of:
            return caption
    return INSET_CAPTIONS[-1]


def _px_per_m(path, f: int, at: np.ndarray, fovy: float, rect: mujoco.MjrRect) -> float:
    """px per metre across the view at world point ``at`` (frame ``f`` of a camera path)."""
    _, right, _ = _axes(float(path.azimuth), float(path.elevation))
    two = project(np.stack([at, at + right]), lookat=path.lookat[f], distance=path.distance[f],
                  azimuth=path.azimuth, elevation=path.elevation, fovy=fovy,
                  width=rect.width, height=rect.height)
    return float(np.linalg.norm(two[1] - two[0]))


@dataclass(frozen=True)
class _Plan:
    """What every frame of a log's video shows, computed from the whole log before any is
    drawn (the cameras smooth over neighbouring frames, the trails reach back): frame times,
    the log row of each frame, the camera paths, the decoration and the HUD's numbers.

    Attributes
    ----------
    qpos : (T, N, 7) the log.  samples : (F,) the log row of each frame.
    t_frames : (F,) s.  pos_frames : (F, N, 3) m, the drones at the frames.
    stop : s, when the run stopped (inf: it did not).  failed : the failing drone or -1.
    cams : (CameraPath, inset rect or None) of each view, the main one first.
    wind : (F, 3) m/s, the mean wind over the drones at each frame, or None.
    decoration, hud, colours : the frames' geoms, HUD numbers and drone colours.
    annotation : the run's Annotation (HUD, legend).
    max_geom : geoms of each view's MjvScene (the model's own, the decoration, headroom).
    """

    qpos: np.ndarray
    samples: np.ndarray
    t_frames: np.ndarray
    pos_frames: np.ndarray
    stop: float
    failed: int
    cams: list
    wind: np.ndarray | None
    decoration: _Decoration
    hud: HudFrames
    colours: np.ndarray
    annotation: Annotation
    max_geom: tuple[int, ...]

    @property
    def n_frames(self) -> int:
        return len(self.t_frames)


def _leg_in_flight(annotation: Annotation, hud: HudFrames) -> np.ndarray | None:
    """(F, 2, 3) m: the waypoint the leader reached last and the one it flies to next at
    each frame (the same one at either end of the path), which the moving cameras keep in
    view so that a frame shows where the formation comes from and goes; None without
    waypoints."""
    if hud.waypoints_reached is None:
        return None
    wp = np.asarray(annotation.waypoints, float)
    last = np.clip(hud.waypoints_reached - 1, 0, len(wp) - 1)
    return np.stack([wp[last], wp[np.minimum(last + 1, len(wp) - 1)]], axis=1)


def _plan(scene: Scene, times: np.ndarray, qpos: np.ndarray, options: VideoOptions,
          annotation: Annotation) -> _Plan:
    """The :class:`_Plan` of the video of a log (inputs checked by the caller)."""
    fps = float(options.fps)
    t_frames = video_frame_times(times, fps, annotation)
    samples = nearest_samples(times, t_frames)
    pos_frames = qpos[samples, :, :3]
    n_frames, n_drones = pos_frames.shape[:2]
    stop = stopped_at(annotation, float(times[-1]))
    failed = annotation.failed_drone if 0 <= annotation.failed_drone < n_drones else -1
    # the render copy's field of view and geoms are the scene's (render_model keeps them)
    fovy = float(scene.model.vis.global_.fovy)
    ngeom = int(scene.model.ngeom)

    hud = hud_frames(times, qpos, samples, t_frames, annotation)
    composite = options.camera == "composite"
    cam_path = camera_path(pos_frames, qpos[..., :3], fps=fps,
                           camera="chase" if composite else options.camera, fovy=fovy,
                           aspect=options.width / options.height, lag=options.chase_lag,
                           keep_in_view=_leg_in_flight(annotation, hud))
    cams = [(cam_path, None)]
    if composite:
        inset_path = inset_camera_path(pos_frames, fps=fps, fovy=fovy, radius=annotation.radius)
        cams.append((inset_path, _inset_rect(options)))
    wind = None if annotation.wind is None else annotation.wind[samples].mean(axis=1)

    window = (int(round(options.trail_seconds * fps)) if options.trail_seconds > 0
              else n_frames)
    stride = trail_stride(window, n_drones, options.trail_stride)
    colours = hull_colours(scene)
    decoration = _Decoration(pos_frames, t_frames, stride, colours, options, annotation,
                             times, samples)

    # The model's own geoms (every geom is drawn once with the default visual options) plus
    # the decoration, with headroom for anything mjv_updateScene adds.
    n_trail = n_drones * (window // stride + 2) if options.trails else 0
    n_guides = (6 * n_drones + CIRCLE_SEGMENTS + 2 * n_drones
                + int(options.path_ahead / PATH_AHEAD_STEP) + 2
                + (0 if annotation.waypoints is None else len(annotation.waypoints)))
    # a graph's edges, and a declared target's slots and outline, in either view
    n_graph = ((0 if annotation.graph is None else len(annotation.graph.pairs))
               + (0 if annotation.target_slots is None else 2 * n_drones))
    max_geom = (ngeom + n_trail + n_guides + n_graph + 100,)
    if composite:
        max_geom += (ngeom + 2 * CIRCLE_SEGMENTS + 4 * n_drones + n_graph + 100,)
    return _Plan(qpos=qpos, samples=samples, t_frames=t_frames, pos_frames=pos_frames,
                 stop=stop, failed=failed, cams=cams, wind=wind, decoration=decoration,
                 hud=hud, colours=colours, annotation=annotation, max_geom=max_geom)


class _Painter:
    """What drawing a frame needs beyond the plan: the render copy of the scene's model
    (render-only settings go on a copy: the scene's model stays as the physics built it),
    its own ``MjData``, an OpenGL canvas of the options' size and a ``MjvScene`` per view.
    Starts OpenGL; :meth:`close` releases it."""

    def __init__(self, scene: Scene, options: VideoOptions):
        self.options = options
        self.model = model = render_model(scene.model, options)
        self.data = mujoco.MjData(model)
        mujoco.mj_forward(model, self.data)
        self.qidx = (scene.qpos_adr[:, None] + np.arange(7)).ravel()
        self.fovy = float(model.vis.global_.fovy)
        self._scenes: tuple[tuple[int, ...], list] = ((), [])
        self.canvas = _Canvas(model, options.width, options.height)

    def _views(self, max_geom: tuple[int, ...]) -> list:
        """The MjvScenes of a plan's views, made anew only when their sizes change."""
        if self._scenes[0] != max_geom:
            scenes = [mujoco.MjvScene(self.model, maxgeom=m) for m in max_geom]
            for scn in scenes:
                scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.options.shadows
            self._scenes = (max_geom, scenes)
        return self._scenes[1]

    def draw(self, plan: _Plan, f: int) -> np.ndarray:
        """Frame ``f`` of ``plan``, (height, width, 3) uint8 RGB: the one function that
        draws a frame (videos, :class:`FrameRenderer`)."""
        model, data, options, canvas = self.model, self.data, self.options, self.canvas
        canvas.make_current()
        fovy = self.fovy
        opt = mujoco.MjvOption()
        cat = mujoco.mjtCatBit.mjCAT_ALL
        font = mujoco.mjtFont.mjFONT_NORMAL
        rgb = drone_rgb(plan.colours)
        wind = plan.wind
        data.qpos[self.qidx] = plan.qpos[plan.samples[f]].ravel()
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        now = plan.pos_frames[f]
        stopped = plan.t_frames[f] >= plan.stop - 1e-9
        failed = plan.failed
        main_mark = None
        for (path, rect), scn in zip(plan.cams, self._views(plan.max_geom)):
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.azimuth = path.azimuth
            cam.elevation = path.elevation
            cam.lookat[:] = path.lookat[f]
            cam.distance = path.distance[f]
            mujoco.mjv_updateScene(model, data, opt, None, cam, cat, scn)
            view = canvas.rect if rect is None else rect
            if rect is None:
                plan.decoration.add(scn, f)
                mujoco.mjr_render(canvas.rect, scn, canvas.con)
                wps = plan.annotation.waypoints
                if options.hud and wps is not None and len(wps):
                    waypoint_labels(project(wps, lookat=path.lookat[f],
                                            distance=path.distance[f],
                                            azimuth=path.azimuth, elevation=path.elevation,
                                            fovy=fovy, width=view.width,
                                            height=view.height), view, options.height,
                                    font, canvas.con)
            else:
                half = path.distance[f] * math.tan(math.radians(fovy) / 2)
                plan.decoration.add_inset(scn, f, half=half,
                                          wind=None if wind is None else wind[f])
                edge = max(1, int(round(2 * options.height / 720)))
                mujoco.mjr_rectangle(mujoco.MjrRect(rect.left - edge, rect.bottom - edge,
                                                    rect.width + 2 * edge,
                                                    rect.height + 2 * edge),
                                     1.0, 1.0, 1.0, 1.0)
                mujoco.mjr_render(rect, scn, canvas.con)
            # where the drones land in this view, px from its bottom-left corner
            px = project(now, lookat=path.lookat[f], distance=path.distance[f],
                         azimuth=path.azimuth, elevation=path.elevation, fovy=fovy,
                         width=view.width, height=view.height) + [view.left, view.bottom]
            top_down = rect is not None or options.camera == "top"
            if top_down:  # a map: each drone in its exact colour, and a scale
                drone_markers(px, rgb, view, options.height)
                note = "" if rect is not None else "at the leader's height"
                bottom = None if rect is not None else int(
                    round(BOTTOM_BAND * options.height)) + view.bottom
                px_per_m = _px_per_m(path, f, now[0], fovy, view)
                scale_bar(px_per_m, view, options.height, font, canvas.con, bottom=bottom,
                          note=note)
            if stopped and failed >= 0:
                if rect is None:  # drawn over the HUD, below: the mark must be seen
                    main_mark = px[failed]
                else:
                    failure_mark(px[failed], view, options.height, font, canvas.con,
                                 tag=None, scale=0.5)
            if rect is not None and options.hud:
                mujoco.mjr_overlay(font, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, rect,
                                   _inset_caption(canvas.con, rect, scale_bar_left(
                                       px_per_m, view, options.height, canvas.con)),
                                   "", canvas.con)
                if wind is not None and np.hypot(*wind[f, :2]) > 1e-6:
                    mujoco.mjr_overlay(font, mujoco.mjtGridPos.mjGRID_TOPLEFT, rect,
                                       "wind", "", canvas.con)
        _draw_hud(canvas, options, plan.annotation, plan.hud, f, plan.colours)
        if main_mark is not None:
            failure_mark(main_mark, canvas.rect, options.height, font, canvas.con,
                         tag="DIVERGED")
        return canvas.read()

    def close(self) -> None:
        self.canvas.close()


def _frames(scene: Scene, times: np.ndarray, qpos: np.ndarray, options: VideoOptions,
            annotation: Annotation) -> Iterator[np.ndarray]:
    plan = _plan(scene, times, qpos, options, annotation)
    painter = _Painter(scene, options)
    try:
        for f in range(plan.n_frames):
            yield painter.draw(plan, f)
    finally:
        painter.close()


class FrameRenderer:
    """Single frames of logged runs, each exactly the frame :func:`iter_frames` draws for
    that log, with one OpenGL canvas kept open between calls (an environment's
    ``render()``: the log grows between calls, the canvas stays).

    :meth:`frame` plans the whole video of the log it is given (cameras, trails, HUD) and
    draws one frame of it; the canvas is made anew when the scene or the options change.
    """

    def __init__(self):
        self._painter: _Painter | None = None
        self._key = None

    def frame(self, scene: Scene, times: np.ndarray, qpos: np.ndarray, *,
              options: VideoOptions = VideoOptions(), annotation: Annotation | None = None,
              index: int = -1) -> np.ndarray:
        """Frame ``index`` (default the last) of ``iter_frames(scene, times, qpos,
        options=options, annotation=annotation)``, (height, width, 3) uint8 RGB; inputs
        and errors as :func:`iter_frames`."""
        times, qpos, annotation = _checked(scene, times, qpos, options, annotation)
        plan = _plan(scene, times, qpos, options, annotation)
        if not -plan.n_frames <= index < plan.n_frames:
            raise RenderError(f"frame index {index} of a video of {plan.n_frames} frames; "
                              f"accepted: {-plan.n_frames} .. {plan.n_frames - 1}")
        if self._painter is None or self._key[0] is not scene or self._key[1] != options:
            self.close()
            self._painter = _Painter(scene, options)
            self._key = (scene, options)
        return self._painter.draw(plan, index % plan.n_frames)

    def close(self) -> None:
        """Release OpenGL (a later :meth:`frame` starts it again)."""
        if self._painter is not None:
            self._painter.close()
            self._painter, self._key = None, None
