"""The MP4 writer: frames encoded to H.264 through ffmpeg, never a truncated file."""

from __future__ import annotations

import contextlib
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadformation.errors import OutputError, RenderError
from quadformation.rendering.annotation import Annotation
from quadformation.rendering.frames import iter_frames, video_frame_times
from quadformation.config.video import VideoOptions
from quadformation.scene import Scene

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



def _macro_block(width: int, height: int) -> int:
    for mb in _MACRO_BLOCKS:
        if width % mb == 0 and height % mb == 0:
            return mb
    return 1



def render_video(scene: Scene, times: np.ndarray, qpos: np.ndarray, path: str | os.PathLike, *,
                 options: VideoOptions = VideoOptions(), annotation: Annotation | None = None,
                 progress: bool = False) -> VideoInfo:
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
    OutputError
        ``path``'s folder cannot be made or takes no file (read-only, ``/proc``).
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
    n_frames = len(video_frame_times(times, float(options.fps),
                                     annotation if annotation is not None else Annotation()))

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot make the folder of the video {path}: "
                          f"{exc.strerror or exc}") from None
    partial = path.with_name(path.stem + ".partial.mp4")
    writer = None
    written = 0
    try:
        with tqdm(total=n_frames, desc=f"video {path.name}", unit="frame", file=sys.stderr,
                  disable=not progress) as bar:
            # The first frame starts OpenGL: a GL failure happens before any file exists.
            for image in frames:
                if writer is None:
                    writer = _open_writer(imageio, partial, options, path)
                try:
                    writer.append_data(image)
                except Exception as err:  # its first line: ffmpeg printed its own reason
                    first = (str(err).strip().splitlines() or [repr(err)])[0]
                    raise RenderError(f"ffmpeg failed while writing {partial}: {first}"
                                      ) from err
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
        with contextlib.suppress(OSError):  # e.g. EROFS: the partial was never made
            partial.unlink(missing_ok=True)
        raise
    finally:
        frames.close()
    return VideoInfo(path=path, frames=written, width=options.width, height=options.height,
                     fps=float(options.fps), seconds_wall=time.perf_counter() - t0)


def _open_writer(imageio, path: Path, options: VideoOptions, target: Path):
    # the file first: a folder that takes no file (read-only, /proc) is told as such, not
    # as ffmpeg's own lines on stderr and a broken pipe at the first frame
    try:
        with open(path, "wb"):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write the video {target}: {exc.strerror or exc}") from None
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
