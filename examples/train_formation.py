"""Train a follower policy with PPO (stable-baselines3) and compare it with the PDC in sweeps.

    pip install -e ".[envs,rl]"
    python examples/train_formation.py [--minutes 8] [--envs 4] [--duration 10] [--normalize]
                                       [--seeds 3] [--out runs/ppo_formation]

The task: ``quadformation/Formation-v0`` on the x case (``--duration`` s episodes) in
``reference`` mode, so the policy learns corrections on top of the scenario's own PDC (its
zero action *is* the PDC). PPO (an MLP of 64 x 64, initial action std e^-2) trains on
``--envs`` single envs through stable-baselines3's ``DummyVecEnv`` (stable-baselines3 expects
same-step autoreset; the batched ``make_vec`` env autoresets on the next step), for at most
``--timesteps`` steps or ``--minutes`` of wall time, whichever comes first; torch on one
thread; ``--normalize`` puts stable-baselines3's ``VecNormalize`` (running mean and std of
observations and returns) between them. Writes the policy (``ppo_formation.zip``) and the
learning curve (``learning_curve.csv``: episode, step, return) into ``--out``.

Then :func:`evaluate` flies the trained policy (deterministic) against the PDC through the
sweep machinery: the policy is registered as the law ``policy``
(:func:`quadformation.envs.episode.policy_law`: the env's observation of each follower, the
policy's correction, the PDC on the corrected reference), and for each of x and gusty a
sweep of ``control.law`` in {pdc, policy} x ``--seeds`` draws (each draw's scenario seed the
same under both laws) flies on an in-process executor, where the policy lives. Each sweep's
folder (``--out``/eval/<scenario>: results.parquet, results.csv, summary.md, figures) is
rewritten by every run; the per-sample table and each sweep's summary are printed.
"""

from __future__ import annotations

import argparse
import csv
import shutil
import time
from pathlib import Path

import numpy as np

#: The law name under which :func:`evaluate` registers the policy.
POLICY = "policy"
#: Columns of the printed comparison (metrics of the sweep's rows): header, column, scale.
COLUMNS = (("radius error cm", "formation_radius_error_m", 100.0),
           ("neighbour error cm", "neighbour_distance_error_m", 100.0),
           ("max tilt deg", "max_tilt_deg", 1.0))


def make_env(duration: float, scenario: str = "x"):
    from quadformation.envs.single import FormationEnv

    return FormationEnv(scenario, overrides=[f"sim.duration={duration}",
                                             f"sim.final_window={min(duration, 5.0)}"])


def evaluate(policy, out: Path, *, scenarios=("x", "gusty"), seeds: int = 3,
             duration: float = 10.0, figures: bool = True) -> dict:
    """Fly ``policy`` and the PDC through sweeps: for each scenario, ``control.law`` in
    {pdc, policy} x ``seeds`` draws, ``duration`` s flights (metrics over the last
    min(duration, 5) s), on an in-process executor.

    Parameters
    ----------
    policy : ``policy(obs) -> action``, the env's ``reference`` mode: obs (n, 53) float32,
        the followers' observations; action (n, 3) in [-1, 1].
    out : folder; each scenario's sweep goes to ``out/<scenario>`` (a sweep there before
        is removed first).

    Returns
    -------
    dict scenario -> (SweepOutcome, rows: the sweep's results table as a list of dicts)
    """
    import pyarrow.parquet as pq

    from quadformation.envs.episode import policy_law
    from quadformation.laws import register, unregister
    from quadformation.sweeps import in_process_executor, run_sweep, sweep_from_dict

    out = Path(out)
    register(policy_law(policy, name=POLICY, doc="the policy under evaluation"),
             package="examples/train_formation.py")
    results = {}
    try:
        for scenario in scenarios:
            spec = sweep_from_dict({
                "name": f"{scenario}_{POLICY}_vs_pdc", "base": scenario, "seed": 0, "batch": 1,
                "description": f"{scenario}: the trained policy against the PDC alone",
                "set": {"sim.duration": duration, "sim.final_window": min(duration, 5.0)},
                "grid": {"control.law": ["pdc", POLICY]},
                "random": {"samples": seeds}})
            folder = out / scenario
            if (folder / "samples.jsonl").exists():  # this example's sweep of an earlier run
                shutil.rmtree(folder)
            outcome = run_sweep(spec, folder, in_process_executor, progress=False,
                                figures=figures)
            results[scenario] = (outcome, pq.read_table(outcome.files["parquet"]).to_pylist())
    finally:
        unregister(POLICY)
    return results


