"""Off-screen video: frame sampling, the MP4 written, what the renderer leaves untouched."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import quadformation  # noqa: F401  (first: sets MUJOCO_GL before mujoco is imported)

import imageio.v2 as imageio
import mujoco
import numpy as np
import pytest

from quadformation import render
from quadformation.rendering import decoration
from quadformation.errors import ParameterError, RenderError
from quadformation.config.vehicle import QuadrotorParams
from quadformation.plant import MujocoPlant, record_open_loop
from quadformation.render import (
    VideoOptions,
    camera_path,
    check_gl,
    frame_times,
    iter_frames,
    nearest_samples,
    render_video,
)
from quadformation.scene import build_scene

pytestmark = pytest.mark.render

PAPER_START = np.array([[1, 0, 2], [0.5, -1.4, 2], [0.1, 1.2, 2], [2.5, 0.2, 2]], float)
#: Lateral initial velocities, m/s: the group drifts apart, so the pictures must change.
START_VEL = np.array([[0.5, 0, 0], [0.3, -0.4, 0], [0.3, 0.5, 0], [0.8, 0.1, 0]], float)
LOG_RATE = 250.0  # Hz
T_END = 2.0  # s
SMALL = dict(width=320, height=240, fps=15.0)


def fly(scene, seconds: float = T_END):
    """Open loop: 5 % over hover thrust (climb), a yaw torque on follower 1."""
    params = scene.params
    plant = MujocoPlant(scene)
    plant.qvel[:, :3] = START_VEL
    thrust = np.full((scene.n_drones, 4), 1.05 * params.mass * params.gravity / 4)
    thrust[1] += 0.02 * np.array([1.0, -1.0, 1.0, -1.0])
    times, qpos = record_open_loop(plant, thrust, seconds, log_rate=LOG_RATE)
    return plant, times, qpos


@pytest.fixture(scope="module")
def flight():
    scene = build_scene(QuadrotorParams(), PAPER_START)
    plant, times, qpos = fly(scene)
    return scene, plant, times, qpos


def read_video(path):
    reader = imageio.get_reader(path, format="FFMPEG")
    try:
        meta = reader.get_meta_data()
        frames = np.array([f for f in reader])
    finally:
        reader.close()
    return meta, frames


@pytest.fixture(scope="module", params=["tracking", "overview", "composite"])
def small_video(request, flight, tmp_path_factory):
    scene, _, times, qpos = flight
    path = tmp_path_factory.mktemp("video") / f"{request.param}.mp4"
    options = VideoOptions(**SMALL, camera=request.param)
    info = render_video(scene, times, qpos, path, options=options, progress=False)
    meta, frames = read_video(path)
    return info, meta, frames, times


# --- pure parts -------------------------------------------------------------------------
@pytest.mark.parametrize("t_end, fps", [(2.0, 15.0), (1.99, 15.0), (0.0, 30.0), (1 / 3, 3.0),
                                        (10.0, 30.0), (0.7, 29.97)])
def test_frame_times_closed_form(t_end, fps):
    t = frame_times(t_end, fps)
    n = math.floor(t_end * fps + 1e-9 * fps) + 1
    assert len(t) == n
    np.testing.assert_allclose(t, np.arange(n) / fps, rtol=0, atol=1e-12)
    assert t[-1] <= t_end + 1e-9 < n / fps


def test_frame_times_rejects_bad_input():
    for t_end, fps in [(-1.0, 30.0), (1.0, 0.0), (1.0, float("nan"))]:
        with pytest.raises(RenderError):
            frame_times(t_end, fps)


def test_nearest_samples_is_the_nearest(rng):
    times = np.cumsum(rng.uniform(0.001, 0.02, size=400))
    query = rng.uniform(times[0] - 0.1, times[-1] + 0.1, size=300)
    got = nearest_samples(times, query)
    want = np.argmin(np.abs(times[None, :] - query[:, None]), axis=1)
    np.testing.assert_array_equal(got, want)
    assert np.all(nearest_samples(times[:1], query) == 0)


@pytest.mark.parametrize("field, value", [
    ("width", 0), ("width", -320), ("width", 321), ("height", 0), ("height", 2.5),
    ("fps", 0.0), ("fps", -30.0), ("fps", float("nan")), ("fps", float("inf")),
    ("camera", "sideways"), ("trail_stride", 0), ("crf", 52), ("crf", -1), ("shadows", "yes"),
    ("antialias_samples", -1), ("preset", "warp"), ("trail_seconds", -1.0),
    ("inset_size", 0.0), ("inset_size", 1.5), ("chase_lag", -0.1), ("hud", 1),
])
def test_video_options_reject_bad_values(field, value):
    with pytest.raises(ParameterError, match=rf"\[video\] {field}"):
        VideoOptions(**{field: value})


def test_video_options_name_accepted_cameras():
    with pytest.raises(ParameterError, match="'composite', 'chase', 'tracking', 'overview', 'top'"):
        VideoOptions(camera="sideways")


def test_video_options_are_the_scenario_schema():
    """[video] is VideoOptions itself: every field documented for the key table, and a
    scenario's video section is a VideoOptions that reaches the renderer unchanged."""
    import dataclasses

    from quadformation.scenario import SECTIONS, describe_schema, load_scenario

    assert SECTIONS["video"] is VideoOptions
    table = describe_schema()
    for f in dataclasses.fields(VideoOptions):
        assert {"unit", "doc", "kind"} <= set(f.metadata), f.name
        assert f"| `video.{f.name}` |" in table
    sc = load_scenario("x", ["video.camera=\"top\"", "video.trail_seconds=3"])
    assert isinstance(sc.video, VideoOptions)
    assert (sc.video.camera, sc.video.trail_seconds) == ("top", 3.0)


