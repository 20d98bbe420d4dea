"""Re-rendering a saved run from its output folder, without flying it."""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadformation.errors import RenderError
from quadformation.rendering.annotation import Annotation, annotation_for
from quadformation.config.video import CAMERAS, VideoOptions
from quadformation.rendering.video import VideoInfo, render_video
from quadformation.scene import Scene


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
    from quadformation.errors import OutputError, QuadformationError, UnregisteredLawError
    from quadformation.results import SimResult

    run_dir = Path(run_dir)
    try:
        res = SimResult.load(run_dir)
    except OutputError as err:
        raise RenderError(f"{err}; give the output folder of a run (`quadformation run ...` "
                          "writes trajectory.npz and scenario.toml into it)") from None
    except UnregisteredLawError as err:
        raise RenderError(f"{err}; to re-render a run of a law registered from Python, "
                          "register it and call qf.render_result(qf.SimResult.load("
                          f"{str(run_dir)!r}), 'video.mp4') there") from None
    except QuadformationError as err:
        raise RenderError(str(err)) from None
    except Exception as err:  # noqa: BLE001 - a truncated or foreign file
        raise RenderError(f"{run_dir}: not a readable run ({type(err).__name__}: {err})"
                          ) from None
    return saved_run_of(res)


def scene_inputs(sc, render_size: tuple[int, int] | None = None) -> tuple:
    """What the visual scene of a run of ``sc`` is built from (:func:`render_scene`): the
    drones as flown (``[quadrotor]`` times ``[plant]``), their start positions and heading,
    the framebuffer size (default the ``[video]`` size). Equal (``==``) inputs build equal
    scenes: a caller may keep a scene for as long as they do."""
    from quadformation.disturbances import plant_params
    from quadformation.obstacles import scenario_obstacles

    size = (sc.video.width, sc.video.height) if render_size is None else tuple(render_size)
    start = np.ascontiguousarray(sc.initial_positions, dtype=float)
    return (plant_params(sc.quadrotor, sc.plant), start.shape, start.tobytes(),
            float(sc.leader.yaw_deg), (int(size[0]), int(size[1])), scenario_obstacles(sc))


def render_scene(sc, render_size: tuple[int, int] | None = None) -> Scene:
    """The visual scene a run of ``sc`` is rendered in (no physics is stepped in it), with
    an off-screen framebuffer of ``render_size`` (width, height) px, default the ``[video]``
    size."""
    from quadformation.scene import build_scene

    params, shape, start, yaw_deg, size, obstacles = scene_inputs(sc, render_size)
    return build_scene(params, np.frombuffer(start).reshape(shape),
                       initial_yaw=np.full(shape[0], np.deg2rad(yaw_deg)), render_size=size,
                       actuation="wrench", obstacles=obstacles)


def saved_run_of(res, *, scene: Scene | None = None) -> SavedRun:
    """What the renderer needs of a :class:`~quadformation.results.SimResult` (flown now or
    read back): its scenario, a visual scene rebuilt from it (:func:`render_scene`; or
    ``scene``, one built before for the same scenario), the log and the annotation."""
    from quadformation.layout import POS

    sc = res.scenario
    annotation = annotation_for(sc, status=res.status, message=res.message,
                                names=res.drone_names, wind=res.wind, state=res.state,
                                leader_ref=np.asarray(res.leader_reference[:, POS], float))
    return SavedRun(scenario=sc, scene=render_scene(sc) if scene is None else scene,
                    times=np.asarray(res.t, float), qpos=np.asarray(res.qpos, float),
                    annotation=annotation)


def render_result(res, path: str | os.PathLike, *, camera: str | None = None,
                  options: VideoOptions | None = None, progress: bool = False) -> VideoInfo:
    """Render a run's video from its :class:`~quadformation.results.SimResult` (the Python
    API's ``qf.render_result(qf.simulate(sc), "x.mp4")``).

    Parameters
    ----------
    res : the run (``qf.simulate``'s result, or ``SimResult.load(run_dir)``).
    path : the MP4 to write.
    camera : one of :data:`CAMERAS`; default the options' camera.
    options : VideoOptions; default the scenario's ``[video]`` section.
    progress : show a progress bar.
    """
    run = saved_run_of(res)
    options = run.scenario.video if options is None else options
    if camera is not None:
        options = dataclasses.replace(options, camera=_camera(camera))
    return render_video(run.scene, run.times, run.qpos, path, options=options,
                        annotation=run.annotation, progress=progress)


def _camera(camera: str) -> str:
    if camera not in CAMERAS:
        raise RenderError(f"--camera {camera!r}: accepted values are "
                          f"{', '.join(map(repr, CAMERAS))}")
    return camera


def render_saved_run(run_dir: str | os.PathLike, *, camera: str | None = None,
                     out: str | os.PathLike | None = None,
                     progress: bool = False) -> VideoInfo:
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
        options = dataclasses.replace(options, camera=_camera(camera))
    name = run.scenario.name
    if out is None:
        out = Path(run_dir) / (f"{name}.mp4" if camera is None else f"{name}-{camera}.mp4")
    else:  # its folder, or why it cannot be made, before anything is rendered
        from quadformation.files import prepare_dir

        prepare_dir(Path(out).parent, flag="--out")
    return render_video(run.scene, run.times, run.qpos, out, options=options,
                        annotation=run.annotation, progress=progress)
