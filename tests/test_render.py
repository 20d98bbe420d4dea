"""Off-screen video: frame sampling, the MP4 written, what the renderer leaves untouched."""

from __future__ import annotations

import math

import quadformation  # noqa: F401  (first: sets MUJOCO_GL before mujoco is imported)

import imageio.v2 as imageio
import mujoco
import numpy as np
import pytest

from quadformation import render
from quadformation.errors import RenderError
from quadformation.params import QuadrotorParams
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


@pytest.fixture(scope="module", params=["tracking", "overview"])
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
    ("camera", "top"), ("trail_stride", 0), ("crf", 52), ("crf", -1), ("shadows", "yes"),
    ("antialias_samples", -1), ("preset", "warp"),
])
def test_video_options_reject_bad_values(field, value):
    with pytest.raises(RenderError, match=field):
        VideoOptions(**{field: value})


def test_video_options_name_accepted_cameras():
    with pytest.raises(RenderError, match="'tracking', 'overview'"):
        VideoOptions(camera="top")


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
    assert np.all(over.distance * math.sin(math.radians(fovy) / 2)
                  >= np.linalg.norm(hi - lo) / 2)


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
    options = VideoOptions(**SMALL, camera="overview", trails=False, links=False)
    still = np.repeat(qpos[:1], len(qpos), axis=0)
    first, *_, last = iter_frames(scene, times, still, options=options)
    mean, frac = _changed(last, first)
    assert mean < 0.05 and frac < 0.0005
    first, *_, last = iter_frames(scene, times, qpos, options=options)
    mean, frac = _changed(last, first)
    assert mean > 0.2 and frac > 0.002


def test_trails_and_links_are_drawn(flight):
    scene, _, times, qpos = flight
    opts = dict(width=160, height=120, fps=5.0, camera="overview")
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
    options = VideoOptions(width=160, height=120, fps=15.0)
    reused = list(iter_frames(scene, times, qpos, options=options))
    monkeypatch.setattr(render, "_REUSE_TRAIL_GEOMS", False)
    fresh = list(iter_frames(scene, times, qpos, options=options))
    assert len(reused) == len(fresh) == 31
    for a, b in zip(reused, fresh):
        assert np.mean(np.any(a != b, axis=-1)) < 1e-3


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

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    path = tmp_path / "v.mp4"
    with pytest.raises(RenderError) as exc:
        render_video(scene, times, qpos, path, options=VideoOptions(**SMALL), progress=False)
    for hint in GL_HINTS + ("eglInitialize failed (simulated)",):
        assert hint in str(exc.value)
    assert list(tmp_path.iterdir()) == []  # neither the video nor a partial file
    with pytest.raises(RenderError, match="--no-video"):
        check_gl()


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
