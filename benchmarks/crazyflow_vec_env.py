"""crazyflow's own vector environment on the CPU: ``DroneReachPos-v0`` through
``gymnasium.make_vec``, stepped with uniform random actions.

    python benchmarks/crazyflow_vec_env.py [--worlds 1 16 64 256] [--steps 600] [--warmup 50]

Standalone: it needs crazyflow (``pip install 'quadformation[bench]'``, or any environment
with ``crazyflow>=0.4`` and gymnasium) and imports nothing from quadformation, so
benchmarks/bench_envs.py can run it with another interpreter. JAX is pinned to the CPU
(``JAX_PLATFORMS=cpu``, crazyflow_rollout.pin_cpu), in float32 (crazyflow's default).

For each K: ``make_vec("DroneReachPos-v0", num_envs=K)`` (crazyflow's registration: its
``ReachPosEnv`` as the vector entry point, one drone per world, its own defaults), ``reset``,
then ``--warmup`` steps untimed (JAX traces and compiles the step, the masked reset and the
observation and reward functions on first use), then ``--steps`` timed steps of actions drawn
beforehand from the action space (collective thrust and attitude set-points). Each step
waits for its observation and reward (``jax.block_until_ready``), as a training loop that
reads them does. Random attitudes crash the drones, so the next-step autoreset of crashed
worlds is part of the timing (``resets`` counts them).

Prints ONE JSON line: per K the env-steps per second, world-steps per second, simulated
seconds per wall second (env step duration x K x env-steps per second), CPU s per wall s
(cores busy) and the resets; and the env's step duration, physics and control rates, drones
per world, dtype, dynamics, drone and versions.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

from crazyflow_rollout import pin_cpu  # beside this script; imports no simulator


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, nargs="+", default=[1, 16, 64, 256],
                    help="numbers of parallel worlds (default 1 16 64 256)")
    ap.add_argument("--steps", type=int, default=600, help="timed steps per K (default 600)")
    ap.add_argument("--warmup", type=int, default=50,
                    help="untimed steps first, compilation included (default 50)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if min(args.worlds) < 1 or args.steps < 1 or args.warmup < 1:
        ap.error("--worlds, --steps and --warmup must be >= 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    pin_cpu(1)  # before jax is imported

    import crazyflow
    import crazyflow.envs  # registers DroneReachPos-v0
    import gymnasium
    import jax
    import numpy as np

    rows, about = [], {}
    for K in args.worlds:
        t0 = time.perf_counter()
        env = gymnasium.make_vec("DroneReachPos-v0", num_envs=K)
        base = env.unwrapped if hasattr(env, "unwrapped") else env
        env.reset(seed=args.seed)
        env.action_space.seed(args.seed)
        actions = [np.asarray(env.action_space.sample()) for _ in range(args.warmup + args.steps)]
        for a in actions[:args.warmup]:
            jax.block_until_ready(env.step(a)[:2])
        warm = time.perf_counter() - t0
        resets = 0
        c0, w0 = time.process_time(), time.perf_counter()
        for a in actions[args.warmup:]:
            obs, reward, terminated, truncated, _ = env.step(a)
            jax.block_until_ready((obs, reward))
            resets += int(np.count_nonzero(np.asarray(terminated | truncated)))
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        dt = 1.0 / base.freq
        sim = base.sim
        rows.append({"worlds": K, "env_steps_per_s": args.steps / wall,
                     "world_steps_per_s": K * args.steps / wall,
                     "sim_s_per_wall_s": K * args.steps * dt / wall, "wall_s": wall,
                     "cores_busy": cpu / wall, "resets": resets, "warmup_s": warm})
        about = {"env_step_s": dt, "env_hz": base.freq, "physics_hz": sim.freq,
                 "substeps": base.n_substeps, "control": str(sim.control),
                 "attitude_hz": sim.data.controls.attitude.freq,
                 "drones_per_world": sim.n_drones, "dtype": str(sim.data.states.pos.dtype),
                 "dynamics": str(sim.dynamics), "integrator": str(sim.integrator),
                 "drone": str(sim.drone), "max_episode_s": base.max_episode_time}
        env.close()
    print(json.dumps({
        "simulator": "crazyflow", "env": "DroneReachPos-v0", "rows": rows, **about,
        "steps": args.steps, "warmup": args.warmup, "crazyflow": crazyflow.__version__,
        "jax": jax.__version__, "jax_devices": [str(d) for d in jax.devices()],
        "cpu_count": os.cpu_count(), "python": platform.python_version(),
        "load_average": os.getloadavg()[0],
        "method": "make_vec, random actions drawn ahead, block_until_ready each step",
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
