"""Frames per second of quadformation.render at 1280x720, configurations side by side.

Run from the repository root::

    python benchmarks/bench_render.py [--seconds 8] [--fps 30] [--repeats 2] [--quick]

A 4-drone scene (the paper's start positions) flies open loop for ``--seconds`` s (hover
thrust plus a little, one drone yawing, lateral initial velocities) and is rendered at
1280x720, ``--fps`` frames per simulated second, in each configuration below. "render" rows
draw frames to numpy only (``iter_frames``); "total" rows also encode the H.264 MP4
(``render_video``). Each row includes creating the OpenGL context (~0.1-1 s). Repeats are
interleaved (A B C ... A B C) so that load from other processes spreads over all rows; the
table gives the median. "plain" is the look before the HUD (tracking camera, full opaque
trails and links, nothing else); "default" is today's default: the composite layout (chase
view and top-down inset map), HUD, legend, drop-lines with ground markers, the leader's
path ahead, the target circle and fading 8 s trails. The target is >= 15 frames/s for the
default, total. ``--quick`` keeps the plain and default rows only.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import os
import platform
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import quadformation  # noqa: E402,F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from quadformation import render  # noqa: E402
from quadformation.rendering import canvas  # noqa: E402
from quadformation.config.vehicle import QuadrotorParams  # noqa: E402
from quadformation.plant import MujocoPlant, record_open_loop  # noqa: E402
from quadformation.render import VideoOptions, iter_frames, render_video  # noqa: E402
from quadformation.scene import build_scene  # noqa: E402

#: The paper's initial positions, m (leader first).
START = np.array([[1.0, 0.0, 2.0], [0.5, -1.4, 2.0], [0.1, 1.2, 2.0], [2.5, 0.2, 2.0]])
#: Initial lateral velocities, m/s, so that the formation spreads and the camera works.
START_VEL = np.array([[0.5, 0.0, 0.0], [0.3, -0.4, 0.0], [0.3, 0.5, 0.0], [0.8, 0.1, 0.0]])
LOG_RATE = 250.0  # Hz


def fly(seconds: float):
    """Open-loop flight: (times (T,), qpos (T, 4, 7)) and the scene."""
    params = QuadrotorParams()
    scene = build_scene(params, START)
    plant = MujocoPlant(scene)
    plant.qvel[:, :3] = START_VEL
    thrust = np.full((4, 4), 1.03 * params.mass * params.gravity / 4)
    thrust[1] += 0.02 * np.array([1.0, -1.0, 1.0, -1.0])  # yaw torque on follower 1
    times, qpos = record_open_loop(plant, thrust, seconds, log_rate=LOG_RATE)
    return scene, times, qpos


@contextlib.contextmanager
def fine_floor_grid(scene):
    """Render the floor with a 0.1 m render grid (MuJoCo's usual plane spacing): the
    scene's floor spacing set to 0.1 m and the renderer's coarsening off, for this block."""
    saved_cells = canvas.PLANE_RENDER_CELLS
    floors = np.flatnonzero(scene.model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
    saved_size = scene.model.geom_size[floors, 2].copy()
    canvas.PLANE_RENDER_CELLS = 10**9
    scene.model.geom_size[floors, 2] = 0.1
    try:
        yield
    finally:
        canvas.PLANE_RENDER_CELLS = saved_cells
        scene.model.geom_size[floors, 2] = saved_size


def cpu_seconds() -> float:
    """CPU time of this process (all threads, llvmpipe's too) and its waited-for children
    (ffmpeg), s: a cost that does not depend on what else runs on the machine."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def gl_renderer_name() -> str:
    try:
        from OpenGL import GL

        model = mujoco.MjModel.from_xml_string("<mujoco/>")
        with mujoco.Renderer(model, 16, 16) as r:
            r.render()  # makes the context current
            return GL.glGetString(GL.GL_RENDERER).decode()
    except Exception as err:  # informational only
        return f"unknown ({type(err).__name__})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0, help="simulated seconds per row")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="plain and default rows only")
    args = ap.parse_args()

    scene, times, qpos = fly(args.seconds)
    names = tuple(scene.names)
    annotation = render.Annotation(title="bench", case="open-loop drift, 4 drones",
                                   names=names, radius=1.5,
                                   neighbour_distance=2 * 1.5 * np.sin(np.pi / 3),
                                   status="completed", leader_ref=qpos[:, 0, :3].copy())
    base = dict(width=1280, height=720, fps=args.fps)
    plain = VideoOptions(**base, camera="tracking", hud=False, legend=False,
                         drop_lines=False, path_ahead=0.0, target_circle=False,
                         trail_seconds=0.0, trail_fade=False)
    d = VideoOptions(**base)
    rows = [  # label, mode, options, context
        ("plain (before the HUD)", "total", plain, None),
        ("default: composite + HUD + drop-lines", "total", d, None),
        ("plain (before the HUD)", "render", plain, None),
        ("default: composite + HUD + drop-lines", "render", d, None),
    ]
    if not args.quick:
        rows += [
            ("default, chase only (no inset)", "render",
             VideoOptions(**base, camera="chase"), None),
            ("default, HUD and legend off", "render",
             VideoOptions(**base, hud=False, legend=False), None),
            ("default + shadows", "total", VideoOptions(**base, shadows=True), None),
            ("default + MSAA 4 samples", "render",
             VideoOptions(**base, antialias_samples=4), None),
            ("plain, floor render grid 0.1 m", "render", plain, fine_floor_grid),
            ("default, x264 preset medium", "total", VideoOptions(**base, preset="medium"),
             None),
        ]
    fps = {i: [] for i in range(len(rows))}
    cpu = {i: [] for i in range(len(rows))}  # CPU ms/frame: this process + ffmpeg
    n_frames = len(render.frame_times(float(times[-1]), args.fps))
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for i, (label, mode, opts, ctx) in enumerate(rows):
                with (ctx(scene) if ctx else contextlib.nullcontext()):
                    c0 = cpu_seconds()
                    t0 = time.perf_counter()
                    if mode == "total":
                        info = render_video(scene, times, qpos, Path(tmp) / f"{i}.mp4",
                                            options=opts, annotation=annotation,
                                            progress=False)
                        n, dt = info.frames, info.seconds_wall
                    else:
                        n = sum(1 for _ in iter_frames(scene, times, qpos, options=opts,
                                                       annotation=annotation))
                        dt = time.perf_counter() - t0
                fps[i].append(n / dt)
                cpu[i].append(1000 * (cpu_seconds() - c0) / n)
                print(f"  [{rep + 1}/{args.repeats}] {label:40s} {mode:6s} {n / dt:6.1f} fps",
                      file=sys.stderr, flush=True)
    load1 = os.getloadavg()

    stamp = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
    print(f"\nquadformation render benchmark, {stamp}")
    print(f"machine : {platform.platform()}, {platform.machine()}, {os.cpu_count()} CPUs "
          f"({len(os.sched_getaffinity(0))} usable)")
    print(f"python {platform.python_version()}, mujoco {mujoco.__version__}, "
          f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}, GL renderer: {gl_renderer_name()}")
    print(f"load average before/after: {load0[0]:.2f} / {load1[0]:.2f} "
          "(other processes share the CPU if this exceeds ~0.5)")
    print(f"video   : 1280x720, {args.fps:g} fps, {n_frames} frames ({args.seconds:g} s), "
          f"4 drones; median of {args.repeats} interleaved runs\n")
    print("frames/s and ms/frame are wall clock; CPU ms/frame sums all cores (render threads "
          "and ffmpeg),\nso it does not depend on other load; frames/s <= "
          f"{len(os.sched_getaffinity(0))} cores x 1000 / CPU ms.\n")
    print(f"| {'configuration':40s} | {'mode':6s} | {'frames/s':>8s} | {'ms/frame':>8s} |"
          f" {'range fps':>11s} | {'CPU ms/frame':>12s} |")
    print(f"|{'-' * 42}|{'-' * 8}|{'-' * 10}|{'-' * 10}|{'-' * 13}|{'-' * 14}|")
    for i, (label, mode, _, _) in enumerate(rows):
        med = statistics.median(fps[i])
        rng = f"{min(fps[i]):.1f}-{max(fps[i]):.1f}"
        print(f"| {label:40s} | {mode:6s} | {med:8.1f} | {1000 / med:8.1f} | {rng:>11s} |"
              f" {statistics.median(cpu[i]):12.1f} |")
    med_plain, med_default = statistics.median(fps[0]), statistics.median(fps[1])
    verdict = "meets" if med_default >= 15 else "MISSES"
    print(f"\ndefault total {med_default:.1f} frames/s ({med_plain:.1f} plain) {verdict} the "
          "15 frames/s target")


if __name__ == "__main__":
    main()
