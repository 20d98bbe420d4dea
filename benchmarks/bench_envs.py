"""The environments' speed beside the batched sweep's, in one run.

    python benchmarks/bench_envs.py [--worlds 1 16 64 256] [--duration 2] [--steps 250]

One process, one core (BLAS limited to one thread), the x case with the batch settings:

(a) ``gymnasium.make_vec("quadformation/Formation-v0", num_envs=K)`` in ``reference`` mode
    with uniform random actions: ``--steps`` steps timed after a warm-up, the default more
    than an episode, so the next-step autoreset of every world is in the timing; the
    explicit reset (K worlds' scenarios, gains, tables, the model) timed apart, per world;
(b) the batched sweep's flight of the same K worlds (``batch.simulate_batch`` of K x-case
    scenarios of ``--duration`` s with the batch settings): its loop (the results'
    ``wall_time_s``), and the whole call with its set-up, per world;
(c) one ``FormationEnv`` step (reference and thrust_torque modes), mean over an episode.

Prints world-steps (control updates of one world) per second and the aggregate real-time
factor (simulated seconds of all worlds per wall second). No test asserts on these numbers.
"""

from __future__ import annotations

import argparse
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


def vector_rate(K: int, duration: float, steps: int) -> tuple[float, float]:
    """World-steps per second of the vector env; its reset's seconds per world."""
    short = [f"sim.duration={duration}", f"sim.final_window={min(duration, 1.0)}"]
    env = gym.make_vec("quadformation/Formation-v0", num_envs=K, scenario="x", overrides=short)
    env.reset(seed=0)
    t0 = time.perf_counter()
    env.reset(seed=0)
    reset = (time.perf_counter() - t0) / K
    env.action_space.seed(0)
    for _ in range(5):  # warm-up: compiled kernels
        env.step(env.action_space.sample())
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, nargs="+", default=[1, 16, 64, 256])
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--steps", type=int, default=600)
    args = ap.parse_args()
    threadpool_limits(1)
    dt = 1.0 / load_scenario("x").sim.control_rate
    print(f"x case, {args.duration:g} s episodes, control period {dt * 1e3:g} ms")
    print("| K | vector env, world-steps/s | aggregate RTF | batched sweep loop, world-steps/s "
          "| aggregate RTF | ratio | vector reset, ms/world | sweep call, ms/world |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for K in args.worlds:
        v, reset = vector_rate(K, args.duration, args.steps)
        s, call = sweep_rate(K, args.duration)
        print(f"| {K} | {v:.0f} | {v * dt:.1f}x | {s:.0f} | {s * dt:.1f}x | {v / s:.2f} "
              f"| {reset * 1e3:.1f} | {call * 1e3:.1f} |", flush=True)
    for mode in ("reference", "thrust_torque"):
        us = single_step_us(mode, args.duration)
        print(f"one FormationEnv step ({mode}): {us:.0f} us ({dt * 1e6 / us:.1f}x real time)")


if __name__ == "__main__":
    main()
