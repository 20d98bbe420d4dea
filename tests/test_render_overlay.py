"""What a video frame says about its run: the status at the frame's time and the failing
drone's mark, one colour per drone in every view, heights against the leader's plane, wind
direction, scale bar, legend and the chase camera's framing of the ground markers."""

from __future__ import annotations

import dataclasses
import math

import quadformation  # noqa: F401  (first: sets MUJOCO_GL before mujoco is imported)

import mujoco
import numpy as np
import pytest

from quadformation.layout import DRONE_COLOURS
from quadformation.config.vehicle import QuadrotorParams
from quadformation.rendering import (Annotation, VideoOptions, camera_path, hud_frames,
                                     hud_text, iter_frames, nearest_samples)
from quadformation.rendering.annotation import FLYING, parse_stop, status_at
from quadformation.rendering.cameras import BOTTOM_BAND, project
from quadformation.rendering.colours import FAIL_RGB, WAYPOINT_LEGEND_RGB
from quadformation.rendering.frames import STOP_HOLD_SECONDS, video_frame_times
from quadformation.rendering.hud import _inset_rect, legend_entries, wrap_text
from quadformation.rendering.markers import scale_length
from quadformation.scene import build_scene

pytestmark = pytest.mark.render

START = np.array([[1, 0, 2], [0.5, -1.4, 2], [0.1, 1.2, 2], [2.5, 0.2, 2]], float)
W, H, FPS = 640, 360, 5.0
T_END, T_STOP = 1.2, 0.6  # s: the synthetic log's end, and when follower1 "diverged"


def _rgb8(c) -> np.ndarray:
    return np.round(255 * np.asarray(c[:3], float)).astype(int)


def _count(img: np.ndarray, rgb, tol: int = 1) -> int:
    """Pixels of ``img`` within ``tol`` of ``rgb`` (0..1) in every channel."""
    return int((np.abs(img.astype(int) - _rgb8(rgb)).max(axis=-1) <= tol).sum())


@pytest.fixture(scope="module")
def scene():
    return build_scene(QuadrotorParams(), START, render_size=(W, H))


@pytest.fixture(scope="module")
def log():
    """A slow drift along x: every drone flies at 0.5 m/s, follower1 sinks 0.45 m below."""
    times = np.arange(0, T_END + 1e-9, 0.02)
    qpos = np.zeros((len(times), 4, 7))
    qpos[..., 3] = 1.0
    qpos[..., :3] = START + np.array([0.5, 0.0, 0.0]) * times[:, None, None]
    qpos[:, 1, 2] -= 0.45 * np.minimum(times / T_END, 1.0)
    return times, qpos


def _annotation(scene, **kw):
    base = dict(title="test", case="synthetic drift", names=tuple(scene.names), radius=1.5,
                neighbour_distance=2.598, status="diverged", stop_time=T_STOP,
                failed_drone=1, reason="tilted beyond sim.max_tilt_deg",
                waypoints=np.array([[1.0, 0, 2], [3.0, 0, 2]]))
    base.update(kw)
    return Annotation(**base)


@pytest.fixture(scope="module")
def composite_done(scene, log):
    """The last frame of the composite view of a completed run (no wind)."""
    return _frames(scene, log, _annotation(scene, status="completed", stop_time=math.nan,
                                           failed_drone=-1), camera="composite")[-1]


def _frames(scene, log, annotation, **opts):
    times, qpos = log
    options = VideoOptions(width=W, height=H, fps=FPS, **opts)
    return list(iter_frames(scene, times, qpos, options=options, annotation=annotation))


# --- the status at each frame's time --------------------------------------------------
def test_stop_message_of_the_simulation_parses():
    from quadformation.outcomes import _divergence_message

    msg = _divergence_message(("leader", "follower1"), 1, 2.604, "tilted beyond sim.max_tilt_deg")
    assert parse_stop(msg) == (2.604, 1, "tilted beyond sim.max_tilt_deg")
    assert parse_stop("interrupted by the user at t = 3.000 s") == (3.0, -1, "interrupted by the user")
    t, drone, why = parse_stop("")
    assert math.isnan(t) and drone == -1 and why == ""


