"""Sweep throughput: the same x-case sweep on 1 and 2 local workers and on a 2-worker Dask
LocalCluster, and as batched worlds (many samples per MuJoCo model), side by side in one run
with crazyflow's batched fused rollout of 100 4-drone worlds.

    python benchmarks/bench_sweep.py [--flights 200] [--duration 35] [--skip-dask] [--batch K]
        [--skip-pool] [--crazyflow-python PATH] [--crazyflow-devices 1,2] [--skip-crazyflow]

Each flight is the paper's x case (35 s, no video) with its mass drawn from a narrow uniform
range, so every flight differs and costs the same. Worker start-up (imports, numba cache,
one 0.05 s warm-up flight) is paid before the clock starts and reported on its own line.
Prints, per executor: wall time, flights per second, flights per core-second, aggregate
real-time factor (simulated s per wall s), parallel efficiency against 1 worker (T1 / (n Tn));
and the overhead per flight outside the closed loop (scenario load, scene build, LQR gains,
metrics, in the worker; and scheduling plus row writing in the parent) as a fraction of the
loop's own time. No test asserts on these numbers (timed tests only flake).

Batched worlds fly on 1 and 2 workers (their parallel efficiency) and once more at a lower
physics rate (``--low-rate``, default 500 Hz, crazyflow's default), beside the bare MuJoCo
floor of the same worlds: ``bench_batch_steps.py --floor-only`` (bare ``mj_step`` of a
scene of the auto batch size, explicit damping, hover forces, MuJoCo's stage timers off as
in every flight) on every core at once, its
real-time factors summed. The ratio of the batched aggregate to that floor is what the
closed loop, the law, the logs, set-up, metrics and the sweep machinery leave of MuJoCo's
own speed.

Dask against the local pool: besides the rows above, ``--dask-pairs`` (default 4) more
pairs of the same two sweeps, flown back to back with their order swapped from pair to
pair, so that a drift of the machine's speed hits both alike; every pair's ratio is
printed and their median (of five, by default) is held against the target: one pair's
ratio moves by several per cent on a 2-core machine between runs of the same code (0.99 to
1.20 within one run, measured).

The batched parallel efficiency (T1 / (2 T2), the one- and two-worker sweeps of the
batched rows): ``--efficiency-pairs N`` (default 0) flies N more pairs of those two sweeps,
their order swapped from pair to pair, and prints every pair's efficiency and the median of
all (the rows' own pair included). A host whose speed drifts between the two sweeps of one
pair moves one pair's figure by 10-20 % (1.10 and 0.88 in one sitting, measured); the
median of alternated pairs is the figure to hold against the goal there.

``--skip-pool`` leaves out the one-world-per-flight rows (the slow part) and keeps the batched
row and crazyflow, for a quick re-measurement.

crazyflow (JAX; ``pip install 'quadformation[bench]'``) runs in a subprocess,
benchmarks/crazyflow_rollout.py, under ``--crazyflow-python`` (default: this interpreter if
crazyflow is importable there): 100 worlds of 4 drones for the same simulated seconds per world
as each flight here, once at crazyflow's default physics rate and once at this scenario's own
(1 kHz), each on one XLA CPU device and sharded over every core (``--crazyflow-devices``;
crazyflow's own ``Sim(mesh=)``), compile time reported apart and not timed. Its rows give
aggregate RTF (world-seconds per wall second), RTF per core (world-seconds per CPU second the
process used) and per-world RTF; the last lines are the ratios of the batched quadformation
aggregate to crazyflow's.
"""

from __future__ import annotations

import argparse
import datetime
import itertools
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from quadformation import sweeps as sweep  # noqa: E402
from quadformation.scenario import load_scenario  # noqa: E402
from subprocess_json import finds, last_json  # noqa: E402

TARGETS = {"efficiency_2": 0.85, "overhead": 0.25, "dask_vs_pool": 1.05, "batched_rtf": 600.0,
           "batched_vs_crazyflow": 1.0, "batched_vs_floor": 0.70, "batched_efficiency": 0.95}
CRAZYFLOW_SCRIPT = Path(__file__).resolve().parent / "crazyflow_rollout.py"
STEPS_SCRIPT = Path(__file__).resolve().parent / "bench_batch_steps.py"
CRAZYFLOW_MISSING = "crazyflow not installed (pip install 'quadformation[bench]')"


