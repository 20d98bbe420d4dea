"""The HUD and the legend, drawn with MuJoCo's own 2-D overlay over the rendered picture."""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass

import mujoco
import numpy as np

from quadformation.rendering.annotation import Annotation, status_at
from quadformation.rendering.canvas import _Canvas
from quadformation.rendering.colours import WAYPOINT_LEGEND_RGB, drone_rgb
from quadformation.rendering.geometry import FLOOR_Z, formation_errors, plane_heights
from quadformation.config.video import VideoOptions

#: The HUD's panel, RGB: fully opaque, so no trail, guide or waypoint shows through it.
PANEL_RGB = (0.07, 0.07, 0.09)
#: Its labels' and values' text colours, RGB (labels dimmer: the values are what changes).
LABEL_RGB = (0.72, 0.74, 0.78)
VALUE_RGB = (1.0, 1.0, 1.0)
#: Layout of the panel at a 720 px high picture (scaled with the height), px: margin from
#: the picture's corner, padding inside the panel, the gap between the label and value
#: columns, and the extra space between rows (beyond the font's height).
HUD_MARGIN_PX = 6
HUD_PAD_PX = 7
HUD_COLUMN_GAP_PX = 18
HUD_ROW_GAP_PX = 4
#: A waypoint counts as reached when the leader's reference comes this close to it, m.
WAYPOINT_REACHED_M = 0.01
#: Followers whose heights against the leader's plane the HUD lists (one row); with more,
#: the row gives the one farthest from it.
HEIGHT_ROWS_MAX = 4
#: Characters per line of the HUD's reason for a stop (wrapped onto more rows), so the
#: HUD stays narrow.
DETAIL_WIDTH = 24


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
    heights : (F, N - 1) m, each follower's height above the leader's plane
        (:func:`geometry.plane_heights`; negative below it).
    wind_heading : (F,) deg, where the mean wind over the drones blows toward, from +x
        counter-clockwise in the x-y plane (nan in still air), or None (no wind logged).
    status, detail : (F,) str, the run's status at each frame's time and, once it stopped
        early, which drone and why (:func:`annotation.status_at`).
    waypoints_reached : (F,) int, how many of the leader's waypoints its reference has
        reached, in order, by each frame (:func:`waypoints_reached`), or None (no waypoints).
    n_waypoints : how many waypoints the leader's path has (0: none).
    distance_flown : (F,) m, the leader's path length from the start to each frame.
    graph_edges : (F,) int, the communication graph's linked pairs at each frame, or None
        (the default complete graph: no graph row).
    connectivity : (F,) lambda2 of the graph at each frame (:class:`GraphView`), or None.
    """

    t: np.ndarray
    leader_speed: np.ndarray
    altitude: np.ndarray
    radius_error: np.ndarray
    neighbour_error: np.ndarray
    wind_speed: np.ndarray | None
    heights: np.ndarray | None = None
    wind_heading: np.ndarray | None = None
    status: tuple[str, ...] = ()
    detail: tuple[str, ...] = ()
    waypoints_reached: np.ndarray | None = None
    n_waypoints: int = 0
    distance_flown: np.ndarray | None = None
    graph_edges: np.ndarray | None = None
    connectivity: np.ndarray | None = None


def waypoints_reached(path: np.ndarray, waypoints: np.ndarray, *,
                      tol: float = WAYPOINT_REACHED_M) -> np.ndarray:
    """How many waypoints ``path`` has reached, in order, at each of its samples.

    Parameters
    ----------
    path : (T, 3) m, the leader's reference (or position) at each logged sample.
    waypoints : (K, 3) m, in the order they are flown.
    tol : m, how close counts as reached.

    Returns
    -------
    (T,) int in 0..K: waypoint j counts from the first sample, at or after waypoint j - 1
    was reached, within ``tol`` of it.
    """
    path = np.asarray(path, float)
    out = np.zeros(len(path), dtype=int)
    start = 0
    for w in np.asarray(waypoints, float):
        near = np.flatnonzero(np.linalg.norm(path[start:] - w, axis=-1) <= tol)
        if near.size == 0:
            break
        start += int(near[0])
        out[start:] += 1
    return out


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
    wind = heading = None
    if annotation.wind is not None:
        w = annotation.wind[samples]
        wind = np.linalg.norm(w, axis=-1).max(axis=-1)
        mean = w.mean(axis=1)
        still = np.hypot(mean[:, 0], mean[:, 1]) < 1e-6
        heading = np.where(still, np.nan,
                           np.degrees(np.arctan2(mean[:, 1], mean[:, 0])) % 360.0)
    t_end = float(times[-1])
    statuses = [status_at(annotation, float(t), t_end) for t in t_frames]
    flown = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos[:, 0], axis=0),
                                                             axis=-1))])
    reached, n_wp = None, 0
    if annotation.waypoints is not None and len(annotation.waypoints):
        n_wp = len(annotation.waypoints)
        path = pos[:, 0] if annotation.leader_ref is None else annotation.leader_ref
        reached = waypoints_reached(path, annotation.waypoints)[samples]
    graph = annotation.graph
    shown = graph is not None and graph.shows_connectivity
    return HudFrames(t=np.asarray(t_frames, float),
                     leader_speed=np.linalg.norm(vel[samples], axis=-1),
                     altitude=pos[samples, 0, 2] - FLOOR_Z, radius_error=radius_error,
                     neighbour_error=neighbour_error, wind_speed=wind,
                     heights=plane_heights(pos[samples]), wind_heading=heading,
                     status=tuple(s for s, _ in statuses),
                     detail=tuple(d for _, d in statuses), waypoints_reached=reached,
                     n_waypoints=n_wp, distance_flown=flown[samples],
                     graph_edges=graph.edges[samples] if shown else None,
                     connectivity=graph.connectivity[samples] if shown else None)


def _cm(v: float) -> str:
    return "n/a" if not math.isfinite(v) else f"{100 * v:.1f} cm"


def _signed_cm(v: float) -> str:
    return "n/a" if not math.isfinite(v) else f"{100 * v:+.1f} cm"


def height_row(dz: np.ndarray, names) -> tuple[str, str]:
    """The HUD row of the followers' heights against the leader's plane (cm, signed):
    ``f1 +0.3  f2 -44.8 ...`` in follower order (the legend's), or, with more than
    HEIGHT_ROWS_MAX followers, the one farthest from that plane."""
    if len(dz) <= HEIGHT_ROWS_MAX:
        return ("height vs leader (cm)",
                "  ".join("n/a" if not math.isfinite(v) else f"f{i + 1} {100 * v:+.1f}"
                          for i, v in enumerate(dz)))
    i = int(np.nanargmax(np.abs(dz))) if np.isfinite(dz).any() else 0
    name = names[i] if i < len(names) else f"follower{i + 1}"
    return "farthest from leader height", f"{_signed_cm(dz[i])} ({name})"


def graph_row(topology: str, edges: int, connectivity: float) -> tuple[str, str]:
    """The HUD row of the communication graph: its topology, the pairs linked and lambda2
    (the pinned connectivity; 0 reads "cut off": a follower does not reach the leader);
    ``edges`` < 0: not counted. MuJoCo's font is ASCII: lambda is spelt out."""
    value = f"lambda2 {connectivity:.3f}" if connectivity > 1e-9 else "lambda2 0 (cut off)"
    if not math.isfinite(connectivity):
        value = "lambda2 n/a"
    return f"graph ({topology})", value if edges < 0 else f"{edges} edges, {value}"


def hud_text(hud: HudFrames, frame: int, annotation: Annotation) -> tuple[str, str]:
    """The HUD's two columns (labels, values) at one frame, lines joined by newlines."""
    rows = [("scenario, time", f"{annotation.title or '-'}, {hud.t[frame]:.2f} s"),
            ("leader speed, altitude",
             f"{hud.leader_speed[frame]:.2f} m/s, {hud.altitude[frame]:.2f} m")]
    if hud.distance_flown is not None:  # the leader's progress: frames of a flight differ
        flown = f"{hud.distance_flown[frame]:.1f} m flown"
        if hud.waypoints_reached is not None:
            k = int(hud.waypoints_reached[frame])
            flown = f"waypoint {max(k, 1)} of {hud.n_waypoints}, {flown}"
        rows.append(("leader progress", flown))
    if math.isfinite(annotation.radius):
        rows.append((f"radius error (R {annotation.radius:g} m)",
                     _cm(hud.radius_error[frame])))
    if math.isfinite(annotation.neighbour_distance) and math.isfinite(
            hud.neighbour_error[frame]):
        rows.append((f"neighbour error (d {annotation.neighbour_distance:.2f} m)",
                     _cm(hud.neighbour_error[frame])))
    if hud.heights is not None and hud.heights.shape[1] > 0:
        rows.append(height_row(hud.heights[frame], annotation.names[1:]))
    if hud.connectivity is not None:
        rows.append(graph_row(annotation.graph.topology, int(hud.graph_edges[frame]),
                              float(hud.connectivity[frame])))
    if hud.wind_speed is not None:
        heading = math.nan if hud.wind_heading is None else hud.wind_heading[frame]
        toward = "" if not math.isfinite(heading) else f" toward {heading:.0f} deg"
        rows.append(("wind (deg from +x, ccw)", f"{hud.wind_speed[frame]:.2f} m/s{toward}"))
    if annotation.status:
        status = hud.status[frame] if hud.status else annotation.status
        rows.append(("run status", status))
        if hud.detail and hud.detail[frame]:
            who, _, why = hud.detail[frame].partition(" ")
            if 0 <= annotation.failed_drone < len(annotation.names):
                rows.append(("drone", who))
            else:
                why = hud.detail[frame]
            for k, line in enumerate(textwrap.wrap(why, DETAIL_WIDTH) or [""]):
                rows.append(("why" if k == 0 else "", line))
    return "\n".join(r[0] for r in rows), "\n".join(r[1] for r in rows)


def legend_entries(annotation: Annotation, colours: np.ndarray) -> list[tuple[str, tuple]]:
    """(text, RGB) of each legend entry: every drone in its colour, then the waypoints."""
    entries = list(zip(annotation.names, drone_rgb(colours)))
    if annotation.waypoints is not None and len(annotation.waypoints):
        entries.append(("waypoints", WAYPOINT_LEGEND_RGB))
    return entries


@dataclass(frozen=True)
class HudLayout:
    """Where the HUD's panel and each of its texts go, px from the picture's bottom-left
    corner (OpenGL's convention, as ``mjr_rectangle`` takes them).

    Attributes
    ----------
    panel : (left, bottom, width, height) of the opaque panel.
    boxes : (left, bottom, width, height, text, rgb) of each label and value, the labels
        in the left column and the values in the right one, a row per line.
    """

    panel: tuple[int, int, int, int]
    boxes: tuple[tuple[int, int, int, int, str, tuple], ...]


def hud_layout(labels: str, values: str, char_width, char_height: int, *, width: int,
               height: int) -> HudLayout:
    """The HUD's layout at the top left of a ``width`` x ``height`` px picture: a label
    column, a gap of :data:`HUD_COLUMN_GAP_PX` (at 720 px), a value column, each text box
    exactly as wide as its text in MuJoCo's font (``char_width``: px of each ASCII
    character; ``char_height``: px of a line)."""
    cw = np.asarray(char_width)

    def px(v: float) -> int:
        return max(1, int(round(v * height / 720)))

    def text_px(s: str) -> int:
        return int(sum(int(cw[ord(c)]) if ord(c) < len(cw) else 0 for c in s))

    rows = list(zip(labels.split("\n"), values.split("\n")))
    label_w = max((text_px(a) for a, _ in rows), default=0)
    value_w = max((text_px(b) for _, b in rows), default=0)
    pad, pitch = px(HUD_PAD_PX), int(char_height) + px(HUD_ROW_GAP_PX)
    w = 2 * pad + label_w + px(HUD_COLUMN_GAP_PX) + value_w
    h = 2 * pad + len(rows) * pitch - px(HUD_ROW_GAP_PX)
    left, top = px(HUD_MARGIN_PX), height - px(HUD_MARGIN_PX)
    x_value = left + pad + label_w + px(HUD_COLUMN_GAP_PX)
    boxes = []
    for k, (a, b) in enumerate(rows):
        y = top - pad - (k + 1) * pitch + px(HUD_ROW_GAP_PX)
        if a:
            boxes.append((left + pad, y, text_px(a), int(char_height), a, LABEL_RGB))
        if b:
            boxes.append((x_value, y, text_px(b), int(char_height), b, VALUE_RGB))
    return HudLayout(panel=(left, top - h, w, h), boxes=tuple(boxes))


def _draw_hud(canvas: _Canvas, options: VideoOptions, annotation: Annotation, hud: HudFrames,
              frame: int, colours: np.ndarray) -> None:
    con, rect = canvas.con, canvas.rect
    font = mujoco.mjtFont.mjFONT_NORMAL
    if options.hud:
        labels, values = hud_text(hud, frame, annotation)
        layout = hud_layout(labels, values, con.charWidth, con.charHeight,
                            width=options.width, height=options.height)
        mujoco.mjr_rectangle(mujoco.MjrRect(*layout.panel), *PANEL_RGB, 1.0)
        for x, y, w, h, text, rgb in layout.boxes:
            # the box in the panel's own colour, opaque: the text is drawn over the panel
            mujoco.mjr_label(mujoco.MjrRect(x, y, w, h), font, text, *PANEL_RGB, 1.0, *rgb,
                             con)
    legend_end = 0
    if options.legend and annotation.names:
        scale = options.height / 720.0
        entries = legend_entries(annotation, colours)
        h = max(12, int(round(30 * scale)))
        gap = max(2, int(round(8 * scale)))
        width = max(40, int(round((16 + 11 * max(len(n) for n, _ in entries)) * scale)))
        x = gap
        for name, c in entries:
            if x + width > options.width:
                break
            mujoco.mjr_label(mujoco.MjrRect(x, gap, width, h), font, name, float(c[0]),
                             float(c[1]), float(c[2]), 1.0, 1.0, 1.0, 1.0, con)
            x += width + gap
        legend_end = x
    if options.hud and annotation.case:
        # right of the legend, wrapped onto more lines where one would run into it
        room = options.width - legend_end - CAPTION_PAD_PX * options.height / 720
        text = wrap_text(annotation.case, room, np.asarray(con.charWidth))
        mujoco.mjr_overlay(font, mujoco.mjtGridPos.mjGRID_BOTTOMRIGHT, rect, text, "", con)


#: Room mjr_overlay adds around its text, px at 720 px (measured: 24 px at font 150).
CAPTION_PAD_PX = 32


def wrap_text(text: str, max_px: float, char_width: np.ndarray) -> str:
    """``text`` broken at spaces into lines at most ``max_px`` wide in MuJoCo's font
    (``char_width``: the render context's width of each ASCII character, px); a single
    word wider than that keeps its own line."""
    def width(s: str) -> int:
        return int(sum(char_width[ord(c)] if ord(c) < len(char_width) else 0 for c in s))

    lines: list[str] = []
    for word in text.split():
        if lines and width(lines[-1] + " " + word) <= max_px:
            lines[-1] += " " + word
        else:
            lines.append(word)
    return "\n".join(lines)


def _inset_rect(options: VideoOptions) -> mujoco.MjrRect:
    side = int(round(options.inset_size * options.height))
    side = max(16, min(side, options.width // 2, options.height))
    gap = max(2, int(round(10 * options.height / 720)))
    return mujoco.MjrRect(options.width - side - gap, options.height - side - gap, side, side)
