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
  (altitude reads without shadows) and, on each follower's line, a dark tick at the
  leader's height (a follower off the leader's plane reads at a glance), the leader's
  reference path for the next ``path_ahead`` seconds and its waypoints drawn faintly (each
  with its number), and the target circle of radius R around the leader, with a sphere at
  each slot of a target shape the strategy declares (:func:`annotation.target_slots`).
* A ``[graph]`` other than the default complete one: its edges instead of the
  leader-follower links, rebuilt from the log (:mod:`graph_view`), each as opaque as it
  carried fresh packets over the last :data:`graph_view.FADE_SECONDS` (an edge lost to the
  range or to dropped packets fades out), and a HUD row with the edges and lambda2. The
  default graph draws the leader's links as before (fading with their packets when
  ``[links]`` is on).
* A HUD drawn with MuJoCo's own 2-D calls (``mjr_rectangle``, ``mjr_label``) on an opaque
  panel laid out by :func:`hud.hud_layout` (a label and a value column, no text box over
  another): scenario name and case, simulated time, the leader's speed and altitude, its
  progress (waypoint k of n, distance flown), the live
  formation radius and neighbour errors, each follower's height against the leader's
  plane, the wind's speed and heading when the log carries a wind array, and the run's
  status at that frame's time (``flying`` until the run stopped; then which drone
  diverged and why, with a magenta ring and tag on that drone, and the last frame held
  for :data:`frames.STOP_HOLD_SECONDS`); a legend of the drones' colours and names and of
  the waypoints; the case's caption beside it.
* One colour per drone everywhere (:mod:`colours`): the legend, and flat markers in the
  inset map and the ``top`` view, paint each drone exactly in its hull colour; both maps
  have a scale bar, the inset a wind arrow.
* Cameras: ``chase`` follows the formation with a first-order lag (motion reads against the
  floor grid) and keeps the leg being flown (last waypoint reached, next one) in view, ``tracking`` follows it without lag, ``overview`` is fixed and fitted to the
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

Modules, one idea each, bottom up
---------------------------------
``options`` the ``[video]`` options; ``timebase`` frame times and smoothing; ``colours`` the
one colour table; ``geometry`` what a frame measures of the formation; ``graph_view`` the
communication graph rebuilt from a log; ``annotation`` what a video says about its run;
``cameras`` the free cameras and projection; ``canvas`` OpenGL and the framebuffer;
``decoration`` the geoms added to the scene; ``hud`` the 2-D overlay; ``frames`` the frames
put together (one function draws a frame of a log's video, for the MP4 writer and for
single frames: :class:`FrameRenderer`, an environment's ``render()``);
``video`` the MP4 writer; ``saved`` re-rendering a saved run.
"""

from quadformation.rendering.annotation import Annotation, annotation_for
from quadformation.rendering.cameras import (CameraPath, camera_axes, camera_path, fit_distance,
                                             fit_distances, inset_camera_path, project)
from quadformation.rendering.canvas import check_gl, font_scale, render_model
from quadformation.rendering.colours import hull_colours
from quadformation.rendering.decoration import trail_stride
from quadformation.rendering.frames import FrameRenderer, iter_frames
from quadformation.rendering.geometry import formation_errors, target_polygon
from quadformation.rendering.hud import HudFrames, hud_frames, hud_text
from quadformation.config.video import CAMERAS, X264_PRESETS, VideoOptions
from quadformation.rendering.saved import (SavedRun, load_saved_run, render_result,
                                           render_saved_run, render_scene, saved_run_of,
                                           scene_inputs)
from quadformation.rendering.timebase import frame_times, nearest_samples
from quadformation.rendering.video import VideoInfo, render_video

__all__ = ["Annotation", "CAMERAS", "CameraPath", "FrameRenderer", "HudFrames", "SavedRun",
           "VideoInfo", "VideoOptions", "X264_PRESETS", "annotation_for", "camera_axes",
           "camera_path", "check_gl", "fit_distance", "fit_distances", "font_scale",
           "formation_errors", "frame_times", "hud_frames", "hud_text", "hull_colours",
           "inset_camera_path", "iter_frames", "load_saved_run", "nearest_samples", "project",
           "render_model", "render_result", "render_saved_run", "render_scene", "render_video",
           "saved_run_of", "scene_inputs", "target_polygon", "trail_stride"]