def make_spec(flights: int, duration: float, *, batch="auto", contacts="on",
              timestep: float | None = None) -> sweep.SweepSpec:
    raw = {"name": "bench", "base": "x", "seed": 5, "batch": batch,
           "set": {"sim.duration": duration, "sim.final_window": min(5.0, duration),
                   **({} if timestep is None else {"sim.timestep": timestep}),
                   **({"sim.contacts": "off", "sim.actuation": "wrench"}
                      if contacts == "off" else {})},
           "random": {"samples": flights,
                      "quadrotor.mass": {"dist": "uniform", "low": 0.48, "high": 0.49}}}
    return sweep.sweep_from_dict(raw, source="<bench_sweep>")


def _pid_after(seconds: float, call: int) -> int:
    """This worker's pid after ``seconds``; ``call`` makes every call its own task (Dask
    would hand back one cached result for equal arguments)."""
    time.sleep(seconds)
    return os.getpid()


def started(handle: sweep.ExecutorHandle) -> tuple[sweep.ExecutorHandle, float]:
    """Start every worker (and warm it) before timing; returns the handle and the start-up s.

    Waits until every worker has run a task: a worker still in its warm-up (imports, numba)
    takes none, and a sweep timed from then would pay it (seen: 0.6 s of a 7 s sweep)."""
    t0 = time.perf_counter()
    seen: set[int] = set()
    calls = itertools.count()
    while len(seen) < handle.workers and time.perf_counter() - t0 < 300:
        futs = [handle.executor.submit(_pid_after, 0.05, next(calls))
                for _ in range(handle.workers * 2)]
        seen.update(f.result() for f in futs)
    futs = [handle.executor.submit(sweep.run_samples, []) for _ in range(handle.workers * 4)]
    for f in futs:
        f.result()
    return handle, time.perf_counter() - t0


def measure(spec, out: Path, make_handle, label: str) -> dict:
    t0 = time.perf_counter()
    handle = make_handle()
    handle, warm = started(handle)
    startup = time.perf_counter() - t0
    t1 = time.perf_counter()
    outcome = sweep.run_sweep(spec, out, lambda: handle, progress=False, figures=False)
    wall = time.perf_counter() - t1
    import pyarrow.parquet as pq

    t = pq.read_table(out / "results.parquet").to_pydict()
    loop = [w for w in t["wall_time_s"] if w is not None]
    sample = [w for w in t["sample_wall_time_s"] if w is not None]
    sim = sum(s for s in t["sim_time_s"] if s is not None)
    n = handle.workers
    return {"label": label, "workers": n, "startup_s": startup, "wall_s": wall,
            "flights": outcome.n_done, "failed": outcome.n_failed,
            "flights_per_s": outcome.n_done / wall,
            "flights_per_core_s": outcome.n_done / (wall * n),
            "rtf": sim / wall,
            "loop_s": statistics.median(loop),
            "worker_overhead": (sum(sample) - sum(loop)) / sum(loop),
            "total_overhead": (wall * n - sum(loop)) / sum(loop)}


def bare_floor(worlds: int, duration: float, timestep: float, cores: int,
               timers: bool = False) -> dict:
    """The bare MuJoCo floor of batched worlds on ``cores`` cores at once: ``cores`` copies
    of ``bench_batch_steps.py --floor-only`` (bare ``mj_step`` of a ``worlds``-world scene
    of the same samples, explicit damping, one thread each) started together; their
    real-time factors summed (``rtf``) and each one's (``per_core``). MuJoCo's stage timers
    off, as in every flight, or (``timers``) on, as ``mujoco.mj_step`` runs them by default."""
    cmd = [sys.executable, str(STEPS_SCRIPT), "--floor-only", "--worlds", str(worlds),
           "--duration", f"{duration:g}", "--timestep", f"{timestep:g}", "--repeat", "5"]
    cmd += ["--timers"] if timers else []
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) for _ in range(cores)]
    outs = [json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs]
    per_core = [o["rtf"] for o in outs]
    return {"rtf": sum(per_core), "per_core": per_core, "worlds": worlds,
            "timestep": timestep}


def measure_crazyflow(python: str, *, seconds: float, freq: int | None, worlds: int,
                      drones: int, control: str, devices: int) -> dict:
    """Run benchmarks/crazyflow_rollout.py under ``python``: its JSON line, or ``{"error"}``.

    ``freq`` None leaves crazyflow at its own default physics rate.
    """
    cmd = [python, str(CRAZYFLOW_SCRIPT), "--worlds", str(worlds), "--drones", str(drones),
           "--seconds", f"{seconds:g}", "--control", control, "--devices", str(devices)]
    if freq is not None:
        cmd += ["--freq", str(freq)]
    result, why = last_json(cmd)
    return result if result is not None else {"error": f"crazyflow_rollout.py {why}"}


