"""The environments' speed beside the batched sweep's, crazyflow's vector env and
gym-pybullet-drones' single-drone env, in one run.

    python benchmarks/bench_envs.py [--worlds 1 16 64 256] [--duration 2] [--steps 600]
        [--crazyflow-python PATH] [--skip-crazyflow] [--gpd-python PATH] [--skip-gpd]

One process, one core (BLAS limited to one thread), the x case with the batch settings:

(a) ``gymnasium.make_vec("quadformation/Formation-v0", num_envs=K)`` in ``reference`` mode
    with uniform random actions: a warm-up of one whole episode and its next-step autoreset
    (every compiled kernel, the truncation and the autoreset paths compiled before the
    clock starts), then an explicit reset (K worlds' scenarios, gains, tables, the model)
    timed apart, per world, then ``--steps`` steps timed, the default more than an episode,
    so the next-step autoreset of every world is in the timing;
(b) the batched sweep's flight of the same K worlds (``batch.simulate_batch`` of K x-case
    scenarios of ``--duration`` s with the batch settings): its loop (the results'
    ``wall_time_s``), and the whole call with its set-up, per world;
(c) one ``FormationEnv`` step (reference and thrust_torque modes), mean over an episode.

Prints world-steps (control updates of one world) per second and the aggregate real-time
factor (simulated seconds of all worlds per wall second). No test asserts on these numbers.

Then, each in a subprocess under its own interpreter (they share no environment with this
project) and each skipped with a note when it is not installed:

(d) crazyflow's own vector env (``DroneReachPos-v0`` through ``make_vec``; JAX on the CPU;
    ``pip install 'quadformation[bench]'``) at the same K with random actions:
    benchmarks/crazyflow_vec_env.py under ``--crazyflow-python`` (default: this interpreter
    if crazyflow is importable here). Env-steps per second and simulated seconds per wall
    second (its env step's duration x K x env-steps per second); compilation and the first
    steps untimed; its physics and control rates and dtype are printed;
(e) gym-pybullet-drones' ``HoverAviary`` step with random actions at its own rates and at
    this project's (1 kHz physics, 250 Hz control): benchmarks/gym_pybullet_drones_step.py
    under ``--gpd-python`` (default: this interpreter if gym_pybullet_drones is importable
    here), beside (c).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import gymnasium as gym  # noqa: E402

import quadformation.envs  # noqa: E402,F401
from quadformation import batch  # noqa: E402
from quadformation.envs.single import FormationEnv  # noqa: E402
from quadformation.scenario import load_scenario  # noqa: E402
from subprocess_json import finds, last_json  # noqa: E402


HERE = Path(__file__).resolve().parent
CRAZYFLOW_SCRIPT = HERE / "crazyflow_vec_env.py"
GPD_SCRIPT = HERE / "gym_pybullet_drones_step.py"


def vector_rate(K: int, duration: float, steps: int) -> tuple[float, float]:
    """World-steps per second of the vector env; its reset's seconds per world."""
    short = [f"sim.duration={duration}", f"sim.final_window={min(duration, 1.0)}"]
    env = gym.make_vec("quadformation/Formation-v0", num_envs=K, scenario="x", overrides=short)
    env.reset(seed=0)
    env.action_space.seed(0)
    # warm-up: an episode, its truncation and the next-step autoreset (compiled kernels)
    for _ in range(round(duration * load_scenario("x").sim.control_rate) + 2):
        env.step(env.action_space.sample())
    t0 = time.perf_counter()
    env.reset(seed=0)
    reset = (time.perf_counter() - t0) / K
    actions = [env.action_space.sample() for _ in range(steps)]
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    wall = time.perf_counter() - t0
    env.close()
    return K * steps / wall, reset


def sweep_rate(K: int, duration: float) -> tuple[float, float]:
    """World-steps per second of the batched sweep's loop over K worlds; the whole call's
    seconds per world."""
    settings = [f"{k}={v}" for k, v in batch.BATCH_SETTINGS.items()]
    scs = [load_scenario("x", settings + [f"sim.duration={duration}",
                                          f"sim.final_window={min(duration, 1.0)}",
                                          f"seed={w}"]) for w in range(K)]
    batch.simulate_batch(scs[:1])  # compile
    t0 = time.perf_counter()
    res = batch.simulate_batch(scs)
    wall = time.perf_counter() - t0
    return sum(len(r.t) - 1 for r in res) / sum(r.wall_time_s for r in res), wall / K


def single_step_us(mode: str, duration: float) -> float:
    env = FormationEnv("x", overrides=[f"sim.duration={duration}",
                                       f"sim.final_window={min(duration, 1.0)}"],
                       action_mode=mode)
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape))
    env.action_space.seed(0)
    n, t0 = 0, time.perf_counter()
    while True:
        _, _, term, trunc, _ = env.step(env.action_space.sample() * 0.1)
        n += 1
        if term or trunc:
            break
    return (time.perf_counter() - t0) / n * 1e6