def comparison_table(results: dict) -> str:
    """The sweeps' rows side by side, a Markdown table: scenario, draw, seed, law, status,
    and the metrics of :data:`COLUMNS`."""
    lines = ["| scenario | draw | seed | law | status | "
             + " | ".join(h for h, _, _ in COLUMNS) + " |",
             "| --- | --- | --- | --- | --- | " + " | ".join("---" for _ in COLUMNS) + " |"]
    for scenario, (_, rows) in results.items():
        seeds = list(dict.fromkeys(r["seed"] for r in rows))
        for r in sorted(rows, key=lambda r: (seeds.index(r["seed"]), r["sample_id"])):
            cells = ["n/a" if r[c] is None else f"{s * r[c]:.2f}" for _, c, s in COLUMNS]
            lines.append(f"| {scenario} | {seeds.index(r['seed'])} | {r['seed']} | "
                         f"{r['control.law']} | {r['status']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def train(args):
    """PPO on the x case; returns (model, the VecNormalize wrapper or None, the learning
    curve [(episode, step, return)], wall time s)."""
    try:
        import torch
        from stable_baselines3 import PPO
    except ImportError as exc:
        raise SystemExit(f"examples/train_formation.py needs the rl extra ({exc.name} is not "
                         'installed): pip install -e ".[envs,rl]"') from None
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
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
    return model, vec if args.normalize else None, curve, time.perf_counter() - t0


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=1_000_000)
    ap.add_argument("--minutes", type=float, default=8.0)
    ap.add_argument("--envs", type=int, default=4)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--seeds", type=int, default=3, help="draws per law and scenario")
    ap.add_argument("--normalize", action=argparse.BooleanOptionalAction, default=False,
                    help="VecNormalize observations and rewards (saved beside the policy)")
    ap.add_argument("--figures", action=argparse.BooleanOptionalAction, default=True,
                    help="the sweeps' figures")
    ap.add_argument("--out", default="runs/ppo_formation")
    args = ap.parse_args(argv)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model, norm, curve, wall = train(args)
    model.save(out / "ppo_formation.zip")
    if norm is not None:
        norm.save(str(out / "vec_normalize.pkl"))
        norm.training = False
    with open(out / "learning_curve.csv", "w", newline="") as fh:
        csv.writer(fh).writerows([("episode", "step", "return"), *curve])
    print(f"trained {model.num_timesteps} steps ({len(curve)} episodes) in {wall / 60:.1f} min")
    if curve:
        first = np.mean([c[2] for c in curve[:args.envs]])
        last = np.mean([c[2] for c in curve[-args.envs:]])
        print(f"episode return: first {args.envs} {first:.2f}, last {args.envs} {last:.2f}")

    def ppo(obs):
        if norm is not None:
            obs = norm.normalize_obs(obs)
        return model.predict(obs, deterministic=True)[0]

    results = evaluate(ppo, out / "eval", seeds=args.seeds, duration=args.duration,
                       figures=args.figures)
    print(comparison_table(results))
    for scenario, (outcome, _) in results.items():
        print()
        print(Path(outcome.files["summary"]).read_text(encoding="utf-8"))
    return results


if __name__ == "__main__":
    main()