def run_crazyflow(args, physics_hz: int) -> list[dict]:
    """crazyflow at its default physics rate and at ours (once if they agree), on each device
    count of ``--crazyflow-devices``; [] if crazyflow is not installed."""
    python = args.crazyflow_python or sys.executable
    if not finds(python, "crazyflow"):
        where = "" if args.crazyflow_python is None else f" for {python}"
        print(f"# {CRAZYFLOW_MISSING}{where}: crazyflow rows skipped")
        return []
    runs = []
    for devices in args.crazyflow_devices:
        common = {"seconds": args.duration, "worlds": args.crazyflow_worlds,
                  "drones": args.crazyflow_drones, "control": args.crazyflow_control,
                  "devices": devices}
        first = measure_crazyflow(python, freq=None, **common)
        runs.append(first)
        if "error" not in first and first["physics_hz"] != physics_hz:
            runs.append(measure_crazyflow(python, freq=physics_hz, **common))
    for r in runs:
        if "error" in r:
            print(f"# crazyflow failed: {r['error']}")
    return [r for r in runs if "error" not in r]


def device_counts(text: str) -> list[int]:
    """``"1,2"`` -> [1, 2]: the --crazyflow-devices list (whole numbers >= 1, no repeats)."""
    try:
        counts = [int(v) for v in text.split(",")]
    except ValueError:
        counts = []
    if not counts or min(counts) < 1:
        raise argparse.ArgumentTypeError(
            f"expected whole numbers >= 1 separated by commas (e.g. 1,2), got {text!r}")
    return list(dict.fromkeys(counts))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=200, help="flights per sweep (default 200)")
    ap.add_argument("--duration", type=float, default=35.0, help="s per flight (default 35)")
    ap.add_argument("--skip-dask", action="store_true", help="local pool only")
    ap.add_argument("--dask-pairs", type=int, default=4, metavar="N",
                    help="extra pool / Dask pairs of sweeps, order alternated, for the "
                         "Dask ratios (default 4)")
    ap.add_argument("--efficiency-pairs", type=int, default=0, metavar="N",
                    help="extra pairs of the one- and two-worker batched sweeps, order "
                         "alternated, for the median parallel efficiency (default 0)")
    ap.add_argument("--skip-pool", action="store_true",
                    help="skip the one-world-per-flight rows: only batched worlds and crazyflow")
    ap.add_argument("--low-rate", type=float, default=0.002, metavar="S",
                    help="physics step of the extra batched row at a lower rate (default "
                         "0.002 s = 500 Hz, crazyflow's default; 0 leaves it out)")
    ap.add_argument("--batch", default="auto", type=lambda v: v if v == "auto" else int(v),
                    help="samples per MuJoCo model in the batched row (default auto)")
    ap.add_argument("--crazyflow-python", metavar="PATH", default=None,
                    help="interpreter with crazyflow installed for the crazyflow rows (default: "
                         "this one, if crazyflow is importable here)")
    ap.add_argument("--skip-crazyflow", action="store_true", help="no crazyflow rows")
    ap.add_argument("--crazyflow-worlds", type=int, default=100,
                    help="crazyflow worlds (default 100)")
    ap.add_argument("--crazyflow-drones", type=int, default=4,
                    help="drones per crazyflow world (default 4, as in the x case)")
    ap.add_argument("--crazyflow-control", choices=("attitude", "state"), default="attitude",
                    help="crazyflow's control interface (default attitude, its own default)")
    ap.add_argument("--crazyflow-devices", type=device_counts,
                    default=device_counts(f"1,{os.cpu_count() or 1}"),
                    help="host devices crazyflow shards its worlds over, one pair of rows per "
                         "count (default 1 and every core: one XLA device already runs two "
                         "threads, sharded it is about twice as fast on 2 cores)")
    args = ap.parse_args()
    single = make_spec(args.flights, args.duration, batch=1)
    no_contacts = make_spec(args.flights, args.duration, batch=1, contacts="off")
    batched = make_spec(args.flights, args.duration, batch=args.batch)
    low = (make_spec(args.flights, args.duration, batch=args.batch, timestep=args.low_rate)
           if args.low_rate > 0 else None)
    base = load_scenario(single.base)
    # what the parent imports to write a sweep's tables, imported before any sweep is timed:
    # else the first sweep's wall time alone holds it (0.13 s), inflating T1 of the
    # parallel efficiencies when it is a 1-worker sweep
    import pyarrow.csv, pyarrow.ipc, pyarrow.parquet  # noqa: F401, E401
    from quadformation.sweeps import report, store  # noqa: F401
    base_sim, base_drones = base.sim, 1 + base.n_followers
    physics_hz = round(1.0 / base_sim.timestep)

    def pool(spec, n):
        return lambda: sweep.local_executor(n, base=spec.base,
                                            overrides=sweep.fixed_overrides(spec))

    # (key, label, spec, workers, handle factory)
    runs = []
    if not args.skip_pool:
        runs += [("pool1", "local pool, one world per flight", single, 1, pool(single, 1)),
                 ("pool2", "local pool, one world per flight", single, 2, pool(single, 2))]
        if not args.skip_dask:
            runs.append(("dask", "Dask LocalCluster, one world per flight", single, 2,
                         lambda: sweep.dask_executor(local_workers=2, base=single.base,
                                                     overrides=sweep.fixed_overrides(single),
                                                     batch=single.batch)))
        runs.append(("pool2_off", "local pool, one world per flight, contacts off", no_contacts,
                     2, pool(no_contacts, 2)))
    label = f"local pool, batched worlds (batch {args.batch}, contacts off)"
    runs.append(("batched1", label, batched, 1, pool(batched, 1)))
    runs.append(("batched", label, batched, 2, pool(batched, 2)))
    if not args.skip_dask:
        runs.append(("dask_batched", f"Dask LocalCluster, batched worlds (batch {args.batch}, "
                     "contacts off)", batched, 2,
                     lambda: sweep.dask_executor(local_workers=2, base=batched.base,
                                                 overrides=sweep.fixed_overrides(batched),
                                                 batch=batched.batch)))
    if low is not None:
        runs.append(("batched_low", f"{label}, {round(1 / args.low_rate)} Hz physics", low, 2,
                     pool(low, 2)))
    print(f"# bench_sweep {datetime.date.today()}  {platform.machine()}  "
          f"{os.cpu_count()} cores  python {platform.python_version()}  "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"# {args.flights} flights of the x case, {args.duration:g} s each, no video")
    results = {}
    # the parent's one-off imports of the row store and report, paid by whichever sweep of
    # a process comes first, are paid here, before any clock starts
    import pyarrow.csv  # noqa: F401
    import pyarrow.parquet  # noqa: F401
    from quadformation.sweeps import plots  # noqa: F401
    by_key = {key: (label, spec, n, make) for key, label, spec, n, make in runs}
    # (pool row, Dask row) of each Dask comparison; every pair's walls
    comparisons = [(p, d) for p, d in (("pool2", "dask"), ("batched", "dask_batched"))
                   if p in by_key and d in by_key]
    pairs: dict[str, list[tuple[float, float]]] = {d: [] for _, d in comparisons}
    with tempfile.TemporaryDirectory() as tmp:
        runs_done = itertools.count()
        for key, label, spec, n, make in runs:
            results[key] = measure(spec, Path(tmp) / f"run{next(runs_done)}", make,
                                   f"{label}, {n} workers")
        for pool_key, dask_key in comparisons:
            pairs[dask_key].append((results[pool_key]["wall_s"], results[dask_key]["wall_s"]))

        def pair(k: int, first: str, second: str) -> tuple[float, float]:
            """The walls of sweeps ``first`` and ``second`` flown once more, ``second``
            first in even pairs: a drift of the machine's speed hits both alike."""
            walls = {}
            for key in ((second, first) if k % 2 == 0 else (first, second)):
                label, spec, n, make = by_key[key]
                walls[key] = measure(spec, Path(tmp) / f"run{next(runs_done)}", make,
                                     label)["wall_s"]
            return walls[first], walls[second]

        effs = [(results["batched1"]["wall_s"], results["batched"]["wall_s"])]
        effs += [pair(k, "batched1", "batched") for k in range(args.efficiency_pairs)]
        for k in range(args.dask_pairs):
            for pool_key, dask_key in comparisons:
                pairs[dask_key].append(pair(k, pool_key, dask_key))
    cores = os.cpu_count() or 1
    auto = sweep.batch_size(batched, args.flights, 2)
    floors = {base_sim.timestep: bare_floor(auto, args.duration, base_sim.timestep, cores)}
    if low is not None:
        floors[args.low_rate] = bare_floor(auto, args.duration, args.low_rate, cores)
    timed_floor = bare_floor(auto, args.duration, base_sim.timestep, cores, timers=True)
    crazy = [] if args.skip_crazyflow else run_crazyflow(args, physics_hz)
    print("| executor | start-up | wall | flights/s | flights per core-s | aggregate RTF | "
          "RTF per core | parallel eff. | loop per flight | overhead in worker | "
          "overhead incl. parent |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    t1 = results["pool1"]["wall_s"] if "pool1" in results else None
    for key, r in results.items():
        one = results["batched1"]["wall_s"] if "batched" in key else t1
        if key == "batched_low" or one is None:
            eff = "-"
        else:
            eff = f"{one / (r['workers'] * r['wall_s']):.2f}"
        print(f"| {r['label']} | {r['startup_s']:.1f} s | {r['wall_s']:.1f} s | "
              f"{r['flights_per_s']:.2f} | {r['flights_per_core_s']:.2f} | {r['rtf']:.0f}x | "
              f"{r['rtf'] / r['workers']:.0f}x | {eff} | {r['loop_s']:.3f} s | "
              f"{100 * r['worker_overhead']:.1f} % | {100 * r['total_overhead']:.1f} % |")
    b = results["batched"]
    if crazy:
        print("\n| simulator | physics | worlds x drones | wall | aggregate RTF | RTF per core | "
              "cores busy | per-world RTF | compile (not timed) |")
        print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        print(f"| quadformation, batched worlds, {b['workers']} workers | {physics_hz} Hz MuJoCo, "
              f"{base_sim.integrator} | {b['flights']} x {base_drones} | {b['wall_s']:.2f} s | "
              f"{b['rtf']:.0f}x | {b['rtf'] / b['workers']:.0f}x | {b['workers']} processes | - "
              f"| - |")
        for c in crazy:
            default = ", its default" if c["physics_hz_is_default"] else ""
            print(f"| crazyflow {c['crazyflow']} (JAX {c['jax']}, {c['devices_used']} CPU "
                  f"device{'s' if c['devices_used'] > 1 else ''}), {c['control']} hover | "
                  f"{c['physics_hz']} Hz {c['dynamics']}, {c['integrator']}{default} | "
                  f"{c['worlds']} x {c['drones']} | {c['wall_s']:.2f} s | "
                  f"{c['aggregate_rtf']:.0f}x | {c['rtf_per_cpu_s']:.0f}x | "
                  f"{c['cores_busy']:.2f} | {c['per_world_rtf']:.1f}x | {c['compile_s']:.1f} s |")
        print("(RTF per core: quadformation's per worker process; crazyflow's per CPU second "
              "its process used, cores busy = CPU s / wall s)")
    pool2 = results.get("pool2")
    if pool2 is not None:
        eff2 = t1 / (2 * pool2["wall_s"])
        print(f"\nparallel efficiency at 2 workers: {eff2:.2f} (target >= "
              f"{TARGETS['efficiency_2']})")
        print(f"overhead outside the loop, 2 workers: {100 * pool2['worker_overhead']:.1f} % in "
              f"the worker, {100 * pool2['total_overhead']:.1f} % with the parent's share "
              f"(target <= {100 * TARGETS['overhead']:.0f} %)")
    for dask_key, what in (("dask", "one world per flight"), ("dask_batched", "batched worlds")):
        if pairs.get(dask_key):
            ratios = [d / p for p, d in pairs[dask_key]]
            print(f"Dask LocalCluster / local pool wall time, {what}, 2 workers: median "
                  f"{statistics.median(ratios):.3f} of {len(ratios)} pairs ("
                  f"{', '.join(f'{r:.3f}' for r in ratios)}; pool walls "
                  f"{', '.join(f'{p:.2f}' for p, _ in pairs[dask_key])} s) (target <= "
                  f"{TARGETS['dask_vs_pool']})")
    print(f"\n| bare MuJoCo floor, batched scene of {auto} worlds | physics | on {cores} cores at "
          "once | per core |")
    print("| --- | --- | --- | --- |")
    for dt, f, timers in [(dt, f, "off") for dt, f in floors.items()] + [
            (base_sim.timestep, timed_floor, "on (mujoco.mj_step's default)")]:
        print(f"| mj_step, explicit damping, hover forces, timers {timers} | {round(1 / dt)} Hz "
              f"| {f['rtf']:.0f}x | {', '.join(f'{v:.0f}x' for v in f['per_core'])} |")
    b1 = results["batched1"]
    print(f"\nbatched worlds, parallel efficiency at 2 workers: "
          f"{b1['wall_s'] / (2 * b['wall_s']):.2f} (target >= {TARGETS['batched_efficiency']})")
    if len(effs) > 1:
        ratios = [one / (2 * two) for one, two in effs]
        print(f"batched worlds, parallel efficiency at 2 workers, median of {len(ratios)} "
              f"alternated pairs: {statistics.median(ratios):.2f} ("
              f"{', '.join(f'{r:.2f}' for r in ratios)}; walls "
              f"{', '.join(f'{one:.2f}/{two:.2f}' for one, two in effs)} s)")
    floor = floors[base_sim.timestep]
    print(f"batched worlds / bare MuJoCo floor on {cores} cores at {physics_hz} Hz: "
          f"{b['rtf']:.0f}x / {floor['rtf']:.0f}x = {b['rtf'] / floor['rtf']:.2f} (target >= "
          f"{TARGETS['batched_vs_floor']}); against the floor with MuJoCo's timers on (the "
          f"figures before 2026-12-25): {b['rtf'] / timed_floor['rtf']:.2f}")
    if "batched_low" in results:
        bl, fl = results["batched_low"], floors[args.low_rate]
        print(f"at {round(1 / args.low_rate)} Hz: batched {bl['rtf']:.0f}x, floor "
              f"{fl['rtf']:.0f}x, ratio {bl['rtf'] / fl['rtf']:.2f}")
    vs_pool = ("" if pool2 is None
               else f"; {b['rtf'] / pool2['rtf']:.2f}x the one-world-per-flight pool")
    print(f"batched worlds, aggregate real time on {os.cpu_count()} cores: "
          f"{b['rtf']:.0f}x, {b['rtf'] / b['workers']:.0f}x per core (target >= "
          f"{TARGETS['batched_rtf']:.0f}x{vs_pool})")
    # the same batched pool sweep was flown again in each Dask pair: one sweep's wall moves
    # by several per cent from run to run, so the goals are also given at the median of all
    walls = [b["wall_s"]] + [p for p, _ in pairs.get("dask_batched", [])[1:]]
    if len(walls) > 1:
        mid = statistics.median(walls)
        rtf = b["rtf"] * b["wall_s"] / mid
        sharded = [c for c in crazy if c["physics_hz"] == physics_hz and c["devices_used"] > 1]
        vs_crazy = (f", {rtf / sharded[-1]['aggregate_rtf']:.2f} of crazyflow sharded at "
                    f"{physics_hz} Hz" if sharded else "")
        print(f"batched worlds, 2 workers, median of its {len(walls)} pool sweeps (walls "
              f"{', '.join(f'{w:.2f}' for w in walls)} s): {rtf:.0f}x, parallel efficiency "
              f"{b1['wall_s'] / (2 * mid):.2f}, {rtf / floor['rtf']:.2f} of the floor{vs_crazy}")
    for c in crazy:
        mine = b
        if c["physics_hz"] != physics_hz and "batched_low" in results and \
                round(1 / args.low_rate) == c["physics_hz"]:
            mine = results["batched_low"]
            print(f"batched quadformation at {c['physics_hz']} Hz / crazyflow at "
                  f"{c['physics_hz']} Hz, {c['devices_used']} device"
                  f"{'s' if c['devices_used'] > 1 else ''}: "
                  f"{mine['rtf'] / c['aggregate_rtf']:.2f}")
            mine = b
        print(f"batched quadformation / crazyflow aggregate real time at {c['physics_hz']} Hz"
              f"{' (its default)' if c['physics_hz_is_default'] else ''}, "
              f"{c['devices_used']} device{'s' if c['devices_used'] > 1 else ''}: "
              f"{b['rtf'] / c['aggregate_rtf']:.2f} (target >= "
              f"{TARGETS['batched_vs_crazyflow']:.2f})")
    failed = sum(r["failed"] for r in results.values())
    if failed:
        print(f"warning: {failed} flights did not complete")
    return 0


if __name__ == "__main__":
    sys.exit(main())