def test_status_is_flying_until_the_stop_then_says_who_and_why(scene):
    ann = _annotation(scene)
    assert status_at(ann, T_STOP - 0.01, T_END) == (FLYING, "")
    status, detail = status_at(ann, T_STOP, T_END)
    assert status == f"diverged at {T_STOP:.2f} s"
    assert detail == "follower1 tilted beyond sim.max_tilt_deg"
    done = dataclasses.replace(ann, status="completed", stop_time=math.nan, failed_drone=-1)
    assert status_at(done, 0.5, T_END)[0] == FLYING
    assert status_at(done, T_END, T_END)[0] == "completed"
    killed = dataclasses.replace(ann, status="flying", stop_time=math.nan)  # a streamed log
    assert status_at(killed, T_END, T_END) == (FLYING, "")


def test_hud_text_changes_at_the_stop_frame(scene, log):
    times, qpos = log
    ann = _annotation(scene)
    t_frames = video_frame_times(times, FPS, ann)
    hud = hud_frames(times, qpos, nearest_samples(times, t_frames), t_frames, ann)
    k_stop = int(np.argmax(t_frames >= T_STOP - 1e-9))
    before = hud_text(hud, k_stop - 1, ann)[1]
    after = hud_text(hud, k_stop, ann)
    assert "flying" in before and "diverged" not in before
    assert "diverged at 0.60 s" in after[1] and "follower1" in after[1]
    assert "why" in after[0] and "tilted beyond" in after[1]


def test_a_stopped_run_holds_its_last_frame(scene, log):
    times, _ = log
    ann = _annotation(scene)
    t = video_frame_times(times, FPS, ann)
    n_plain = int(math.floor(T_END * FPS + 1e-9)) + 1
    assert len(t) == n_plain + round(STOP_HOLD_SECONDS * FPS)
    assert np.all(t[n_plain:] == times[-1])
    done = dataclasses.replace(ann, status="completed")
    assert len(video_frame_times(times, FPS, done)) == n_plain
    killed = dataclasses.replace(ann, status="flying")
    assert len(video_frame_times(times, FPS, killed)) == n_plain


def test_failing_drone_is_marked_after_the_stop_and_not_before(scene, log):
    """The magenta ring appears in the frames at and after the stop, never before; a run
    that completed shows none (the negative control)."""
    ann = _annotation(scene)
    frames = _frames(scene, log, ann, camera="chase", hud=False)
    t = video_frame_times(log[0], FPS, ann)
    marks = np.array([_count(f, FAIL_RGB, tol=0) for f in frames])
    assert np.all(marks[t < T_STOP - 1e-9] == 0)
    assert np.all(marks[t >= T_STOP - 1e-9] > 100)
    done = dataclasses.replace(ann, status="completed", stop_time=math.nan, failed_drone=-1)
    assert all(_count(f, FAIL_RGB, tol=0) == 0 for f in _frames(scene, log, done,
                                                                    camera="chase", hud=False))
    # no drone, guide or legend has the mark's colour
    assert all(np.abs(_rgb8(c) - _rgb8(FAIL_RGB)).max() > 60 for c in DRONE_COLOURS)


