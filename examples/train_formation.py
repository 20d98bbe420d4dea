"""Train a residual policy on top of the PDC (stable-baselines3 PPO) and compare it with the
PDC in sweeps.

    pip install -e ".[envs,rl]"
    python examples/train_formation.py [--minutes 30] [--seeds 20] [--out runs/ppo_formation]
                                       [--envs 16] [--policy-rate 25] [--warmup 100000]

The task: ``quadformation/Formation-v0`` on the gusty case (``--scenario``), ``reference``
mode, so the policy's action is a residual on the PDC's position references (its zero
action *is* the PDC), acting at ``--policy-rate`` Hz (each action held over the control
updates of a step), the relative observations and the bounded reward
(:mod:`quadformation.envs.observe`: the slot in the target shape, radius, neighbours,
tilt, the residual's size). Every training episode has its own seed (each world's
generator), so the turbulence, gust timing noise, sensor noise and link losses differ.

The recipe (residual RL): the policy's last layer starts at zero, so the first evaluation
is the PDC's, bit for bit; the critic is warmed up on the base policy (``--warmup`` steps
with the actor frozen) before the actor moves; PPO (separate actor and critic MLPs, small
initial action noise) trains on ``--envs`` batched worlds in one MuJoCo model
(:class:`quadformation.envs.sb3.FormationSB3VecEnv`, same-step autoreset), torch on one
thread, for at most ``--timesteps`` steps or ``--minutes`` of wall time. A progress bar
shows it; every ``--eval-every`` steps the deterministic policy flies ``--eval-worlds``
fixed-seed episodes (its return beside the zero action's). Writes into ``--out``: the
policy (``ppo_formation.zip``), the training episodes' returns (``learning_curve.csv``:
episode, step, return), the evaluations (``evaluation_curve.csv``) and their figure
(``learning_curve.png``).

Then :func:`evaluate` flies the trained policy (deterministic) against the PDC through the
sweep machinery: the policy is registered as the law ``policy``
(:func:`quadformation.envs.episode.policy_law`: the env's observation of each follower, the
policy's correction held over its step, the PDC on the corrected reference), and for each of
x and gusty a sweep of ``control.law`` in {pdc, policy} x draws (``--seeds`` for gusty, one
for x, which has no randomness; each draw's scenario seed the same under both laws, and
drawn from the sweep's own seed, never a training episode's) flies on an in-process
executor, where the policy lives. Each sweep's folder (``--out``/eval/<scenario>:
results.parquet, results.csv, summary.md, figures) is rewritten by every run; the
per-sample table, the paired comparison (:func:`paired`) and each sweep's summary are
printed.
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
COLUMNS = (("shape residual cm", "shape_residual_rms_m", 100.0),
           ("radius error cm", "formation_radius_error_m", 100.0),
           ("neighbour error cm", "neighbour_distance_error_m", 100.0),
           ("max tilt deg", "max_tilt_deg", 1.0))
#: The metrics :func:`paired` compares, per seed: (name, column).
PAIRED = (("shape residual", "shape_residual_rms_m"),
          ("radius error", "formation_radius_error_m"),
          ("neighbour error", "neighbour_distance_error_m"))
#: The sweeps' own seed (their draws' scenario seeds derive from it): the held-out seeds.
EVAL_SEED = 2026
#: Seeds of the learning curve's evaluation episodes (world w: EVAL_CURVE_SEED + w).
EVAL_CURVE_SEED = 10_000
#: The reset options of a calm training episode (``--calm``): the scenario without its
#: wind, so that the residual learns to leave the PDC alone where it does well.
CALM = {"wind.mean": [0.0, 0.0, 0.0], "wind.turbulence": "off", "wind.gust_amplitude": [0.0]}


def calm_episodes(fraction: float):
    """``episode_options(world, rng)`` of the training worlds: :data:`CALM` with
    probability ``fraction``, else the scenario as it is."""
    def options(world, rng):
        return dict(CALM) if rng.random() < fraction else None
    return options


def _window(duration) -> list[str]:
    if duration is None:
        return []
    return [f"sim.duration={duration}", f"sim.final_window={min(duration, 5.0)}"]


def make_env(duration: float | None, scenario: str = "x", **env):
    """A single env of the task (``env``: FormationEnv's policy_rate, observation, ...)."""
    from quadformation.envs.single import FormationEnv

    return FormationEnv(scenario, overrides=_window(duration), **env)


def evaluate(policy, out: Path, *, scenarios=("x", "gusty"), seeds: int = 3,
             duration: float | None = 10.0, figures: bool = True, seeds_of=None,
             sweep_seed: int = 0, **env) -> dict:
    """Fly ``policy`` and the PDC through sweeps: for each scenario, ``control.law`` in
    {pdc, policy} x ``seeds`` draws (``seeds_of[scenario]`` where given), ``duration`` s
    flights (None: the scenario's; metrics over the last min(duration, 5) s), on an
    in-process executor.

    Parameters
    ----------
    policy : ``policy(obs) -> action``, the env's ``reference`` mode: obs (n, size)
        float32, the followers' observations; action (n, 3) in [-1, 1].
    out : folder; each scenario's sweep goes to ``out/<scenario>`` (a sweep there before
        is removed first).
    sweep_seed : the sweeps' seed, from which their draws' scenario seeds derive.
    env : the env's ``policy_rate``, ``observation``, ``absolute`` (:class:`PolicyLaw`).

    Returns
    -------
    dict scenario -> (SweepOutcome, rows: the sweep's results table as a list of dicts)
    """
    import pyarrow.parquet as pq

    from quadformation.envs.episode import policy_law
    from quadformation.laws import register, unregister
    from quadformation.sweeps import in_process_executor, run_sweep, sweep_from_dict

    out = Path(out)
    register(policy_law(policy, name=POLICY, doc="the policy under evaluation", **env),
             package="examples/train_formation.py")
    results = {}
    try:
        for scenario in scenarios:
            spec = {
                "name": f"{scenario}_{POLICY}_vs_pdc", "base": scenario, "seed": sweep_seed,
                "batch": 1, "description": f"{scenario}: the trained policy against the PDC",
                "grid": {"control.law": ["pdc", POLICY]},
                "random": {"samples": (seeds_of or {}).get(scenario, seeds)}}
            if duration is not None:
                spec["set"] = {"sim.duration": duration, "sim.final_window": min(duration, 5.0)}
            folder = out / scenario
            if (folder / "samples.jsonl").exists():  # this example's sweep of an earlier run
                shutil.rmtree(folder)
            outcome = run_sweep(sweep_from_dict(spec), folder, in_process_executor,
                                progress=False, figures=figures)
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


def pairs(rows: list[dict]) -> list[tuple[dict, dict]]:
    """(pdc row, policy row) of each seed, in draw order: the sweep flies both laws at
    every draw's seed (common random numbers)."""
    by_law = {law: {r["seed"]: r for r in rows if r["control.law"] == law}
              for law in ("pdc", POLICY)}
    if by_law["pdc"].keys() != by_law[POLICY].keys():
        raise ValueError("the sweep's draws are not paired by seed")
    return [(by_law["pdc"][s], by_law[POLICY][s]) for s in by_law["pdc"]]


def paired(rows: list[dict]) -> dict:
    """Per metric of :data:`PAIRED`: the mean over seeds of each law, the mean paired
    difference policy - pdc with its 95 % confidence interval (Student's t over the
    seeds), and the mean over seeds of the relative change (policy - pdc) / pdc with its
    own interval alike; ``crashed``: seeds where either law did not complete."""
    ps = pairs(rows)
    out = {"seeds": len(ps), "crashed": [p["seed"] for p, q in ps
                                         if p["status"] != "completed"
                                         or q["status"] != "completed"]}
    for name, col in PAIRED:
        base = np.array([p[col] for p, _ in ps], dtype=float)
        mine = np.array([q[col] for _, q in ps], dtype=float)
        d = mine - base
        m, half = float(np.mean(d)), _half_width(d)
        rel = d / base
        mr, hr = float(np.mean(rel)), _half_width(rel)
        out[name] = {"pdc": float(np.mean(base)), "policy": float(np.mean(mine)),
                     "difference": m, "ci95": (m - half, m + half), "relative": mr,
                     "relative_ci95": (mr - hr, mr + hr)}
    return out


def _half_width(x: np.ndarray) -> float:
    """Half the 95 % confidence interval of the mean of x (Student's t; 0 for one value
    or no spread)."""
    from scipy import stats

    if len(x) < 2 or not np.std(x) > 0:
        return 0.0
    return float(stats.t.ppf(0.975, len(x) - 1) * np.std(x, ddof=1) / np.sqrt(len(x)))


def paired_table(scenario: str, p: dict) -> str:
    """:func:`paired` as a Markdown table (cm; relative change in %)."""
    lines = [f"{scenario}: {p['seeds']} seeds paired, crashed: {p['crashed'] or 'none'}",
             "", "| metric | pdc, cm | policy, cm | policy - pdc, cm (95 % CI) | "
             "change per seed, mean (95 % CI) |",
             "| --- | --- | --- | --- | --- |"]
    for name, _ in PAIRED:
        q = p[name]
        lo, hi = q["ci95"]
        rlo, rhi = q["relative_ci95"]
        lines.append(f"| {name} | {100 * q['pdc']:.2f} | {100 * q['policy']:.2f} | "
                     f"{100 * q['difference']:+.2f} ({100 * lo:+.2f}, {100 * hi:+.2f}) | "
                     f"{100 * q['relative']:+.1f} % ({100 * rlo:+.1f}, {100 * rhi:+.1f}) |")
    return "\n".join(lines)


def zero_init(model) -> None:
    """The policy's last layer (the action mean's) at zero: the deterministic action is 0,
    the PDC itself, until training moves it."""
    import torch

    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()


def actor_parameters(model) -> list:
    """The parameters of the actor alone (its MLP, the mean's layer, the log std)."""
    pol = model.policy
    return (list(pol.mlp_extractor.policy_net.parameters())
            + list(pol.action_net.parameters()) + [pol.log_std])


def deterministic(model):
    """``policy(obs) -> action`` of the model's deterministic action, obs (n, size): of the
    whole formation's, or row by row for a policy shared by the followers (its
    observation space one row)."""
    shared = len(model.observation_space.shape) == 1

    def act(obs):
        return model.predict(obs, deterministic=True)[0] if not shared else \
            model.predict(obs.reshape(-1, obs.shape[-1]), deterministic=True)[0]
    return act


def batched(model):
    """``policy(obs (K, n, size)) -> actions (K, n, dim)`` of the model's deterministic
    action over a vector env's worlds."""
    one = deterministic(model)

    def act(obs):
        return np.asarray(one(obs)).reshape(obs.shape[:2] + (-1,))
    return act


def episode_returns(venv, policy, seeds: list[int]) -> np.ndarray:
    """(worlds,) the return of each world's first episode from ``seeds``, flown by
    ``policy(obs (K, n, size)) -> actions (K, n, dim)`` in the vector env ``venv``
    (next-step autoreset; each world's return stops at its episode's end)."""
    obs, _ = venv.reset(seed=list(seeds))
    total = np.zeros(venv.num_envs)
    live = np.ones(venv.num_envs, dtype=bool)
    while live.any():
        obs, r, term, trunc, _ = venv.step(policy(obs))
        total[live] += r[live]
        live &= ~(term | trunc)
    return total


def train(args, out: Path):
    """PPO on the task; returns (model, training curve [(episode, step, return)],
    evaluation curve [(step, return, zero-action return)], wall time s of the training:
    set-up, learning and the evaluations within it, which ``--minutes`` bounds)."""
    try:
        import torch
        from stable_baselines3 import PPO
    except ImportError as exc:
        raise SystemExit(f"examples/train_formation.py needs the rl extra ({exc.name} is not "
                         'installed): pip install -e ".[envs,rl]"') from None
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor
    from tqdm import tqdm

    from quadformation.envs.sb3 import FormationSB3VecEnv
    from quadformation.envs.vector import FormationVectorEnv

    t_start = time.perf_counter()  # the budget covers the set-up and evaluations too
    torch.set_num_threads(1)
    env = dict(scenario=args.scenario, overrides=_window(args.duration),
               policy_rate=args.policy_rate)
    vec = VecMonitor(FormationSB3VecEnv(args.envs, episode_options=calm_episodes(args.calm),
                                        agents=args.agents, **env))
    vec.seed(args.seed)
    model = PPO("MlpPolicy", vec, n_steps=args.n_steps, batch_size=args.batch_size,
                n_epochs=args.epochs, learning_rate=args.lr, gamma=args.gamma,
                gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, max_grad_norm=0.5,
                policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[128, 128]),
                                   log_std_init=args.log_std, activation_fn=torch.nn.Tanh),
                seed=args.seed, verbose=0, device="cpu")
    zero_init(model)
    evaluator = FormationVectorEnv(args.eval_worlds, **env)
    eval_seeds = [EVAL_CURVE_SEED + w for w in range(args.eval_worlds)]
    n, dim = evaluator.single_action_space.shape
    zero = float(np.mean(episode_returns(
        evaluator, lambda obs: np.zeros((len(obs), n, dim), np.float32), eval_seeds)))

    def policy_return() -> float:
        return float(np.mean(episode_returns(evaluator, batched(model), eval_seeds)))

    curve: list[tuple[int, int, float]] = []
    evals: list[tuple[int, float, float]] = [(0, policy_return(), zero)]
    actor = actor_parameters(model)

    class Recipe(BaseCallback):
        """Freezes the actor for the critic's warm-up, evaluates the deterministic policy
        every ``--eval-every`` steps, records the training episodes' returns, shows a
        progress bar and stops at the wall-time budget."""

        def __init__(self):
            super().__init__()
            self.next_eval = args.eval_every
            self.bar = tqdm(total=args.timesteps, unit="step", desc="training",
                            mininterval=2.0, smoothing=0.05)
            self.frozen = args.warmup > 0

        def _on_training_start(self) -> None:
            for p in actor:
                p.requires_grad_(not self.frozen)

        def _on_rollout_end(self) -> None:  # before each PPO update
            if self.frozen and self.num_timesteps >= args.warmup:
                self.frozen = False
                for p in actor:
                    p.requires_grad_(True)

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    curve.append((len(curve) + 1, self.num_timesteps, info["episode"]["r"]))
            self.bar.update(self.num_timesteps - self.bar.n)
            if self.num_timesteps >= self.next_eval:
                self.next_eval += args.eval_every
                evals.append((self.num_timesteps, policy_return(), zero))
                self.bar.set_postfix(eval=f"{evals[-1][1]:.1f}", zero=f"{zero:.1f}")
            return time.perf_counter() - t_start < 60 * args.minutes

        def _on_training_end(self) -> None:
            self.bar.close()

    model.learn(total_timesteps=args.timesteps, callback=Recipe())
    wall = time.perf_counter() - t_start
    if evals[-1][0] != model.num_timesteps:  # after the budget: not counted in it
        evals.append((model.num_timesteps, policy_return(), zero))
    evaluator.close()
    vec.close()
    return model, curve, evals, wall


