"""Closed-loop speed against MuJoCo's own stepping cost, measured side by side in one run.

    python benchmarks/bench_loop.py [--quick] [--figure docs/figures/scaling.png]
    python benchmarks/bench_loop.py --strategies all [--sizes 10,100,1000] [--k 6]

For N = 4 (the paper's x scenario) and N = 10, 30, 100 drones (a circle of N - 1 followers
around the leader, flying the x path), on the same scene and integrator:

(a) bare ``mj_step`` with constant hover controls, MuJoCo's stage timers off as in every
    flight (``quadformation.mjc.untimed``): the floor;
(b) the full quadformation closed loop (T-S PDC with all rules, formation layer, friction
    and gyroscopic terms, logging), compiled engine;
and, for N = 4, (c) the same loop on the NumPy reference engine.

Prints real-time factors, the ratio (b)/(a), and the cost per control update of each stage.

With ``--strategies`` (names of ``quadformation formations``, or ``all``): for each strategy
on a k-nearest graph (``[graph] topology = "knn"``, k = 6), at 10, 100 and 1000 drones
(wrench actuation, 1 s flights of the x path by default), (a) and (b) as above and the
formation layer's share of an update: the graph's rebuild plus every follower's strategy
kernel, per control update, against the wall time of one control period of the closed
loop (its control update and its physics steps).
Measurements alternate (a), (b) three times and report the median, so a load on the other
core hits both alike. No test asserts on these numbers (timed tests only flake).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from quadformation import forces, frames, fuzzy, mixer, mjc  # noqa: E402
from quadformation.formations import graph as graph_module  # noqa: E402
from quadformation.laws import base as law_module  # noqa: E402
from quadformation.jit import kernel  # noqa: E402
from quadformation.scenario import load_scenario  # noqa: E402
from quadformation.sim import Loop, prepare_run, resolve_actuation, simulate  # noqa: E402

TARGETS = {"ratio_4": 0.6, "ratio_4_features": 0.5, "ratio_4_pid": 0.6, "rtf_4": 20.0,
           "rtf_100": 1.0}


def scenario_for(n_drones: int, duration: float | None, extra=()):
    over = list(extra)
    if n_drones != 4:
        n = n_drones - 1
        radius = max(1.5, 1.2 / (2 * np.sin(np.pi / n)))  # neighbours >= 1.2 m apart
        over += ["formation.followers=[]", f"formation.n_followers={n}",
                 f"formation.radius={radius:.4f}"]
    if duration is not None:
        over += [f"sim.duration={duration}", f"sim.final_window={min(5.0, duration)}"]
    return load_scenario("x", over)


def bare_rate(sc, loop: Loop, sim_seconds: float, timers: bool = False) -> float:
    """Real-time factor of mj_step alone on the loop's scene, constant hover controls;
    MuJoCo's stage timers off as in a flight, or (``timers``) on, as ``mujoco.mj_step`` runs
    them by default (the floor of the figures before 2026-12-25)."""
    m = loop.plant.model
    d = mujoco.MjData(m)
    n = loop.scene.n_drones
    hover = loop.scene.params.hover_thrust  # the flown drone's (the [plant] may differ)
    if loop.scene.actuation == "rotors":
        d.ctrl[:] = hover / 4
    else:
        d.xfrc_applied[loop.scene.body_ids, 2] = hover
    steps = int(round(sim_seconds / m.opt.timestep))
    with contextlib.nullcontext() if timers else mjc.untimed:
        mujoco.mj_step(m, d, 50)
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, steps)
        wall = time.perf_counter() - t0
    assert d.qpos.reshape(n, 7)[:, 2].min() > 1.0  # still hovering: a fair floor
    return steps * m.opt.timestep / wall


def loop_rate(sc) -> tuple[float, float]:
    """(real-time factor, wall s) of a full closed-loop run (loop built outside the timing)."""
    loop = Loop.build(sc)
    res = simulate(sc, progress=False, loop=loop)
    if res.status != "completed":
        raise SystemExit(f"benchmark run {sc.name} with N = {loop.scene.n_drones} "
                         f"{res.status}: {res.message}")
    return res.sim_time_s / res.wall_time_s, res.wall_time_s


def per_call_us(fn, args, repeat: int) -> float:
    fn(*args)
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn(*args)
    return (time.perf_counter() - t0) / repeat * 1e6


@kernel
def _empty(a, b, c, d, e, f, g, h):
    return 0


def stage_costs(sc, repeat: int) -> dict[str, float]:
    """us per control update of each compiled stage (batched over the drones, as the
    NumPy-facing classes call them), of the whole control step, and of mj_step."""
    loop = Loop.build(sc)
    run, _ = prepare_run(sc, loop)
    pl, law = loop.plant, run.law
    log = run.log
    n = loop.scene.n_drones
    x, ref, u = log.state[0], log.ref[0], log.u[0]
    frames._paper_rows(pl.qpos, pl.qvel, x)
    rules = loop.controller.model.rules if hasattr(loop.controller, "model") else None
    xi = np.ascontiguousarray(x[:, frames.ANGLES])
    out = {
        "state conversion": per_call_us(frames._paper_rows, (pl.qpos, pl.qvel, x), repeat),
        **formation_costs(run, x, ref, repeat),
    }
    if rules is not None:
        out["memberships"] = per_call_us(fuzzy._membership_rows,
                                         (xi, rules.centres, rules.inv_sigma, log.law_log[0]),
                                         repeat)
    out[f"control law ({law.name}, memberships included)"] = per_call_us(
        law_module._law_rows, (law.update, law.params, run.law_state, x, ref, 0.0, u,
                               log.law_log[0]), repeat)
    out["mixer"] = per_call_us(mixer._mix_rows, (u, loop.mixer.constants, log.thrust[0],
                                                 log.rotor_speed[0], log.saturated[0]), repeat)
    out["force application"] = per_call_us(
        forces.aero_wrenches, (pl.qpos, pl.qvel, log.rotor_speed[0], run.tables.wind[0],
                               pl.constants, pl.aero_buffer), repeat)
    if loop.scene.actuation == "wrench":
        wrench = np.zeros((n, 6))
        out["force application"] += sc.substeps * per_call_us(
            forces.joint_forces, (pl.qpos, log.thrust[0], pl.aero_buffer, pl.constants, wrench),
            repeat)
    out["whole control_step (one kernel, with logging)"] = per_call_us(run.call, (0,), repeat)
    out["  of which: numba dispatch of 8 arrays"] = per_call_us(_empty, (x,) * 8, repeat)
    with mjc.untimed:
        out["mj_step, one control period"] = per_call_us(
            lambda: mujoco.mj_step(pl.model, pl.data, sc.substeps), (), max(repeat // 10, 50))
    return out


@kernel(cache=False)
def _formation_layer(reps, rebuild, x, g, a, update, params, state, ref):
    """``reps`` control updates' worth of the formation layer, compiled as the loop runs it:
    the graph's rebuild (when ``rebuild``) and every follower's strategy kernel."""
    for _ in range(reps):
        if rebuild:
            graph_module.rebuild(x, g, a)
        for i in range(1, x.shape[0]):
            update(params, i, 0.0, x, a.nbr[i, :a.count[i]], state[i], ref[i])


def formation_costs(run, x, ref, repeat: int) -> dict[str, float]:
    """us per control update of the formation layer of a prepared run, timed inside one
    compiled call (no per-call dispatch): the graph's rebuild (knn and range graphs) and
    every follower's strategy kernel over its neighbours."""
    c, tab, strategy = run.consts, run.tables, run.loop.formation
    out = {}

    def timed(rebuild: bool) -> float:
        args = (rebuild, x, c.graph, tab.graph, strategy.update, strategy.params,
                tab.formation_state, ref)
        _formation_layer(1, *args)
        t0 = time.perf_counter()
        _formation_layer(repeat, *args)
        return (time.perf_counter() - t0) / repeat * 1e6

    both = timed(c.graph.dynamic)
    kernels = timed(False)
    if c.graph.dynamic:
        out["graph rebuild (grid)"] = max(both - kernels, 0.0)
    out[f"formation ({strategy.name})"] = kernels
    return out


