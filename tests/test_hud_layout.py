"""The video HUD reads at a glance: its text boxes do not overlap (a label never runs into
its value), its panel hides whatever lies behind it, the leader's progress (waypoint k of n,
distance flown) is shown, and the waypoints carry their numbers, so frames of a flight
differ (quadformation/rendering/hud.py, markers.py, frames.py)."""

from __future__ import annotations

import math

import quadformation  # noqa: F401  (first: sets MUJOCO_GL before mujoco is imported)

import numpy as np
import pytest

from quadformation.config.vehicle import QuadrotorParams
from quadformation.rendering import (Annotation, FrameRenderer, VideoOptions, camera_path,
                                     hud_frames, hud_text, nearest_samples, project)
from quadformation.rendering.frames import _leg_in_flight, video_frame_times
from quadformation.rendering.hud import (HUD_COLUMN_GAP_PX, PANEL_RGB, _inset_rect, hud_layout,
                                         waypoints_reached)
from quadformation.scene import build_scene

START = np.array([[1, 0, 2], [0.5, -1.4, 2], [0.1, 1.2, 2], [2.5, 0.2, 2]], float)
WAYPOINTS = np.array([[1.0 + k, 0.0, 2.0] for k in range(7)])
W, H, FPS = 640, 360, 5.0


def _overlap(a, b) -> bool:
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


def _log(t_end: float = 8.0, speed: float = 0.75):
    """Every drone flies +x at ``speed`` m/s from START; the leader's reference holds each
    waypoint of WAYPOINTS in turn (1 m apart, reached every 1 / speed s)."""
    times = np.arange(0, t_end + 1e-9, 0.02)
    qpos = np.zeros((len(times), 4, 7))
    qpos[..., 3] = 1.0
    qpos[..., :3] = START + np.array([speed, 0.0, 0.0]) * times[:, None, None]
    ref = np.array([1.0, 0.0, 2.0]) + np.array([1.0, 0, 0]) * np.minimum(
        np.floor(speed * times + 1e-9), 6)[:, None]
    return times, qpos, ref


def _annotation(ref, **kw):
    base = dict(title="x", case="Section 6.1: leader along x",
                names=("leader", "follower1", "follower2", "follower3"), radius=1.5,
                neighbour_distance=2.598, status="diverged", stop_time=7.9, failed_drone=1,
                reason="tilted beyond sim.max_tilt_deg", waypoints=WAYPOINTS, leader_ref=ref,
                wind=None)
    base.update(kw)
    return Annotation(**base)


def test_waypoints_reached_counts_in_order():
    path = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0, 0], [0, 0, 0], [2, 0, 0], [1, 0, 0.0]])
    wps = np.array([[1, 0, 0], [0, 0, 0], [1, 0, 0.0]])
    # the start (row 0) is at waypoint 2, which counts only once waypoint 1 is reached
    assert waypoints_reached(path, wps).tolist() == [0, 1, 1, 2, 2, 3]
    assert waypoints_reached(path, np.zeros((0, 3))).tolist() == [0] * 6


def test_the_hud_shows_the_leaders_progress():
    times, qpos, ref = _log()
    ann = _annotation(ref)
    t_frames = video_frame_times(times, FPS, ann)
    hud = hud_frames(times, qpos, nearest_samples(times, t_frames), t_frames, ann)
    at = {round(float(t), 6): k for k, t in enumerate(t_frames)}
    # 0.75 m/s: 1.5 m flown at 2 s, the reference at waypoint 1 + floor(1.5) = 2
    labels, values = hud_text(hud, at[2.0], ann)
    assert "leader progress" in labels and "waypoint 2 of 7, 1.5 m flown" in values
    assert "waypoint 7 of 7, 6.0 m flown" in hud_text(hud, at[8.0], ann)[1]
    assert "waypoint 1 of 7, 0.0 m flown" in hud_text(hud, 0, ann)[1]
    # the chase camera keeps the leg in flight in view: the last waypoint reached, the next
    leg = _leg_in_flight(ann, hud)
    np.testing.assert_array_equal(leg[at[2.0]], WAYPOINTS[[1, 2]])
    np.testing.assert_array_equal(leg[-1], WAYPOINTS[[6, 6]])
    path = camera_path(qpos[nearest_samples(times, t_frames), :, :3], qpos[..., :3], fps=FPS,
                       camera="chase", fovy=45.0, keep_in_view=leg)
    for f in range(0, len(t_frames), 3):
        px = project(leg[f], lookat=path.lookat[f], distance=path.distance[f],
                     azimuth=path.azimuth, elevation=path.elevation, fovy=45.0, width=W,
                     height=H)
        assert np.all((px >= 0) & (px <= [W, H])), f