def test_too_large_size_names_render_size(flight, tmp_path):
    _, _, times, qpos = flight
    scene = build_scene(QuadrotorParams(), PAPER_START, render_size=(320, 240))
    path = tmp_path / "big.mp4"
    with pytest.raises(RenderError, match=r"render_size=\(640, 480\)"):
        render_video(scene, times, qpos, path, options=VideoOptions(width=640, height=480),
                     progress=False)
    assert not path.exists()


def test_bad_qpos_shape_is_refused(flight, tmp_path):
    scene, _, times, qpos = flight
    with pytest.raises(RenderError, match=r"\(T, N, 7\)"):
        render_video(scene, times, qpos[:, :3], tmp_path / "x.mp4", progress=False)


def test_tracking_camera_fits_the_group_and_does_not_jitter(rng):
    fps, n = 30.0, 300
    t = np.arange(n) / fps
    # Four drones spreading from 1 m to 6 m radius while the group flies along x, with
    # 2 cm of position noise (the jitter the camera must not show).
    directions = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
    radius = 1.0 + 5.0 * t / t[-1]
    centre = np.stack([2.0 * t, np.zeros(n), np.full(n, 2.0)], axis=1)
    pos = centre[:, None, :] + radius[:, None, None] * directions[None]
    pos = pos + rng.normal(scale=0.02, size=pos.shape)
    fovy = 45.0
    cam = camera_path(pos, pos, fps=fps, camera="tracking", fovy=fovy)
    centroid = pos.mean(axis=1)
    spread = np.linalg.norm(pos - centroid[:, None], axis=-1).max(axis=1)
    # Every drone inside the vertical field of view (sphere of the spread fits).
    assert np.all(cam.distance * math.sin(math.radians(fovy) / 2) >= 0.95 * spread)
    # Follows the group without lag: within 5 cm of the centroid.
    assert np.abs(cam.lookat - centroid).max() < 0.05
    # Smooth: the frame-to-frame jerk of the camera is far below that of the raw centroid.
    assert (np.abs(np.diff(cam.lookat, 2, axis=0)).max()
            < 0.1 * np.abs(np.diff(centroid, 2, axis=0)).max())
    over = camera_path(pos, pos, fps=fps, camera="overview", fovy=fovy)
    lo, hi = pos.reshape(-1, 3).min(0), pos.reshape(-1, 3).max(0)
    np.testing.assert_allclose(over.lookat, np.tile((lo + hi) / 2, (n, 1)))


