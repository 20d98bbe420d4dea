"""Where a batched world's time goes: MuJoCo, the control update, the rest, per step.

    python benchmarks/bench_batch_steps.py [--worlds 25] [--duration 35] [--repeat 3]

One process, one core, ``--worlds`` x-case samples (each its own mass, as in
``bench_sweep.py``) flown as worlds of one MuJoCo model with the batch settings, and side by
side in the same run:

(a) bare ``mj_step`` of the same batched scene (the drones' weights balanced, small random
    velocities), with the linear friction taken implicitly and explicitly (``sim.damping``),
    MuJoCo's stage timers off as in every flight (``quadformation.mjc.untimed``), and once
    with them on (``mujoco.mj_step``'s default, the floor of the figures before 2026-12-25);
(b) the whole control update of one 4-drone world (``loop.control_step``: states, checks,
    references, memberships, PDC, mixer, motors, aerodynamic wrench, logging) run alone in a
    compiled loop over a flight's rows;
(c) the batched flight itself (``batch.simulate_batch``, in reused buffers as a sweep
    worker flies it, keeping the log arrays the metrics read; and, alternated with it,
    keeping every log array): its loop, and its set-up (gains designed afresh, tables,
    scene) and the metrics, per sample (the scenario files' loading is not included).

Prints microseconds per physics step of one world and milliseconds per 35 s sample. No test
asserts on these numbers (timed tests only flake).

``--floor-only`` measures (a) alone, explicit damping, for ``--timestep`` s physics steps,
and prints one JSON line (``us_per_world_step``, ``rtf``: simulated world-seconds per wall
second on this core): the bare MuJoCo floor that benchmarks/bench_sweep.py runs on every
core at once.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from quadformation import batch, loop, mjc, riccati  # noqa: E402
from quadformation.jit import kernel  # noqa: E402
from quadformation.layout import NX  # noqa: E402
from quadformation.logstore import LogBuffers  # noqa: E402
from quadformation.metrics import LOG_READ, compute_metrics  # noqa: E402
from quadformation.scenario import load_scenario  # noqa: E402
from quadformation.scene import build_scene  # noqa: E402
from quadformation.sim import allocate_log  # noqa: E402


@kernel(cache=False)
def _control_only(rows, qpos, qvel, update, params, state, formation, formation_params, c, tab,
                  log, seen, ctrl, aero):
    bad = 0
    for k in range(rows):
        s, _ = loop.control_step(k, qpos, qvel, update, params, state, formation,
                                 formation_params, c, tab, log, seen, ctrl, aero)
        bad += s != loop.OK
    return bad


def best(f, repeat: int) -> float:
    f()
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return min(out)


def bare_step(scs, damping: str, steps: int, repeat: int, timers: bool = False) -> float:
    """(a): s per physics step of one world, bare ``mj_step`` of the batched scene of
    ``scs`` (the drones' weights balanced, small random velocities); MuJoCo's stage timers
    off as in a flight, or (``timers``) on, as ``mujoco.mj_step`` runs them by default."""
    n = 1 + scs[0].n_followers
    per_drone = [batch.plant_params(sc.quadrotor, sc.plant) for sc in scs for _ in range(n)]
    positions = np.vstack([sc.initial_positions for sc in scs])
    scene = build_scene(per_drone, positions, actuation="wrench", contacts=False,
                        visual=False, render_size=(64, 64), damping=damping,
                        timestep=scs[0].sim.timestep)
    m, d = scene.model, mujoco.MjData(scene.model)
    d.qfrc_applied.reshape(-1, 6)[:, 2] = [p.hover_thrust for p in per_drone]
    d.qvel[:] = np.random.default_rng(0).normal(scale=0.05, size=m.nv)
    nstep = min(steps, 5000)
    with contextlib.nullcontext() if timers else mjc.untimed:
        return best(lambda: mujoco.mj_step(m, d, nstep=nstep), repeat) / nstep / len(scs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=25)
    ap.add_argument("--duration", type=float, default=35.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--timestep", type=float, default=None,
                    help="physics step, s (default the x case's 0.001)")
    ap.add_argument("--floor-only", action="store_true",
                    help="bare mj_step only (explicit damping): one JSON line")
    ap.add_argument("--timers", action="store_true",
                    help="with --floor-only: MuJoCo's stage timers on, as mujoco.mj_step "
                         "runs them by default (the floor of the figures before 2026-12-25)")
    args = ap.parse_args()
    threadpool_limits(1)
    W = args.worlds
    settings = [f"{k}={v}" for k, v in batch.BATCH_SETTINGS.items()]
    if args.timestep is not None:
        settings.append(f"sim.timestep={args.timestep}")
    rng = np.random.default_rng(5)
    scs = [load_scenario("x", settings + [f"sim.duration={args.duration}",
                                          f"sim.final_window={min(5.0, args.duration)}",
                                          f"quadrotor.mass={m}"])
           for m in rng.uniform(0.48, 0.49, W)]
    n = 1 + scs[0].n_followers
    steps = int(round(args.duration / scs[0].sim.timestep))
    updates = int(round(args.duration * scs[0].sim.control_rate))
    if args.floor_only:
        per = bare_step(scs, "explicit", steps, args.repeat, timers=args.timers)
        print(json.dumps({"worlds": W, "drones": n, "timestep": scs[0].sim.timestep,
                          "us_per_world_step": per * 1e6,
                          "rtf": scs[0].sim.timestep / per}))
        return

    # (a) bare mj_step of the batched scene
    bare = {damping: bare_step(scs, damping, steps, args.repeat)
            for damping in ("implicit", "explicit")}
    timed = bare_step(scs, "explicit", steps, args.repeat, timers=True)

    # (b) one world's control update alone
    w = batch._world(scs[0])
    wlog = allocate_log(len(w.t), n, w.law.log_size, measured=w.consts.sensors_on)
    qpos = np.zeros((n, 7))
    qpos[:, :3], qpos[:, 3] = scs[0].initial_positions, 1.0
    qvel = np.full((n, 6), 0.01)
    rows = len(w.t) - 1
    control = best(lambda: _control_only(rows, qpos, qvel, w.law.update, w.law.params,
                                         w.law_state, w.formation.update,
                                         w.formation.params, w.consts,
                                         w.tables, wlog,
                                         np.zeros((n, NX)), np.zeros((n, 4)),
                                         np.zeros((n, 6))), args.repeat) / rows

    # (c) the batched flight, in reused buffers as a sweep worker flies it: every log array
    # kept, and only those the metrics read (a sweep's rows), alternated
    buffers = LogBuffers()
    for read in (None, LOG_READ):  # compile both
        batch.simulate_batch(scs[:2], buffers=buffers, consume=lambda i, r: None, read=read)
    walls, metrics = [], []

    def consume(i, res):
        t = time.perf_counter()
        compute_metrics(res)
        metrics.append(time.perf_counter() - t)
        walls.append(res.wall_time_s)

    totals = {None: [], LOG_READ: []}
    for _ in range(args.repeat):
        for read in totals:
            walls.clear()
            metrics.clear()
            riccati.clear_cache()  # every sample designs its gains, as in a sweep of masses
            t = time.perf_counter()
            batch.simulate_batch(scs, buffers=buffers, consume=consume, read=read)
            totals[read].append((time.perf_counter() - t, sum(walls), sum(metrics)))
    full_total, full_loop, _ = min(totals[None])
    total, loop_s, metric_s = min(totals[LOG_READ])
    setup = (total - loop_s - metric_s) / W

    us = 1e6
    print(f"# bench_batch_steps: {W} worlds of {n} drones, x case, {args.duration:g} s "
          f"({steps} physics steps, {updates} control updates), one core")
    print("| part | per physics step of one world | per sample |")
    print("| --- | --- | --- |")
    rows_out = [
        ("MuJoCo mj_step, implicit damping (bare)", bare["implicit"]),
        ("MuJoCo mj_step, explicit damping (bare, the batch setting)", bare["explicit"]),
        ("the same with MuJoCo's stage timers on (mujoco.mj_step's default)", timed),
        ("control update of 4 drones (alone, per step: / substeps)",
         control * updates / steps),
        ("batched loop, every log array kept", full_loop / W / steps),
        ("batched loop, all of it (MuJoCo, control, forces, worlds; the log a sweep row reads)",
         loop_s / W / steps),
    ]
    for label, per_step in rows_out:
        print(f"| {label} | {per_step * us:.2f} us | {per_step * steps * 1e3:.1f} ms |")
    print(f"| set-up outside the loop (gains, tables, scene; per sample) | | "
          f"{setup * 1e3:.1f} ms |")
    print(f"| metrics (per sample) | | {metric_s / W * 1e3:.1f} ms |")
    print(f"\nper 4-drone control update: {control * us:.2f} us; MuJoCo per drone-step: "
          f"{bare['implicit'] * us / n:.3f} us implicit, {bare['explicit'] * us / n:.3f} us "
          "explicit")
    print(f"every log array kept: {full_total / W * 1e3:.1f} ms per sample, all of it")
    per_sample = total / W
    print(f"one core: {per_sample * 1e3:.1f} ms per {args.duration:g} s sample = "
          f"{args.duration / per_sample:.0f}x real time")


if __name__ == "__main__":
    main()