@pytest.mark.parametrize("width, height", [(1280, 720), (640, 360), (1920, 1080)])
def test_the_huds_text_boxes_do_not_overlap(width, height):
    """Every row of a busy HUD (wind, a failure with its reason on several lines): labels in
    one column, values in the other, a column gap between, all inside the panel, the
    panel inside the picture and clear of the inset map. Font: MuJoCo's widest digits and
    letters at this height (12 px a character at 720 px; measured per character below in
    test_the_panel_hides_what_is_behind_it)."""
    times, qpos, ref = _log()
    wind = np.zeros((len(times), 4, 3))
    wind[..., 0] = 3.0
    ann = _annotation(ref, wind=wind)
    t_frames = video_frame_times(times, FPS, ann)
    hud = hud_frames(times, qpos, nearest_samples(times, t_frames), t_frames, ann)
    labels, values = hud_text(hud, len(t_frames) - 1, ann)
    assert "neighbour error (d 2.60 m)" in labels and "why" in labels
    _check_layout(_wide_font_layout(labels, values, width, height), width, height)


def _wide_font_layout(labels: str, values: str, width: int, height: int):
    """hud_layout in MuJoCo's widest digits and letters at this height (12 px a character
    at 720 px, W and m 16 px)."""
    scale = height / 720
    char_width = np.full(128, round(12 * scale))
    char_width[ord("W")] = char_width[ord("m")] = round(16 * scale)
    return hud_layout(labels, values, char_width, round(28 * scale), width=width,
                      height=height)


def _check_layout(layout, width, height):
    boxes = [b[:4] for b in layout.boxes]
    assert len(boxes) >= 10
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert not _overlap(a, b), (layout.boxes[i], b)
    px, py, pw, ph = layout.panel
    assert 0 <= px and 0 <= py and px + pw <= width and py + ph <= height
    for x, y, w, h in boxes:
        assert px <= x and x + w <= px + pw and py <= y and y + h <= py + ph
    # the value column starts a full gap right of the widest label
    label_right = max(b[0] + b[2] for b in layout.boxes if b[0] == layout.boxes[0][0])
    value_left = min(b[0] for b in layout.boxes if b[0] != layout.boxes[0][0])
    assert value_left - label_right >= round(HUD_COLUMN_GAP_PX * height / 720)
    inset = _inset_rect(VideoOptions(width=width, height=height))
    assert not _overlap(layout.panel, (inset.left, inset.bottom, inset.width, inset.height))


@pytest.mark.render
def test_the_panel_hides_what_is_behind_it():
    """A frame whose trails, links, guides and waypoints reach under the HUD: its panel
    pixels are the same with every decoration on as with every one off (nothing shows
    through), while without the HUD those pixels differ (something is behind it)."""
    times, qpos, ref = _log(t_end=8.0, speed=0.75)
    scene = build_scene(QuadrotorParams(), START, render_size=(W, H))
    ann = _annotation(ref, status="completed", stop_time=math.nan, failed_drone=-1)
    plain = dict(trails=False, links=False, target_circle=False, drop_lines=False,
                 path_ahead=0.0)
    renderer = FrameRenderer()
    try:
        frames = {}
        for hud in (True, False):
            for deco in (True, False):
                opts = VideoOptions(width=W, height=H, fps=FPS, hud=hud, trail_seconds=8.0,
                                    **({} if deco else plain))
                frames[hud, deco] = renderer.frame(scene, times, qpos, options=opts,
                                                   annotation=ann).astype(int)
        from quadformation.rendering.frames import _plan
        plan = _plan(scene, times, qpos, VideoOptions(width=W, height=H, fps=FPS), ann)
        con = renderer._painter.canvas.con
        labels, values = hud_text(plan.hud, plan.n_frames - 1, ann)
        layout = hud_layout(labels, values, con.charWidth, con.charHeight, width=W, height=H)
        _check_layout(layout, W, H)  # with MuJoCo's own font metrics
    finally:
        renderer.close()
    x, y, w, h = layout.panel
    rows = slice(H - (y + h), H - y)  # the image's rows run top down
    cols = slice(x, x + w)
    behind = np.abs(frames[False, True][rows, cols] - frames[False, False][rows, cols])
    assert (behind.max(axis=-1) > 30).mean() > 0.002      # decoration lies under the panel
    np.testing.assert_array_equal(frames[True, True][rows, cols],
                                  frames[True, False][rows, cols])
    # and the panel is the panel's colour where no text is
    panel = np.round(255 * np.array(PANEL_RGB)).astype(int)
    hud_px = frames[True, True][rows, cols]
    assert (np.abs(hud_px - panel).max(axis=-1) <= 1).mean() > 0.6


def test_a_path_without_waypoints_shows_the_distance_flown():
    times, qpos, ref = _log(t_end=2.0)
    ann = _annotation(ref, waypoints=None, status="completed", stop_time=math.nan,
                      failed_drone=-1)
    t_frames = video_frame_times(times, FPS, ann)
    hud = hud_frames(times, qpos, nearest_samples(times, t_frames), t_frames, ann)
    assert hud.waypoints_reached is None and _leg_in_flight(ann, hud) is None
    values = hud_text(hud, len(t_frames) - 1, ann)[1]
    assert "1.5 m flown" in values and "waypoint" not in values