# --- one colour per drone -------------------------------------------------------------
def test_each_drone_has_its_table_colour_in_legend_inset_and_top_view(scene, log,
                                                                         composite_done):
    ann = _annotation(scene, status="completed", stop_time=math.nan, failed_drone=-1)
    composite = composite_done
    top = _frames(scene, log, ann, camera="top")[-1]
    options = VideoOptions(width=W, height=H, fps=FPS)
    r = _inset_rect(options)
    rows = slice(H - (r.bottom + r.height), H - r.bottom)  # image rows run top-down
    inset = composite[rows, r.left:r.left + r.width]
    legend = composite[H - 40:, : W // 2]
    for i, c in enumerate(DRONE_COLOURS[:4]):
        assert _count(legend, c) > 200, f"drone {i} missing from the legend"
        assert _count(inset, c) > 30, f"drone {i} not in its colour in the inset"
        assert _count(top, c) > 30, f"drone {i} not in its colour in the top view"
    # follower3 is orange (0.95, 0.6, 0.05), not the yellow its lit hull looked in the inset
    assert _count(inset, (1.0, 0.85, 0.2), tol=12) < _count(inset, DRONE_COLOURS[3])


def test_legend_lists_the_waypoints(scene, composite_done):
    ann = _annotation(scene, status="completed")
    names = [n for n, _ in legend_entries(ann, np.array(DRONE_COLOURS[:4]))]
    assert names == list(scene.names) + ["waypoints"]
    assert _count(composite_done[H - 40:], WAYPOINT_LEGEND_RGB) > 200
    no_wp = dataclasses.replace(ann, waypoints=None)
    assert "waypoints" not in [n for n, _ in legend_entries(no_wp, np.array(DRONE_COLOURS))]


# --- heights against the leader's plane, wind ------------------------------------------
def test_hud_shows_each_followers_height_against_the_leaders_plane(scene, log):
    times, qpos = log
    ann = _annotation(scene, status="completed")
    t_frames = video_frame_times(times, FPS, ann)
    hud = hud_frames(times, qpos, nearest_samples(times, t_frames), t_frames, ann)
    np.testing.assert_allclose(hud.heights[-1], [-0.45, 0.0, 0.0], atol=1e-9)
    labels, values = hud_text(hud, len(t_frames) - 1, ann)
    assert "height vs leader (cm)" in labels
    assert "f1 -45.0" in values and "f2 +0.0" in values


def test_height_tick_marks_the_leaders_plane(scene, log):
    """With drop-lines on, a follower 45 cm below the leader gets a dark tick and line up
    to the leader's height: the picture differs from one without drop-lines there."""
    ann = _annotation(scene, status="completed")
    opts = dict(camera="chase", hud=False, legend=False, trails=False, links=False,
                target_circle=False, path_ahead=0.0)
    with_ticks = _frames(scene, log, ann, **opts)[-1]
    without = _frames(scene, log, ann, drop_lines=False, **opts)[-1]
    dark = lambda img: (img.max(axis=-1) < 40).sum()  # noqa: E731
    assert dark(with_ticks) > dark(without) + 30


def test_wind_direction_in_the_hud(scene, log):
    times, qpos = log
    wind = np.zeros((len(times), 4, 3))
    wind[..., 1] = 5.0  # toward +y
    ann = _annotation(scene, status="completed", wind=wind)
    t_frames = video_frame_times(times, FPS, ann)
    hud = hud_frames(times, qpos, nearest_samples(times, t_frames), t_frames, ann)
    values = hud_text(hud, 0, ann)[1]
    assert "5.00 m/s toward 90 deg" in values
    wind[..., :2] = [-3.0, -3.0]
    hud = hud_frames(times, qpos, nearest_samples(times, t_frames), t_frames,
                     dataclasses.replace(ann, wind=wind))
    assert "toward 225 deg" in hud_text(hud, 0, ann)[1]


def test_wind_arrow_is_drawn_in_the_inset(scene, log, composite_done):
    times, _ = log
    wind = np.zeros((len(times), 4, 3))
    wind[..., 0] = 6.0
    calm = _annotation(scene, status="completed", stop_time=math.nan, failed_drone=-1)
    still = composite_done
    windy = _frames(scene, log, dataclasses.replace(calm, wind=wind))[-1]
    r = _inset_rect(VideoOptions(width=W, height=H, fps=FPS))
    rows = slice(H - (r.bottom + r.height), H - r.bottom)
    a = still[rows, r.left:r.left + r.width].astype(int)
    b = windy[rows, r.left:r.left + r.width].astype(int)
    blue = lambda img: ((img[..., 2] > img[..., 0] + 60) & (img[..., 2] > 90)).sum()  # noqa: E731
    assert blue(b) > blue(a) + 40


# --- scale bar, caption, projection, chase framing -------------------------------------
def test_scale_length_is_round_and_fits():
    assert scale_length(50.0, 300) == 1.0  # 90 px of room: 1 m = 50 px
    assert scale_length(200.0, 1000) == 1.0
    assert scale_length(10.0, 1280) == 25.0
    assert math.isnan(scale_length(float("nan"), 100))


def test_top_view_has_a_scale_bar(scene, log):
    ann = _annotation(scene, status="completed")
    with_bar = _frames(scene, log, ann, camera="top", legend=False)[-1]
    right = with_bar[: H - int(BOTTOM_BAND * H) + 5, W // 2:]
    black_rows = (right.max(axis=-1) < 15).sum(axis=1)  # the bar: a solid black run
    assert black_rows.max() > 20


@pytest.mark.render
def test_the_inset_caption_shortens_where_it_would_run_into_the_scale_bar(monkeypatch):
    """The inset's caption is the long one where it ends, with a space's margin, left of
    the scale bar's box, else "top view": at the videos' 1280 x 720 the long one (the
    videos keep their pixels), at the env's 854 x 480 the short one, and in both the
    caption ends clear of the bar (it ran 6 px into the bar's label at 480 px)."""
    import gymnasium as gym

    import quadformation.envs  # noqa: F401  (registers the env)
    from quadformation.rendering import frames
    from quadformation.rendering.markers import text_width

    class Con:  # 10 px a character
        charWidth = np.full(256, 10)

    rect = mujoco.MjrRect(100, 0, 400, 300)
    long, short = frames.INSET_CAPTIONS
    assert frames._inset_caption(Con, rect, 100 + 10 * len(long) + 10) == long
    assert frames._inset_caption(Con, rect, 100 + 10 * len(long) + 9) == short
    seen = []

    def spy(con, rect, clear_of):
        caption = original(con, rect, clear_of)
        seen.append((caption, rect.left + text_width(con, caption), clear_of))
        return caption

    original = frames._inset_caption
    monkeypatch.setattr(frames, "_inset_caption", spy)
    for size, want in (((1280, 720), long), ((854, 480), short)):
        env = gym.make("quadformation/Formation-v0", scenario="x", render_mode="rgb_array",
                       render_size=size, overrides=["sim.duration=0.2", "sim.final_window=0.1"])
        env.reset(seed=1)
        env.render()
        env.close()
        caption, end, clear_of = seen[-1]
        assert caption == want and end < clear_of, (size, seen[-1])


def test_caption_wraps_beside_the_legend():
    widths = np.full(127, 10)
    text = wrap_text("x case in moderate turbulence, a side gust", 150, widths)
    assert all(len(line) * 10 <= 150 for line in text.split("\n"))
    assert text.replace("\n", " ") == "x case in moderate turbulence, a side gust"


def test_projection_matches_mujocos_camera():
    """project() against the pose and frustum MuJoCo's own scene update gives."""
    rng = np.random.default_rng(3)
    model = mujoco.MjModel.from_xml_string("<mujoco/>")
    data = mujoco.MjData(model)
    for az, el in ((135.0, -22.0), (90.0, -89.9), (30.0, -50.0)):
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.azimuth, cam.elevation, cam.distance = az, el, 9.0
        cam.lookat[:] = [1.0, 2.0, 1.5]
        scn = mujoco.MjvScene(model, maxgeom=10)
        mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), None, cam,
                               mujoco.mjtCatBit.mjCAT_ALL, scn)
        c = mujoco.mjv_averageCamera(scn.camera[0], scn.camera[1])  # mono: the eyes' mean
        pos, fwd, up = np.array(c.pos), np.array(c.forward), np.array(c.up)
        tan_v = (c.frustum_top - c.frustum_bottom) / 2 / c.frustum_near
        pts = cam.lookat + rng.normal(size=(20, 3))
        rel = pts - pos
        depth = rel @ fwd
        want_x = ((rel @ np.cross(fwd, up)) / depth / (tan_v * W / H) + 1) / 2 * W
        want_y = ((rel @ up) / depth / tan_v + 1) / 2 * H
        got = project(pts, lookat=np.array(cam.lookat), distance=9.0, azimuth=az,
                      elevation=el, fovy=float(model.vis.global_.fovy), width=W, height=H)
        np.testing.assert_allclose(got, np.stack([want_x, want_y], axis=1), atol=1e-3)