def test_trail_stride_stays_within_budget():
    for n_frames in (10, 999, 1800, 100_000):
        s = render.trail_stride(n_frames, 4, 1)
        assert 4 * (n_frames // s + 1) <= render.TRAIL_SEGMENT_BUDGET + 4
    assert render.trail_stride(10, 4, 3) == 3


# --- rendering ----------------------------------------------------------------------------
def test_check_gl():
    assert check_gl() is None


def test_small_video_frames_and_format(small_video):
    info, meta, frames, times = small_video
    n = len(frame_times(float(times[-1]), SMALL["fps"]))
    assert info.frames == n == len(frames) == 31
    assert frames.shape[1:] == (SMALL["height"], SMALL["width"], 3)
    assert (info.width, info.height) == meta["size"] == (SMALL["width"], SMALL["height"])
    assert meta["codec"] == "h264"
    assert meta["pix_fmt"].startswith("yuv420p")
    assert meta["fps"] == pytest.approx(SMALL["fps"])
    assert info.seconds_wall > 0


def _changed(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Mean absolute difference (0-255) and fraction of pixels changed by > 30 levels."""
    d = np.abs(a.astype(float) - b.astype(float))
    return float(d.mean()), float((d.max(axis=-1) > 30).mean())


def test_small_video_is_a_picture_that_moves(small_video):
    _, _, frames, _ = small_video
    f = frames.astype(float)
    assert f.reshape(len(f), -1).std(axis=1).min() > 10  # floor, sky and drones (blank: 0)
    # The drones flew 1-2 m apart and climbed ~0.5 m: measured 16 (tracking) and 1.3
    # (overview, small drones in a wide view) against 0.01 for drones that stand still.
    mean, frac = _changed(frames[-1], frames[0])
    assert mean > 0.5 and frac > 0.005
    mean, frac = _changed(frames[len(f) // 2], frames[0])
    assert mean > 0.25 and frac > 0.002


def test_drones_are_drawn_where_logged(flight):
    """Fixed camera, no trails or links: only the drones can change the picture.

    The same log held still at its first sample is the negative control.
    """
    scene, _, times, qpos = flight
    options = VideoOptions(**SMALL, camera="overview", trails=False, links=False,
                           hud=False)
    still = np.repeat(qpos[:1], len(qpos), axis=0)
    first, *_, last = iter_frames(scene, times, still, options=options)
    mean, frac = _changed(last, first)
    assert mean < 0.05 and frac < 0.0005
    first, *_, last = iter_frames(scene, times, qpos, options=options)
    mean, frac = _changed(last, first)
    assert mean > 0.2 and frac > 0.002


def test_trails_and_links_are_drawn(flight):
    scene, _, times, qpos = flight
    # no HUD: at 160x120 its (near-opaque) panel covers most of the picture
    opts = dict(width=160, height=120, fps=5.0, camera="overview", hud=False)
    last_with = list(iter_frames(scene, times, qpos, options=VideoOptions(**opts)))[-1]
    last_without = list(iter_frames(scene, times, qpos,
                                    options=VideoOptions(**opts, trails=False,
                                                         links=False)))[-1]
    changed = np.any(last_with != last_without, axis=-1)
    assert changed.mean() > 0.003  # lines across the picture, not noise
    # The changed pixels carry the drones' colours: the leader's red is among them.
    px = last_with[changed].astype(int)
    reddish = (px[:, 0] > px[:, 1] + 60) & (px[:, 0] > px[:, 2] + 60)
    assert reddish.sum() >= 5


def test_reused_trail_geoms_draw_the_same_frames(flight, monkeypatch):
    """Finished trail segments kept in the geom buffer give the frames that writing every
    segment again gives (the buffer past the model's geoms survives update_scene)."""
    scene, _, times, qpos = flight
    options = VideoOptions(width=160, height=120, fps=15.0, camera="overview",
                           trail_seconds=0.0, trail_fade=False)
    reused = list(iter_frames(scene, times, qpos, options=options))
    monkeypatch.setattr(decoration, "_REUSE_TRAIL_GEOMS", False)
    fresh = list(iter_frames(scene, times, qpos, options=options))
    assert len(reused) == len(fresh) == 31
    for a, b in zip(reused, fresh):
        assert np.mean(np.any(a != b, axis=-1)) < 1e-3


def test_a_renderer_collected_unclosed_leaves_the_others_frames_intact(flight):
    """A frame renderer dropped without close() while another one's OpenGL context is
    current (an environment nobody closed, collected by the garbage collector) frees its own
    GL objects only: MuJoCo deletes a render context's framebuffer and fonts by name in the
    current context, and every context's framebuffer is number 1."""
    import gc

    from quadformation.rendering import FrameRenderer

    scene, _, times, qpos = flight
    options = VideoOptions(width=160, height=120, fps=15.0, camera="overview")
    kept, dropped = FrameRenderer(), FrameRenderer()
    half = len(times) // 2
    before = kept.frame(scene, times[:half], qpos[:half], options=options)
    dropped.frame(scene, times, qpos, options=options)
    kept.frame(scene, times[:half], qpos[:half], options=options)  # its context current
    del dropped
    gc.collect()
    after = kept.frame(scene, times, qpos, options=options)
    fresh = FrameRenderer()
    try:
        assert np.array_equal(after, fresh.frame(scene, times, qpos, options=options))
        assert not np.array_equal(after, before)
        assert np.array_equal(before, kept.frame(scene, times[:half], qpos[:half],
                                                 options=options))
    finally:
        fresh.close()
        kept.close()


def test_frames_do_not_depend_on_what_the_geom_buffer_held(flight):
    """A scene's geom buffer is not cleared when MuJoCo allocates it and mjv_initGeom
    leaves some fields as they were: the decorations (trails, links, markers, guides, wind
    arrow) set every field, so a frame drawn over a buffer full of garbage is the frame."""
    from quadformation.rendering import FrameRenderer

    scene, _, times, qpos = flight
    options = VideoOptions(width=160, height=120, fps=15.0, camera="composite",
                           trail_seconds=0.5, trail_fade=True)
    renderer = FrameRenderer()
    try:
        clean = renderer.frame(scene, times, qpos, options=options)
        for scn in renderer._painter._scenes[1]:  # every view's scene, every geom
            for i in range(scn.maxgeom):
                g = scn.geoms[i]
                g.camdist, g.category, g.objtype, g.objid = 77.0, 7, 5, 3
                g.segid, g.transparent = 9, 1
        assert np.array_equal(renderer.frame(scene, times, qpos, options=options), clean)
    finally:
        renderer.close()


def test_default_size_renders(flight, tmp_path):
    scene, _, times, qpos = flight
    keep = times <= 0.3 + 1e-9
    info = render_video(scene, times[keep], qpos[keep], tmp_path / "hd.mp4",
                        options=VideoOptions(fps=10.0), progress=False)
    meta, frames = read_video(info.path)
    assert info.frames == len(frames) == 4
    assert frames.shape[1:] == (720, 1280, 3) and meta["size"] == (1280, 720)
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    # not blank: a varied picture, and the red leader's hull is in every frame
    assert frames.reshape(4, -1).std(axis=1).min() > 8
    f = frames.astype(int)
    red = (f[..., 0] > 150) & (f[..., 1] < 90) & (f[..., 2] < 90)
    assert red.reshape(4, -1).sum(axis=1).min() > 30


def _arrays(obj) -> dict[str, np.ndarray]:
    out = {}
    for name in dir(obj):
        if name.startswith("_"):
            continue
        try:
            value = getattr(obj, name)
        except Exception:
            continue
        if isinstance(value, np.ndarray):
            out[name] = value.copy()
    return out


def test_render_leaves_model_and_plant_data_untouched(flight, tmp_path, capsys):
    scene, plant, times, qpos = flight
    model = scene.model
    model_before = _arrays(model)
    opt_before = _arrays(model.opt)
    scalars_before = (model.opt.timestep, model.opt.integrator, model.vis.quality.offsamples,
                      model.vis.quality.shadowsize, model.vis.global_.offwidth,
                      model.vis.global_.offheight)
    data_before = _arrays(plant.data)
    time_before = plant.data.time
    qpos_log = qpos.copy()
    # Shadows and multisampling change render settings: they must land on a copy only.
    render_video(scene, times[:60], qpos[:60], tmp_path / "v.mp4",
                 options=VideoOptions(width=160, height=120, fps=30.0, shadows=True,
                                      antialias_samples=2), progress=True)
    assert "video v.mp4" in capsys.readouterr().err  # the progress bar, on stderr
    for name, arr in _arrays(model).items():
        np.testing.assert_array_equal(arr, model_before[name], err_msg=f"model.{name}")
    for name, arr in _arrays(model.opt).items():
        np.testing.assert_array_equal(arr, opt_before[name], err_msg=f"model.opt.{name}")
    assert (model.opt.timestep, model.opt.integrator, model.vis.quality.offsamples,
            model.vis.quality.shadowsize, model.vis.global_.offwidth,
            model.vis.global_.offheight) == scalars_before
    data_after = _arrays(plant.data)
    assert data_after.keys() == data_before.keys()
    for name, arr in data_after.items():
        assert arr.tobytes() == data_before[name].tobytes(), f"plant.data.{name} changed"
    assert plant.data.time == time_before
    np.testing.assert_array_equal(qpos, qpos_log)


GL_HINTS = ("MUJOCO_GL=", "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri",
            "MUJOCO_GL=osmesa", "--no-video")


def test_gl_failure_says_what_to_do(flight, tmp_path, monkeypatch):
    scene, _, times, qpos = flight

    def no_gl(*args, **kwargs):
        raise RuntimeError("eglInitialize failed (simulated)")

    monkeypatch.setattr(mujoco, "GLContext", no_gl)
    path = tmp_path / "v.mp4"
    with pytest.raises(RenderError) as exc:
        render_video(scene, times, qpos, path, options=VideoOptions(**SMALL), progress=False)
    for hint in GL_HINTS + ("eglInitialize failed (simulated)",):
        assert hint in str(exc.value)
    assert list(tmp_path.iterdir()) == []  # neither the video nor a partial file
    with pytest.raises(RenderError, match="--no-video"):
        check_gl()


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_a_folder_that_takes_no_file_is_named_before_ffmpeg_starts(flight, capfd):
    """/proc exists but takes no new file (for root too): the error names the video and
    the system's reason, instead of ffmpeg's own lines and a broken pipe."""
    from quadformation.errors import OutputError

    scene, _, times, qpos = flight
    with pytest.raises(OutputError, match=r"^cannot write the video /proc/qf-test\.mp4: "):
        render_video(scene, times, qpos, Path("/proc/qf-test.mp4"),
                     options=VideoOptions(**SMALL), progress=False)
    assert "ffmpeg" not in capfd.readouterr().err.lower()


def test_failure_mid_video_leaves_no_file(flight, tmp_path, monkeypatch):
    scene, _, times, qpos = flight
    calls = {"n": 0}
    update = mujoco.mjv_updateScene

    class Boom(Exception):
        pass

    def failing_update(*args):
        calls["n"] += 1
        if calls["n"] > 5:
            raise Boom("simulated failure in frame 6")
        return update(*args)

    monkeypatch.setattr(mujoco, "mjv_updateScene", failing_update)
    path = tmp_path / "v.mp4"
    with pytest.raises(Boom):
        render_video(scene, times, qpos, path, options=VideoOptions(**SMALL), progress=False)
    assert calls["n"] == 6
    assert list(tmp_path.iterdir()) == []


def test_crf_reaches_the_encoder(flight, tmp_path):
    scene, _, times, qpos = flight
    keep = times <= 1.0 + 1e-9
    sizes = {}
    for crf in (15, 35):
        info = render_video(scene, times[keep], qpos[keep], tmp_path / f"crf{crf}.mp4",
                            options=VideoOptions(**SMALL, crf=crf), progress=False)
        sizes[crf] = info.path.stat().st_size
    assert sizes[35] < 0.5 * sizes[15]  # measured ~0.13


# --- cameras, HUD numbers and guides: closed forms ------------------------------------------
def _mujoco_camera(azimuth, elevation, distance, lookat):
    """MuJoCo's own free-camera pose and frustum (the independent model of the projection)."""
    model = mujoco.MjModel.from_xml_string("<mujoco/>")
    data = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.azimuth, cam.elevation, cam.distance = azimuth, elevation, distance
    cam.lookat[:] = lookat
    scn = mujoco.MjvScene(model, maxgeom=10)
    mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), None, cam,
                           mujoco.mjtCatBit.mjCAT_ALL, scn)
    c = scn.camera[0]
    return (np.array(c.pos), np.array(c.forward), np.array(c.up),
            (c.frustum_top - c.frustum_bottom) / 2 / c.frustum_near)


@pytest.mark.parametrize("camera", ["overview", "top"])
def test_fixed_cameras_fit_the_whole_flight(rng, camera):
    """Every logged position projects inside the picture, and the fit is tight: the
    extreme point sits at FIT_FILL of the half-width or half-height (MuJoCo's camera)."""
    pos = rng.normal(size=(200, 4, 3)) * np.array([6.0, 2.0, 1.0]) + np.array([4, 3, 3.0])
    aspect, fovy = 16 / 9, 45.0
    path = camera_path(pos[::10], pos, fps=30.0, camera=camera, fovy=fovy, aspect=aspect)
    cam_pos, fwd, up, tan_v = _mujoco_camera(path.azimuth, path.elevation,
                                             float(path.distance[0]), path.lookat[0])
    right = np.cross(fwd, up)

    def fill(points):
        rel = points.reshape(-1, 3) - cam_pos
        depth = rel @ fwd
        assert depth.min() > 0
        u = np.abs(rel @ right) / depth / (tan_v * aspect)
        v = np.abs(rel @ up) / depth / tan_v
        return max(u.max(), v.max())

    assert fill(pos) <= render.FIT_FILL * 1.005
    # the bounding box's corners are what is fitted: the outermost one lands on the fill
    lo, hi = pos.reshape(-1, 3).min(0), pos.reshape(-1, 3).max(0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    assert fill(corners) == pytest.approx(render.FIT_FILL, rel=5e-3)


def test_chase_camera_lags_like_a_first_order_filter():
    fps, tau = 30.0, 1.2
    t = np.arange(300) / fps
    x = np.where(t >= 1.0, 1.0, 0.0)  # a 1 m step at t = 1 s
    got = render._lag(x, fps, tau)
    k = t >= 1.0
    # exact for a sampled step: 1 - exp(-(n + 1) / (fps tau)) after n frames of the step
    n = np.arange(k.sum())
    np.testing.assert_allclose(got[k], 1 - np.exp(-(n + 1) / (fps * tau)), atol=1e-12)
    assert np.all(got[~k] == 0)
    # and the chase camera trails the group: behind it while it moves, caught up at rest
    pos = np.zeros((300, 2, 3))
    pos[:, 0, 0] = np.clip(t - 2, 0, 4)  # 1 m/s from t = 2 s to 6 s, then hover
    pos[:, 1] = pos[:, 0] + [0, 1.5, 0]
    cam = camera_path(pos, pos, fps=fps, camera="chase", fovy=45.0, lag=tau)
    centroid = pos.mean(axis=1)
    assert centroid[150, 0] - cam.lookat[150, 0] > 0.8  # ~tau * v behind at t = 5 s
    assert abs(centroid[-1, 0] - cam.lookat[-1, 0]) < 0.05


def test_formation_errors_closed_form():
    from quadformation.formation import polygon_offsets

    radius, n = 1.5, 4
    d = 2 * radius * math.sin(math.pi / n)
    leader = np.array([1.0, 2.0, 3.0])
    exact = np.vstack([leader, leader + polygon_offsets(radius, n, phase=0.3)])
    pos = np.stack([exact, exact.copy()])
    pos[1, 1] = leader + 1.1 * (pos[1, 1] - leader)  # follower 1 pushed out by 10 %
    r_err, n_err = render.formation_errors(pos, radius, d)
    assert r_err[0] == pytest.approx(0, abs=1e-12) and n_err[0] == pytest.approx(0, abs=1e-12)
    assert r_err[1] == pytest.approx(0.15)
    # its neighbours now sit at |1.1 a - b| with a, b adjacent vertices
    a, b = exact[2] - leader, exact[3] - leader
    moved = 1.1 * (exact[1] - leader)
    want = max(abs(np.linalg.norm(moved - a) - d), abs(np.linalg.norm(moved - exact[4] + leader) - d))
    assert n_err[1] == pytest.approx(want)
    one = render.formation_errors(pos[:, :2], radius, d)
    assert np.isnan(one[1]).all() and one[0][0] == pytest.approx(0, abs=1e-12)


def test_target_polygon_recovers_a_rotated_polygon(rng):
    from quadformation.formation import polygon_offsets

    for n in (1, 3, 5):
        phase = rng.uniform(-np.pi, np.pi)
        leader = rng.normal(size=3)
        followers = leader + polygon_offsets(2.0, n, phase=phase)
        pos = np.vstack([leader, followers[rng.permutation(n)]])
        poly = render.target_polygon(pos, 2.0)
        # the same vertex set (order aside)
        dist = np.linalg.norm(poly[:, None, :2] - followers[None, :, :2], axis=-1)
        assert dist.min(axis=1).max() < 1e-9


def test_hud_numbers_and_wind_field():
    times = np.arange(0, 2.0001, 0.01)
    qpos = np.zeros((len(times), 2, 7))
    qpos[..., 3] = 1
    qpos[:, 0, 0] = 0.5 * times  # the leader flies at 0.5 m/s along x ...
    qpos[:, 0, 2] = 2.0 + 0.25 * times  # ... and climbs at 0.25 m/s
    qpos[:, 1, :3] = qpos[:, 0, :3] + [0, 1.6, 0]
    t_frames = frame_times(times[-1], 10.0)
    samples = nearest_samples(times, t_frames)
    ann = render.Annotation(title="x", radius=1.5, neighbour_distance=math.nan,
                            status="completed")
    hud = render.hud_frames(times, qpos, samples, t_frames, ann)
    np.testing.assert_allclose(hud.leader_speed, math.hypot(0.5, 0.25), rtol=1e-9)
    np.testing.assert_allclose(hud.altitude, 2.0 + 0.25 * t_frames, atol=1e-12)
    np.testing.assert_allclose(hud.radius_error, 0.1, atol=1e-12)
    labels, values = render.hud_text(hud, 10, ann)
    assert "wind" not in labels and "neighbour" not in labels
    assert "1.00 s" in values and "0.56 m/s" in values and "10.0 cm" in values
    wind = np.zeros((len(times), 2, 3))
    wind[:, 1] = [3.0, 4.0, 0.0]
    hud = render.hud_frames(times, qpos, samples, t_frames,
                            dataclasses.replace(ann, wind=wind))
    labels, values = render.hud_text(hud, 3, dataclasses.replace(ann, wind=wind))
    assert "wind" in labels and "5.00 m/s" in values


def test_font_scale_follows_the_height():
    assert render.font_scale(720) == 150
    assert render.font_scale(1080) == 250 or render.font_scale(1080) == 200
    assert render.font_scale(240) == 50 and render.font_scale(4320) == 300


# --- what a researcher sees -----------------------------------------------------------------
HUD_BOX = (slice(0, 230), slice(0, 360))  # rows, cols of the HUD at 1280x720
LEGEND_BOX = (slice(680, 720), slice(0, 500))
INSET_BOX = (slice(10, 310), slice(970, 1270))


def test_hud_legend_and_inset_survive_h264_at_720p(flight, tmp_path):
    """Decoded from the MP4: the HUD box holds text (many bright strokes on its dark
    background), the legend the drones' colours, the inset a picture; with hud, legend and
    the composite layout off the same regions hold none of it (the negative control)."""
    scene, _, times, qpos = flight
    keep = times <= 0.5 + 1e-9
    ann = render.Annotation(title="paper-x", case="Section 6.1: leader along x",
                            names=tuple(scene.names), radius=1.5,
                            neighbour_distance=2 * 1.5 * math.sin(math.pi / 3),
                            status="completed")
    out = {}
    for label, opts in (("on", VideoOptions(fps=10.0)),
                        ("off", VideoOptions(fps=10.0, camera="chase", hud=False,
                                             legend=False))):
        info = render_video(scene, times[keep], qpos[keep], tmp_path / f"{label}.mp4",
                            options=opts, annotation=ann, progress=False)
        _, frames = read_video(info.path)
        out[label] = frames[-1]
    imageio.imwrite(tmp_path / "hud_frame.png", out["on"])
    on, off = out["on"].astype(int), out["off"].astype(int)
    hud_on, hud_off = on[HUD_BOX], off[HUD_BOX]
    bright = lambda img: (img.min(axis=-1) > 200).mean()  # noqa: E731  white text
    dark = lambda img: (img.max(axis=-1) < 110).mean()  # noqa: E731  the overlay's backing
    # measured at 720p, crf 23: 2.6 % white strokes, 58 % dark backing, 3.2 % strong edges
    # (0.01 %, 0 %, 0 % without the HUD)
    grad = lambda img: (np.abs(np.diff(img.mean(axis=-1), axis=1)) > 80).mean()  # noqa: E731
    assert bright(hud_on) > 0.015 and dark(hud_on) > 0.3 and grad(hud_on) > 0.015
    assert dark(hud_off) < 0.05 and grad(hud_off) < 0.005
    # legend: the leader's red and the first follower's blue as label backgrounds
    leg = on[LEGEND_BOX]
    red = (leg[..., 0] > 170) & (leg[..., 1] < 80) & (leg[..., 2] < 80)
    blue = (leg[..., 2] > 170) & (leg[..., 0] < 60)
    assert red.mean() > 0.05 and blue.mean() > 0.05
    off_leg = off[LEGEND_BOX]
    assert (((off_leg[..., 0] > 170) & (off_leg[..., 1] < 80)).mean()) < 0.01
    # inset: framed by a white border, and not the chase view's picture
    assert np.abs(on[INSET_BOX] - off[INSET_BOX]).mean() > 10


def test_drop_lines_and_markers_reach_the_floor(flight):
    """Top view, nothing else drawn: the drop-line markers add the drones' colours on the
    floor below each drone; without them the floor there is grey."""
    scene, _, times, qpos = flight
    base = dict(width=320, height=240, fps=5.0, camera="top", trails=False, links=False,
                hud=False, legend=False, target_circle=False)
    keep = times <= 0.2 + 1e-9
    with_drop = list(iter_frames(scene, times[keep], qpos[keep],
                                 options=VideoOptions(**base)))[-1]
    without = list(iter_frames(scene, times[keep], qpos[keep],
                               options=VideoOptions(**base, drop_lines=False)))[-1]
    changed = np.any(with_drop != without, axis=-1)
    assert changed.mean() > 0.001


def _save_run(tmp_path, flight):
    """A run folder as `quadformation run` writes it (SimResult.save: trajectory.npz and
    scenario.toml), holding the open-loop flight's motion."""
    from quadformation.results import SimResult
    from quadformation.scenario import load_scenario

    _, _, times, qpos = flight
    sc = load_scenario("x", ["video.width=320", "video.height=240", "video.fps=10"])
    T, n = qpos.shape[:2]
    ref = np.zeros((T, n, 12))
    ref[:, 0, [6, 8, 10]] = qpos[:, 0, :3]
    z4 = np.zeros((T, n, 4))
    res = SimResult(scenario=sc, t=times, state=np.zeros((T, n, 12)), qpos=qpos,
                    qvel=np.zeros((T, n, 6)), ref=ref, u=z4, thrust=z4, rotor_speed=z4,
                    rotor_speed_cmd=z4, saturated=z4.astype(bool),
                    law_log=np.zeros((T, n, 9)), status="completed", message="",
                    wall_time_s=0.0,
                    drone_names=("leader", "follower1", "follower2", "follower3"))
    return res.save(tmp_path / "run")


def test_render_saved_run_without_flying(flight, tmp_path):
    import subprocess
    import sys

    run = _save_run(tmp_path, flight)
    code = ("import sys; from quadformation.render import render_saved_run; "
            f"info = render_saved_run({str(run)!r}, camera='top', progress=False); "
            "print(info.frames, info.path.name); "
            "print('quadformation.sim' in sys.modules, 'quadformation.loop' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    frames, name, sim, loop = out.stdout.split()
    assert (frames, name, sim, loop) == ("21", "x-top.mp4", "False", "False")
    _, video = read_video(run / "x-top.mp4")
    assert video.shape == (21, 240, 320, 3)


def test_cli_render_and_its_errors(flight, tmp_path, capsys):
    from quadformation import cli

    run = _save_run(tmp_path, flight)
    out = tmp_path / "again.mp4"
    assert cli.main(["render", str(run), "--out", str(out), "--no-progress"]) == 0
    _, video = read_video(out)
    assert video.shape == (21, 240, 320, 3)
    assert "again.mp4" in capsys.readouterr().out
    assert cli.main(["render", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert "trajectory.npz" in err and "nowhere is not a saved run: no such folder" in err
    (tmp_path / "empty").mkdir()
    assert cli.main(["render", str(tmp_path / "empty")]) == 2
    assert "trajectory.npz is missing" in capsys.readouterr().err
    assert cli.main(["render", str(run), "--camera", "sideways", "--no-progress"]) == 2
    assert "'composite', 'chase'" in capsys.readouterr().err
    (tmp_path / "afile").write_text("")      # --out inside a file: one line, exit 2
    assert cli.main(["render", str(run), "--out", str(tmp_path / "afile" / "x.mp4"),
                     "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "afile exists and is not a folder; choose another with --out" in err
    assert "Traceback" not in err


def test_trails_keep_the_last_seconds_and_fade(flight):
    """At frame f a trail of T s at fps frames/s and stride s holds the segments between
    trail points from ceil((f - T fps) / s) to f // s, oldest faintest, newest opaque."""
    scene, _, times, qpos = flight
    fps, stride = 15.0, 1
    options = VideoOptions(width=160, height=120, fps=fps, trail_seconds=1.0, links=False,
                           drop_lines=False, path_ahead=0.0, target_circle=False)
    t_frames = frame_times(float(times[-1]), fps)
    pos = qpos[nearest_samples(times, t_frames), :, :3]
    deco = render._Decoration(pos, t_frames, stride, render.hull_colours(scene), options,
                              render.Annotation(radius=1.5), times)
    scn = mujoco.MjvScene(scene.model, maxgeom=2000)
    for frame, want in ((30, 15), (10, 10), (0, 0)):
        scn.ngeom = 0
        deco.add(scn, frame)
        # every segment of every drone has non-zero length here (the drones drift)
        assert scn.ngeom == scene.n_drones * want
        if want:
            alpha = np.array([scn.geoms[k].rgba[3] for k in range(scn.ngeom)])
            leader = alpha[::scene.n_drones]  # segments are written oldest first
            assert np.all(np.diff(leader) > 0)
            assert leader[-1] == pytest.approx(1 - (1 - render.TRAIL_MIN_ALPHA) / want,
                                               rel=1e-6)
    full = render._Decoration(pos, t_frames, stride, render.hull_colours(scene),
                              dataclasses.replace(options, trail_seconds=0.0,
                                                  trail_fade=False),
                              render.Annotation(radius=1.5), times)
    scn.ngeom = 0
    full.add(scn, 30)
    assert scn.ngeom == scene.n_drones * 30
