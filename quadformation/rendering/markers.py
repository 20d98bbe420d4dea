"""2-D marks drawn over a rendered view with ``mjr_rectangle`` and ``mjr_label``: each drone's
map marker in its exact colour, the failing drone's ring and tag, the waypoints' numbers and
a scale bar.

They are flat (no lighting), so a drone's marker has exactly its colour from the one colour
table, as its legend entry does. Positions come from :func:`cameras.project`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from quadformation.rendering.colours import FAIL_RGB, WAYPOINT_LEGEND_RGB

#: Side of a drone's map marker and of its dark outline, px at 720 px picture height.
MARKER_SIDE_720 = 13
MARKER_EDGE_720 = 2
#: The failing drone's ring: side and line width, px at 720 px.
FAIL_RING_720 = 64
FAIL_LINE_720 = 4
#: Scale bar: at most this fraction of the view's width, px thickness at 720 px, and the
#: lengths it may take, m.
SCALE_FRACTION = 0.3
SCALE_THICK_720 = 4
SCALE_LENGTHS = (0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 2.5, 5.0, 10.0, 20.0, 25.0, 50.0, 100.0)


def _px(value_720: float, height: int) -> int:
    return max(1, int(round(value_720 * height / 720)))


def _inside(p: np.ndarray, rect: mujoco.MjrRect) -> bool:
    return bool(np.all(np.isfinite(p)) and rect.left <= p[0] < rect.left + rect.width
                and rect.bottom <= p[1] < rect.bottom + rect.height)


def _clip(x0: int, y0: int, w: int, h: int, rect: mujoco.MjrRect):
    """The part of a rectangle inside ``rect``, or None."""
    x1, y1 = min(x0 + w, rect.left + rect.width), min(y0 + h, rect.bottom + rect.height)
    x0, y0 = max(x0, rect.left), max(y0, rect.bottom)
    if x1 <= x0 or y1 <= y0:
        return None
    return mujoco.MjrRect(int(x0), int(y0), int(x1 - x0), int(y1 - y0))


def _square(x: float, y: float, side: int, rgb, rect: mujoco.MjrRect) -> None:
    r = _clip(int(round(x - side / 2)), int(round(y - side / 2)), side, side, rect)
    if r is not None:
        mujoco.mjr_rectangle(r, float(rgb[0]), float(rgb[1]), float(rgb[2]), 1.0)


def drone_markers(px: np.ndarray, rgb: list, rect: mujoco.MjrRect, height: int) -> None:
    """A filled square in each drone's colour, outlined dark, at its projected position.

    Parameters
    ----------
    px : (N, 2) px, from the picture's bottom-left corner (nan: not drawn).
    rgb : N colours, RGB 0..1.
    rect : the view the markers are clipped to.
    height : px, the picture's height (sizes scale with it).
    """
    side, edge = _px(MARKER_SIDE_720, height), _px(MARKER_EDGE_720, height)
    for p, c in zip(px, rgb):
        if _inside(p, rect):
            _square(p[0], p[1], side + 2 * edge, (0.1, 0.1, 0.1), rect)
            _square(p[0], p[1], side, c, rect)


def failure_mark(p: np.ndarray, rect: mujoco.MjrRect, height: int, font, con,
                 *, tag: str | None = "DIVERGED", scale: float = 1.0) -> None:
    """A magenta square ring around the failing drone's projected position ``p`` (px), and
    a tag above it."""
    if not _inside(p, rect):
        return
    side = _px(FAIL_RING_720 * scale, height)
    line = _px(FAIL_LINE_720, height)
    x0, y0 = int(round(p[0] - side / 2)), int(round(p[1] - side / 2))
    r, g, b = FAIL_RGB
    for bar in ((x0, y0, side, line), (x0, y0 + side - line, side, line),
                (x0, y0, line, side), (x0 + side - line, y0, line, side)):
        clipped = _clip(*bar, rect)
        if clipped is not None:
            mujoco.mjr_rectangle(clipped, r, g, b, 1.0)
    if tag:
        w = text_width(con, tag) + _px(16, height)
        h = int(con.charHeight) + _px(6, height)
        box = _clip(int(round(p[0] - w / 2)), y0 + side + line, w, h, rect)
        if box is not None and box.width == w and box.height == h:
            mujoco.mjr_label(box, font, tag, r, g, b, 1.0, 1.0, 1.0, 1.0, con)


#: A waypoint's number sits this far right of and above its projected marker, px at 720 px.
WAYPOINT_LABEL_OFFSET_720 = 10


def waypoint_labels(px: np.ndarray, rect: mujoco.MjrRect, height: int, font, con) -> None:
    """Each waypoint's number (1, 2, ... in the order flown) on a tag of the waypoints'
    legend colour beside its projected marker ``px`` (K, 2) px; a waypoint outside ``rect``
    or behind the camera (nan) gets none. Drawn before the HUD, inset and legend, which
    cover it where they lie."""
    off = _px(WAYPOINT_LABEL_OFFSET_720, height)
    h = int(con.charHeight)
    r, g, b = WAYPOINT_LEGEND_RGB
    for k, p in enumerate(px):
        if not np.all(np.isfinite(p)) or not _inside(p, rect):
            continue
        text = str(k + 1)
        w = text_width(con, text) + _px(8, height)
        box = _clip(int(round(p[0])) + off, int(round(p[1])) + off, w, h, rect)
        if box is not None and box.width == w and box.height == h:
            mujoco.mjr_label(box, font, text, r, g, b, 1.0, 1.0, 1.0, 1.0, con)


def scale_length(px_per_m: float, width_px: float) -> float:
    """The longest of :data:`SCALE_LENGTHS` (m) that fits within SCALE_FRACTION of a view
    ``width_px`` wide at ``px_per_m`` (the shortest if none does; nan if unknown)."""
    if not (math.isfinite(px_per_m) and px_per_m > 0):
        return math.nan
    fits = [L for L in SCALE_LENGTHS if L * px_per_m <= SCALE_FRACTION * width_px]
    return fits[-1] if fits else SCALE_LENGTHS[0]


def _scale_layout(px_per_m: float, rect: mujoco.MjrRect, height: int, con, note: str):
    """(length m, bar px, bar's left x, label, label width and height px, padding px, the
    backing box's left x) of :func:`scale_bar` in ``rect``; length nan when no bar fits."""
    length = scale_length(px_per_m, rect.width)
    if not math.isfinite(length):
        return length, 0, rect.left + rect.width, "", 0, 0, 0, rect.left + rect.width
    bar = int(round(length * px_per_m))
    x = rect.left + rect.width - _px(10, height) - bar
    text = f"{length:g} m" + (f" {note}" if note else "")
    label_w = text_width(con, text) + _px(12, height)
    pad = _px(3, height)
    return (length, bar, x, text, label_w, int(con.charHeight) + _px(4, height), pad,
            min(x, x + bar - label_w) - pad)


def text_width(con, text: str) -> int:
    """px the text takes in the context's current font."""
    char_width = np.asarray(con.charWidth)
    return int(sum(char_width[ord(c)] for c in text))


def scale_bar_left(px_per_m: float, rect: mujoco.MjrRect, height: int, con, *,
                   note: str = "") -> int:
    """The leftmost px column :func:`scale_bar` covers in ``rect`` (its right edge when it
    draws none): what a caption at the view's bottom left must stay clear of."""
    box_left = _scale_layout(px_per_m, rect, height, con, note)[-1]
    return max(rect.left, box_left)


def scale_bar(px_per_m: float, rect: mujoco.MjrRect, height: int, font, con, *,
              bottom: int | None = None, note: str = "") -> float:
    """A black bar of a round length with its label, at the bottom right of ``rect``.

    Parameters
    ----------
    px_per_m : px per metre in the plane the bar measures (e.g. the leader's height).
    rect : the view.
    height : px, the picture's height (sizes scale with it).
    bottom : px, the bar's lowest row (default a margin above the view's bottom edge).
    note : appended to the label, e.g. ``at the leader's height``.

    Returns
    -------
    float, m: the bar's length (nan: none drawn).
    """
    length, bar, x, text, label_w, label_h, pad, box_left = _scale_layout(
        px_per_m, rect, height, con, note)
    if not math.isfinite(length):
        return length
    thick = _px(SCALE_THICK_720, height)
    y = rect.bottom + _px(10, height) if bottom is None else bottom
    back = _clip(box_left, y - pad, max(bar, label_w) + 2 * pad, thick + label_h + 2 * pad,
                 rect)
    if back is not None:
        mujoco.mjr_rectangle(back, 1.0, 1.0, 1.0, 0.75)
    body = _clip(x, y, bar, thick, rect)
    if body is not None:
        mujoco.mjr_rectangle(body, 0.0, 0.0, 0.0, 1.0)
    lab = _clip(x + bar - label_w, y + thick, label_w, label_h, rect)
    if lab is not None:
        mujoco.mjr_label(lab, font, text, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, con)
    return length