def test_the_fitted_distance_puts_the_outermost_point_on_the_fill_line():
    """fit_distance, against project(): at the fitted distance every point lands within the
    fill fraction of the half-width and half-height (bottom_fill below the axis), and the
    outermost on that line; fit_distances gives each frame's fit, to the bit."""
    from quadformation.rendering.cameras import (MIN_CAMERA_DISTANCE, fit_distance,
                                                 fit_distances)

    rng = np.random.default_rng(11)
    fovy, fill, bottom = 45.0, 0.8, 0.5
    frames_pts = rng.normal(scale=2.0, size=(40, 8, 3))
    lookat = rng.normal(scale=0.5, size=(40, 3))
    kw = dict(azimuth=135.0, elevation=-22.0, fovy=fovy, aspect=W / H, fill=fill,
              bottom_fill=bottom)
    each = np.array([fit_distance(p, c, **kw) for p, c in zip(frames_pts, lookat)])
    assert np.array_equal(fit_distances(frames_pts, lookat, **kw), each)
    for pts, c, d in zip(frames_pts, lookat, each):
        px = project(pts, lookat=c, distance=d, **{k: kw[k] for k in ("azimuth", "elevation",
                     "fovy")}, width=W, height=H)
        fx = np.abs(px[:, 0] - W / 2) / (W / 2)             # fraction of the half-width
        fy = (px[:, 1] - H / 2) / (H / 2)
        edge = np.maximum(fx / fill, np.where(fy < 0, -fy / bottom, fy / fill))
        assert edge.max() <= 1 + 1e-9
        assert d == MIN_CAMERA_DISTANCE or abs(edge.max() - 1) < 1e-9


