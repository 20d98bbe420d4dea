"""Train a follower policy with PPO (stable-baselines3) and compare it with the PDC.

    pip install -e ".[envs,rl]"
    python examples/train_formation.py [--minutes 8] [--envs 4] [--duration 10] [--normalize]
                                       [--out runs/ppo]

The task: ``quadformation/Formation-v0`` on the x case (``--duration`` s episodes) in
``reference`` mode, so the policy learns corrections on top of the scenario's own PDC (its
zero action *is* the PDC). PPO (an MLP of 64 x 64, initial action std e^-2) trains on
``--envs`` single envs through stable-baselines3's ``DummyVecEnv`` (stable-baselines3 expects
same-step autoreset; the batched ``make_vec`` env autoresets on the next step), for at most
``--timesteps`` steps or ``--minutes`` of wall time, whichever comes first; torch on one
thread; ``--normalize`` puts stable-baselines3's ``VecNormalize`` (running mean and std of
observations and returns) between them. Then the policy (deterministic) and the PDC (zero action) fly seeds 0-2 of x and
gusty with the same duration, and a table of their metrics is printed. Writes the policy
(``ppo_formation.zip``) and the learning curve (``learning_curve.csv``: episode, step,
return) into ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np


def make_env(duration: float, scenario: str = "x"):
    from quadformation.envs.single import FormationEnv

    return FormationEnv(scenario, overrides=[f"sim.duration={duration}",
                                             f"sim.final_window={min(duration, 5.0)}"])


def evaluate(policy, scenario: str, seed: int, duration: float) -> dict:
    """One episode: its return and the metrics of its result."""
    from quadformation.metrics import compute_metrics

    env = make_env(duration, scenario)
    obs, _ = env.reset(seed=seed)
    total = 0.0
    while True:
        action = policy(obs, env)
        obs, r, term, trunc, _ = env.step(action)
        total += r
        if term or trunc:
            break
    m = compute_metrics(env.result())
    return {"return": total, "status": env.result().status,
            "radius_cm": 100 * m.formation_radius_error_m,
            "neighbour_cm": 100 * m.neighbour_distance_error_m,
            "max_tilt_deg": m.max_tilt_deg}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=1_000_000)
    ap.add_argument("--minutes", type=float, default=8.0)
    ap.add_argument("--envs", type=int, default=4)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--normalize", action=argparse.BooleanOptionalAction, default=False,
                    help="VecNormalize observations and rewards (saved beside the policy)")
    ap.add_argument("--out", default="runs/ppo_formation")
    args = ap.parse_args()

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    curve: list[tuple[int, int, float]] = []

    class Budget(BaseCallback):
        """Stops at the wall-time budget; records every finished episode's return."""

        def __init__(self):
            super().__init__()
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    curve.append((len(curve) + 1, self.num_timesteps, info["episode"]["r"]))
            return time.perf_counter() - self.t0 < 60 * args.minutes

    vec = DummyVecEnv([lambda: Monitor(make_env(args.duration)) for _ in range(args.envs)])
    vec.seed(0)
    if args.normalize:  # running mean and std of observations and returns
        vec = VecNormalize(vec, norm_obs=True, norm_reward=True, gamma=0.99)
    model = PPO("MlpPolicy", vec, n_steps=512, batch_size=256, learning_rate=3e-4,
                policy_kwargs=dict(net_arch=[64, 64], log_std_init=-2.0), seed=0, verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=Budget())
    wall = time.perf_counter() - t0
    model.save(out / "ppo_formation.zip")
    if args.normalize:
        vec.save(str(out / "vec_normalize.pkl"))
        vec.training = False
    with open(out / "learning_curve.csv", "w", newline="") as fh:
        csv.writer(fh).writerows([("episode", "step", "return"), *curve])
    print(f"trained {model.num_timesteps} steps ({len(curve)} episodes) in {wall / 60:.1f} min")
    if curve:
        first = np.mean([c[2] for c in curve[:args.envs]])
        last = np.mean([c[2] for c in curve[-args.envs:]])
        print(f"episode return: first {args.envs} {first:.2f}, last {args.envs} {last:.2f}")

    def ppo(obs, env):
        if args.normalize:
            obs = vec.normalize_obs(obs)
        return model.predict(obs, deterministic=True)[0]

    def pdc(obs, env):
        return np.zeros(env.action_space.shape, dtype=np.float32)

    print("| scenario | seed | policy | status | return | radius error cm | neighbour error cm "
          "| max tilt deg |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for scenario in ("x", "gusty"):
        for seed in range(args.seeds):
            for name, policy in (("pdc", pdc), ("ppo", ppo)):
                e = evaluate(policy, scenario, seed, args.duration)
                print(f"| {scenario} | {seed} | {name} | {e['status']} | {e['return']:.2f} "
                      f"| {e['radius_cm']:.2f} | {e['neighbour_cm']:.2f} "
                      f"| {e['max_tilt_deg']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
