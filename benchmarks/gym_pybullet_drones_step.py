"""gym-pybullet-drones' single-drone RL env, ``HoverAviary``: the cost of one step with
uniform random actions.

    python benchmarks/gym_pybullet_drones_step.py [--steps 2000] [--rates 240:30 1000:250]

Standalone: it needs gym-pybullet-drones (not on PyPI; installed from its source, with
pybullet) and imports nothing from quadformation, so benchmarks/bench_envs.py can run it
with another interpreter. PyBullet runs headless (``DIRECT``, the env's ``gui=False``).

For each ``PHYSICS:CONTROL`` pair of ``--rates`` (Hz; the first its defaults, 240 Hz
PyBullet and a 30 Hz env step; the second this project's 1 kHz physics and 250 Hz control):
``HoverAviary(pyb_freq=PHYSICS, ctrl_freq=CONTROL)`` with its default kinematic
observation and RPM action, ``reset``, 20 untimed steps, then ``--steps`` timed steps of
actions drawn beforehand from its action space, the env reset (timed too) whenever an
episode ends (random rotor speeds end them: the drone leaves its box or tilts).

Prints ONE JSON line: per rate pair the mean step in microseconds, the env step's
simulated duration, the real-time factor (simulated s per wall s, one drone), the
physics steps per env step and the episodes ended; and the versions.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time


def rate_pair(text: str) -> tuple[int, int]:
    try:
        physics, control = (int(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected PHYSICS:CONTROL in Hz, got {text!r}")
    if physics < 1 or control < 1 or physics % control:
        raise argparse.ArgumentTypeError(f"{text}: the physics rate must be a multiple of "
                                         "the control rate")
    return physics, control


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="timed steps (default 2000)")
    ap.add_argument("--rates", type=rate_pair, nargs="+",
                    default=[(240, 30), (1000, 250)],
                    help="PHYSICS:CONTROL Hz pairs (default 240:30, its own, and 1000:250)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error("--steps must be >= 1")

    import gymnasium
    import numpy as np
    import pybullet

    from gym_pybullet_drones.envs.HoverAviary import HoverAviary

    try:
        from importlib.metadata import version
        gpd_version = version("gym-pybullet-drones")
    except Exception:  # noqa: BLE001 - a version is only reported
        gpd_version = "unknown"
    rows = []
    for physics, control in args.rates:
        env = HoverAviary(pyb_freq=physics, ctrl_freq=control, gui=False, record=False)
        env.reset(seed=args.seed)
        env.action_space.seed(args.seed)
        actions = [env.action_space.sample() for _ in range(20 + args.steps)]
        for a in actions[:20]:
            *_, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        ended = 0
        c0, w0 = time.process_time(), time.perf_counter()
        for a in actions[20:]:
            *_, term, trunc, _ = env.step(a)
            if term or trunc:
                ended += 1
                env.reset()
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        step = wall / args.steps
        rows.append({"physics_hz": env.PYB_FREQ, "control_hz": env.CTRL_FREQ,
                     "physics_steps_per_env_step": env.PYB_STEPS_PER_CTRL,
                     "env_step_s": 1.0 / env.CTRL_FREQ, "step_us": step * 1e6,
                     "rtf": 1.0 / env.CTRL_FREQ / step, "cores_busy": cpu / wall,
                     "episodes_ended": ended, "obs_shape": list(np.shape(env.reset()[0])),
                     "action_shape": list(env.action_space.shape)})
        env.close()
    print(json.dumps({
        "simulator": "gym-pybullet-drones", "env": "HoverAviary", "drones": 1,
        "observation": "kin", "action": "rpm", "rows": rows, "steps": args.steps,
        "gym_pybullet_drones": gpd_version, "pybullet_api": pybullet.getAPIVersion(),
        "gymnasium": gymnasium.__version__, "cpu_count": os.cpu_count(),
        "python": platform.python_version(), "load_average": os.getloadavg()[0],
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