def test_chase_camera_keeps_ground_markers_above_the_legend_band():
    """The xyz case climbs to 8 m: every drone and the floor point under it stays in the
    picture and above the band the legend and caption cover."""
    fps, n, fovy = 30.0, 400, 45.0
    t = np.arange(n) / fps
    centre = np.stack([1 + 0.5 * t, 0.4 * t, 2 + 6 * np.minimum(t / t[-1], 1.0)], axis=1)
    ring = 1.5 * np.array([[0, 0, 0], [1, 0, 0], [-0.5, 0.87, 0], [-0.5, -0.87, 0]])
    pos = centre[:, None, :] + ring[None]
    path = camera_path(pos, pos, fps=fps, camera="chase", fovy=fovy, lag=1.2)
    for f in range(0, n, 7):
        ground = pos[f].copy()
        ground[:, 2] = 0.0
        px = project(np.vstack([pos[f], ground]), lookat=path.lookat[f],
                     distance=path.distance[f], azimuth=path.azimuth,
                     elevation=path.elevation, fovy=fovy, width=1280, height=720)
        assert np.all((px[:, 0] >= 0) & (px[:, 0] <= 1280)), f
        assert np.all((px[:, 1] >= BOTTOM_BAND * 720 - 1) & (px[:, 1] <= 720)), f