def strategy_table(names: list[str], sizes: list[int], duration: float, k: int,
                   repeat: int) -> None:
    """The per-strategy table of ``--strategies`` (module docstring)."""
    print(f"\nformation strategies on a k-nearest graph (k = {k}), {duration:g} s flights of "
          "the x path, wrench actuation:")
    print("| strategy | drones | bare mj_step (a) | closed loop (b) | (b)/(a) | formation "
          "layer per update | its share of an update |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name in names:
        for n in sizes:
            extra = [f"formation.mode={name}", "graph.topology=knn", f"graph.k={k}",
                     "sim.actuation=wrench"]
            sc = scenario_for(n, duration, extra)
            loop = Loop.build(sc)
            simulate(sc, progress=False, loop=Loop.build(sc))  # compiled outside the timing
            bare, full = [], []
            for _ in range(repeat):
                bare.append(bare_rate(sc, loop, duration))
                full.append(loop_rate(sc)[0])
            b, f = statistics.median(bare), statistics.median(full)
            run, _ = prepare_run(sc, Loop.build(sc))
            x, ref = run.log.state[0], run.log.ref[0]
            frames._paper_rows(run.loop.plant.qpos, run.loop.plant.qvel, x)
            layer = sum(formation_costs(run, x, ref, 200 if n <= 100 else 20).values())
            period_us = 1e6 / (f * sc.sim.control_rate)  # wall time of one control period
            print(f"| {name} | {n} | {b:.2f}x | {f:.2f}x | {f / b:.2f} | {layer:.1f} us | "
                  f"{layer / period_us:.1%} |", flush=True)


#: Every disturbance feature on (the bundled gusty scenario's levels) for the speed row.
ALL_FEATURES = ["aero.body_drag=true", "wind.mean=[3, 0, 0]", "wind.turbulence='moderate'",
                "wind.airspeed=3.0", "sensors.position_noise=0.005",
                "sensors.velocity_noise=0.02", "sensors.attitude_noise=0.002",
                "sensors.rates_noise=0.01", "motors.tau=0.03", "links.leader_delay=0.02",
                "links.leader_loss=0.05", "links.neighbour_delay=0.02",
                "links.neighbour_loss=0.05", "plant.mass=1.1"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs (noisier)")
    ap.add_argument("--figure", type=Path, help="write a log-log scaling figure here")
    ap.add_argument("--strategies", help="only the per-strategy table: comma-separated "
                    "formation.mode names, or 'all' (every registered strategy)")
    ap.add_argument("--sizes", default="10,100,1000", help="--strategies: drone counts")
    ap.add_argument("--duration", type=float, default=1.0, help="--strategies: flight, s")
    ap.add_argument("--k", type=int, default=6, help="--strategies: neighbours per follower")
    ap.add_argument("--repeat", type=int, default=3, help="--strategies: timed runs each")
    args = ap.parse_args()
    if args.strategies:
        from quadformation.formations import formation_names

        names = (list(formation_names()) if args.strategies == "all"
                 else args.strategies.split(","))
        strategy_table(names, [int(v) for v in args.sizes.split(",")], args.duration,
                       args.k, args.repeat)
        return 0

    print(f"quadformation closed-loop benchmark, {datetime.date.today()}")
    print(f"machine: {platform.platform()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, MuJoCo {mujoco.__version__}, numpy {np.__version__}")
    sizes = [4, 10, 30, 100]
    rows = []
    print("warming up (numba compiles or loads its cache) ...", flush=True)
    simulate(scenario_for(4, 1.0), progress=False)
    for n in sizes:
        duration = None if n == 4 else (4.0 if args.quick else 10.0)
        if args.quick and n == 4:
            duration = 10.0
        sc = scenario_for(n, duration)
        loop = Loop.build(sc)
        sim_s = sc.sim.duration
        bare, timed, full = [], [], []
        for _ in range(3):
            bare.append(bare_rate(sc, loop, sim_s))
            timed.append(bare_rate(sc, loop, sim_s, timers=True))
            full.append(loop_rate(sc)[0])
        row = dict(n=n, actuation=resolve_actuation(sc), sim_s=sim_s,
                   bare=statistics.median(bare), timed=statistics.median(timed),
                   full=statistics.median(full))
        if n == 4:
            ref_sc = load_scenario("x", ["sim.duration=2", "sim.final_window=1",
                                         "sim.engine=reference"])
            row["reference"] = loop_rate(ref_sc)[0]
            for key, extra in (("features", ALL_FEATURES), ("lqr", ["control.law=lqr"]),
                               ("pid", ["control.law=pid"])):
                fsc = scenario_for(4, duration, extra)
                fb, ff = [], []
                for _ in range(3):
                    fb.append(bare_rate(fsc, Loop.build(fsc), sim_s))
                    ff.append(loop_rate(fsc)[0])
                row[key] = statistics.median(ff) / statistics.median(fb)
        if n == 100:
            # the same scene on the rotor actuators, for the cost of site transmissions
            rot = scenario_for(n, duration)
            rot = load_scenario("x", [*_overrides_of(rot), "sim.actuation=rotors"])
            rl = Loop.build(rot)
            row["bare_rotors"] = bare_rate(rot, rl, min(sim_s, 2.0))
        rows.append(row)
        print(f"  N = {n:3d} done", flush=True)

    print()
    print("| drones | actuation | bare mj_step (a) | closed loop (b) | (b)/(a) | per control "
          "update (b) | bare mj_step, timers on (a') | (b)/(a') |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        per = 1e6 / (r["full"] * 250.0)
        print(f"| {r['n']} | {r['actuation']} | {r['bare']:.1f}x | {r['full']:.1f}x | "
              f"{r['full'] / r['bare']:.2f} | {per:.0f} us | {r['timed']:.1f}x | "
              f"{r['full'] / r['timed']:.2f} |")
    print("(a) MuJoCo's stage timers off, as in every flight; (a') on, as mujoco.mj_step runs "
          "them by default: the floor of the figures before 2026-12-25)")
    r4 = rows[0]
    print(f"\nN = 4, (b)/(a) with every disturbance feature on: {r4['features']:.2f}; "
          f"single LQR: {r4['lqr']:.2f}; cascaded PID: {r4['pid']:.2f}")
    print(f"N = 4 on the un-compiled reference (the same kernels in Python): "
          f"{r4['reference']:.2f}x real time (compiled {r4['full'] / r4['reference']:.0f}x faster)")
    r100 = rows[-1]
    print(f"N = 100, bare mj_step with 400 rotor site actuators: {r100['bare_rotors']:.1f}x real "
          f"time; with the wrench path: {r100['bare']:.1f}x")

    print("\nintegrators, N = 4, bare mj_step and full closed loop (x case, 10 s):")
    for integ in ("euler", "implicitfast", "rk4"):
        sc = load_scenario("x", ["sim.duration=10", "sim.final_window=5",
                                 f"sim.integrator={integ}"])
        b = statistics.median(bare_rate(sc, Loop.build(sc), 10.0) for _ in range(3))
        f = statistics.median(loop_rate(sc)[0] for _ in range(3))
        print(f"  {integ:13s} bare {b:7.1f}x   closed loop {f:7.1f}x")

    for n in (4, 100):
        sc = scenario_for(n, 2.0)
        costs = stage_costs(sc, 2000 if n == 4 else 500)
        print(f"\ncost per control update, N = {n} (us, one call each, including numba's "
              "call overhead):")
        for k, v in costs.items():
            print(f"  {k:42s} {v:8.2f}")

    ok = {"ratio_4": r4["full"] / r4["bare"] >= TARGETS["ratio_4"],
          "ratio_4_features": r4["features"] >= TARGETS["ratio_4_features"],
          "rtf_4": r4["full"] >= TARGETS["rtf_4"],
          "rtf_100": r100["full"] >= TARGETS["rtf_100"]}
    print("\ntargets: 4-drone loop >= 0.6 of bare mj_step: "
          f"{'met' if ok['ratio_4'] else 'MISSED'}; with every feature on >= 0.5: "
          f"{'met' if ok['ratio_4_features'] else 'MISSED'}; 4-drone x >= 20x real time: "
          f"{'met' if ok['rtf_4'] else 'MISSED'}; 100 drones >= 1x real time: "
          f"{'met' if ok['rtf_100'] else 'MISSED'}")
    if args.figure:
        _figure(rows, args.figure)
        print(f"figure: {args.figure}")
    return 0


def _overrides_of(sc) -> list[str]:
    f = sc.formation
    return ["formation.followers=[]", f"formation.n_followers={sc.n_followers}",
            f"formation.radius={f.radius}", f"sim.duration={sc.sim.duration}",
            f"sim.final_window={sc.sim.final_window}"]


def _figure(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = np.array([r["n"] for r in rows])
    bare = np.array([r["bare"] for r in rows])
    full = np.array([r["full"] for r in rows])
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ax.loglog(n, 1e6 / (bare * 1000.0), "o-", label="bare mj_step (per physics step)")
    ax.loglog(n, 1e6 / (full * 1000.0), "s-", label="closed loop (per physics step)")
    ax.loglog(n, 1e6 / 1000.0 * np.ones_like(n, dtype=float), "k--", lw=1,
              label="real time (1 ms per step)")
    ax.set_xlabel("drones")
    ax.set_ylabel("wall time per 1 ms physics step (us)")
    ax.set_title("quadformation scaling (1 kHz physics, 250 Hz control)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
