"""The HUD and the legend, drawn with MuJoCo's own 2-D overlay over the rendered picture."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from quadformation.rendering.annotation import Annotation
from quadformation.rendering.canvas import _Canvas
from quadformation.rendering.decoration import FLOOR_Z
from quadformation.rendering.geometry import formation_errors
from quadformation.rendering.options import VideoOptions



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