def run_script(python: str | None, module: str, script: Path, args: list[str],
               what: str) -> dict | None:
    """``script`` under ``python`` (default this one): its last JSON line, or None with a
    note printed (not installed, or it failed)."""
    python = python or sys.executable
    if not finds(python, module):
        print(f"# {what}: {module} is not importable by {python}; rows skipped")
        return None
    result, why = last_json([python, str(script), *args])
    if result is None:
        print(f"# {what}: {script.name} {why}")
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, nargs="+", default=[1, 16, 64, 256])
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--crazyflow-python", metavar="PATH", default=None,
                    help="interpreter with crazyflow for its vector env's rows (default: "
                         "this one, if crazyflow is importable here)")
    ap.add_argument("--skip-crazyflow", action="store_true", help="no crazyflow rows")
    ap.add_argument("--gpd-python", metavar="PATH", default=None,
                    help="interpreter with gym-pybullet-drones for its step's rows "
                         "(default: this one, if it is importable here)")
    ap.add_argument("--skip-gpd", action="store_true", help="no gym-pybullet-drones rows")
    args = ap.parse_args()
    threadpool_limits(1)
    dt = 1.0 / load_scenario("x").sim.control_rate
    print(f"# bench_envs  {platform.machine()}  {os.cpu_count()} cores  python "
          f"{platform.python_version()}  load average {os.getloadavg()[0]:.2f}")
    print(f"x case, {args.duration:g} s episodes, control period {dt * 1e3:g} ms")
    print("| K | vector env, world-steps/s | aggregate RTF | batched sweep loop, world-steps/s "
          "| aggregate RTF | ratio | vector reset, ms/world | sweep call, ms/world |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    ours = {}
    for K in args.worlds:
        v, reset = vector_rate(K, args.duration, args.steps)
        s, call = sweep_rate(K, args.duration)
        ours[K] = v * dt
        print(f"| {K} | {v:.0f} | {v * dt:.1f}x | {s:.0f} | {s * dt:.1f}x | {v / s:.2f} "
              f"| {reset * 1e3:.1f} | {call * 1e3:.1f} |", flush=True)
    single = {}
    for mode in ("reference", "thrust_torque"):
        single[mode] = us = single_step_us(mode, args.duration)
        print(f"one FormationEnv step ({mode}): {us:.0f} us ({dt * 1e6 / us:.1f}x real time)",
              flush=True)
    if not args.skip_crazyflow:
        cf = run_script(args.crazyflow_python, "crazyflow", CRAZYFLOW_SCRIPT,
                        ["--worlds", *map(str, args.worlds), "--steps", str(args.steps)],
                        "crazyflow")
        if cf is not None:
            print(f"\ncrazyflow {cf['crazyflow']} (JAX {cf['jax']}, CPU, {cf['dtype']}) "
                  f"{cf['env']} through make_vec: {cf['drones_per_world']} drone per world, "
                  f"{cf['env_step_s'] * 1e3:g} ms env step, {cf['physics_hz']} Hz "
                  f"{cf['dynamics']} physics ({cf['integrator']}), {cf['control']} control at "
                  f"{cf['attitude_hz']} Hz, random actions, {cf['steps']} steps timed after "
                  f"{cf['warmup']} untimed")
            print("| K | env-steps/s | world-steps/s | sim s per wall s (aggregate RTF) "
                  "| cores busy | resets in the timing | vector env here / crazyflow, "
                  "aggregate RTF |")
            print("| --- | --- | --- | --- | --- | --- | --- |")
            for r in cf["rows"]:
                mine = ours.get(r["worlds"])
                ratio = "-" if mine is None else f"{mine / r['sim_s_per_wall_s']:.1f}"
                print(f"| {r['worlds']} | {r['env_steps_per_s']:.0f} | "
                      f"{r['world_steps_per_s']:.0f} | {r['sim_s_per_wall_s']:.1f}x | "
                      f"{r['cores_busy']:.2f} | {r['resets']} | {ratio} |")
    if not args.skip_gpd:
        gpd = run_script(args.gpd_python, "gym_pybullet_drones", GPD_SCRIPT, [],
                         "gym-pybullet-drones")
        if gpd is not None:
            print(f"\ngym-pybullet-drones {gpd['gym_pybullet_drones']} {gpd['env']} "
                  f"(one drone, PyBullet DIRECT, {gpd['observation']} observation, "
                  f"{gpd['action']} action), random actions, {gpd['steps']} steps")
            print("| physics / control | one step | real time | physics steps per step |")
            print("| --- | --- | --- | --- |")
            for r in gpd["rows"]:
                print(f"| {r['physics_hz']} / {r['control_hz']} Hz | {r['step_us']:.0f} us | "
                      f"{r['rtf']:.1f}x | {r['physics_steps_per_env_step']} |")
            print(f"(one FormationEnv step, 4 drones, 1000 / {1 / dt:.0f} Hz: "
                  f"{single['reference']:.0f} us reference, {single['thrust_torque']:.0f} us "
                  "thrust_torque)")


if __name__ == "__main__":
    main()