def plot_curve(evals, path: Path, title: str) -> None:
    """The deterministic evaluation return against training steps, the zero action's as a
    line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [e[0] for e in evals]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(steps, [e[1] for e in evals], "o-", label="policy (deterministic)")
    ax.axhline(evals[0][2], color="k", ls="--", label="zero action (the PDC alone)")
    ax.set_xlabel("training steps")
    ax.set_ylabel("evaluation return (mean of its episodes)")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=5_000_000, help="at most (env steps)")
    ap.add_argument("--minutes", type=float, default=30.0, help="wall-time budget of training")
    ap.add_argument("--envs", type=int, default=16, help="batched worlds")
    ap.add_argument("--scenario", default="gusty")
    ap.add_argument("--duration", type=float, default=None,
                    help="s per episode in training and evaluation (default: the scenario's)")
    ap.add_argument("--policy-rate", type=float, default=25.0, help="Hz")
    ap.add_argument("--agents", action=argparse.BooleanOptionalAction, default=False,
                    help="one policy shared by the followers, each an agent (parameter "
                         "sharing), instead of one for the formation")
    ap.add_argument("--calm", type=float, default=0.3,
                    help="fraction of training episodes without wind (CALM)")
    ap.add_argument("--warmup", type=int, default=100_000,
                    help="steps of critic warm-up, the actor frozen")
    ap.add_argument("--n-steps", type=int, default=256, help="PPO rollout steps per world")
    ap.add_argument("--batch-size", type=int, default=1024)
    ap.add_argument("--epochs", type=int, default=5)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--gamma", type=float, default=0.98)
    ap.add_argument("--log-std", type=float, default=-1.5, help="initial log std of the noise")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--eval-every", type=int, default=200_000)
    ap.add_argument("--eval-worlds", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=20, help="held-out draws of the scenario")
    ap.add_argument("--figures", action=argparse.BooleanOptionalAction, default=True,
                    help="the sweeps' figures")
    ap.add_argument("--out", default="runs/ppo_formation")
    args = ap.parse_args(argv)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model, curve, evals, wall = train(args, out)
    model.save(out / "ppo_formation.zip")
    with open(out / "learning_curve.csv", "w", newline="") as fh:
        csv.writer(fh).writerows([("episode", "step", "return"), *curve])
    with open(out / "evaluation_curve.csv", "w", newline="") as fh:
        csv.writer(fh).writerows([("step", "return", "zero_action_return"), *evals])
    plot_curve(evals, out / "learning_curve.png",
               f"{args.scenario}, {args.policy_rate:g} Hz, {args.envs} worlds"
               + (", a policy shared by the followers" if args.agents else ""))
    print(f"trained {model.num_timesteps} steps ({len(curve)} episodes) in {wall / 60:.1f} min")
    print(f"evaluation return: zero action {evals[0][2]:.2f}, first {evals[0][1]:.2f}, "
          f"best {max(e[1] for e in evals):.2f}, last {evals[-1][1]:.2f}")

    results = evaluate(deterministic(model), out / "eval", scenarios=("x", args.scenario),
                       seeds=args.seeds, seeds_of={"x": 1}, duration=args.duration,
                       figures=args.figures, sweep_seed=EVAL_SEED,
                       policy_rate=args.policy_rate)
    print(comparison_table(results))
    for scenario, (outcome, rows) in results.items():
        print()
        print(paired_table(scenario, paired(rows)))
        print()
        print(Path(outcome.files["summary"]).read_text(encoding="utf-8"))
    return results


if __name__ == "__main__":
    main()
