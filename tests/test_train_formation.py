"""examples/train_formation.py's pipeline at a tiny budget (it learns nothing here): the
wiring of PPO on the batched worlds, the zero-initialised residual whose first evaluation
is the PDC's, and the evaluation's pairing by seed. Skipped without stable-baselines3 (the
optional rl extra); the evaluation alone is tested without it in tests/test_examples.py."""

import csv
import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("stable_baselines3")
# torch's optimisers import torch._dynamo, which loads triton (in torch's default wheel)
# and its LLVM; loaded after Mesa's (llvmpipe, the render tests' EGL) it segfaults in the
# same process. Loaded here, at collection, it comes first.
import torch._dynamo  # noqa: E402,F401

REPO = Path(__file__).resolve().parents[1]


def example():
    spec = importlib.util.spec_from_file_location(
        "train_formation", REPO / "examples" / "train_formation.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow  # torch, PPO, four flights through two sweeps: about 15-50 s
def test_the_pipeline_trains_saves_and_compares_paired_by_seed(tmp_path, capsys):
    ex = example()
    out = tmp_path / "run"
    results = ex.main(["--timesteps", "128", "--envs", "2", "--n-steps", "32",
                       "--batch-size", "32", "--epochs", "1", "--warmup", "64",
                       "--eval-every", "64", "--eval-worlds", "1", "--duration", "0.2",
                       "--seeds", "2", "--no-figures", "--out", str(out)])
    printed = capsys.readouterr().out
    assert (out / "ppo_formation.zip").is_file() and (out / "learning_curve.png").is_file()
    with open(out / "evaluation_curve.csv") as fh:
        rows = list(csv.DictReader(fh))
    # zero-initialised residual: the first evaluation is the zero action's, to the bit
    assert rows[0]["step"] == "0" and rows[0]["return"] == rows[0]["zero_action_return"]
    assert [int(r["step"]) for r in rows] == sorted(int(r["step"]) for r in rows)
    assert (out / "learning_curve.csv").read_text().startswith("episode,step,return")
    assert list(results) == ["x", "gusty"]
    for scenario, n in (("x", 1), ("gusty", 2)):
        _, rows = results[scenario]
        pairs = ex.pairs(rows)
        assert len(pairs) == n and all(p["seed"] == q["seed"] for p, q in pairs)
        assert all(p["control.law"] == "pdc" and q["control.law"] == "policy" for p, q in pairs)
        stats = ex.paired(rows)
        assert stats["seeds"] == n and stats["crashed"] == []
        q = stats["shape residual"]
        d = [b["shape_residual_rms_m"] - a["shape_residual_rms_m"] for a, b in pairs]
        assert q["difference"] == pytest.approx(np.mean(d))
        assert q["ci95"][0] <= q["difference"] <= q["ci95"][1]
    assert "paired, crashed: none" in printed and "| shape residual |" in printed


def test_the_zero_initialised_policy_flies_the_pdc_bit_for_bit(tmp_path):
    """Before training, the deterministic residual is exactly 0, so its sweep rows are the
    PDC's in every metric (the wall-clock fields aside)."""
    from stable_baselines3 import PPO

    from quadformation.envs.sb3 import FormationSB3VecEnv
    from quadformation.metrics import WALL_CLOCK

    ex = example()
    venv = FormationSB3VecEnv(1, scenario="gusty", overrides=ex._window(0.2), policy_rate=25)
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=8, device="cpu", seed=0)
    ex.zero_init(model)
    obs = venv.reset()
    assert np.array_equal(model.predict(obs, deterministic=True)[0], np.zeros((1, 3, 3)))
    results = ex.evaluate(ex.deterministic(model), tmp_path, scenarios=("gusty",), seeds=2,
                          duration=0.2, figures=False, policy_rate=25)
    for pdc, mine in ex.pairs(results["gusty"][1]):
        for key, value in pdc.items():
            if key.endswith("_m") or key.endswith("_deg") or key == "status":
                if key not in WALL_CLOCK:
                    assert value == mine[key] or (value != value and mine[key] != mine[key]), key
    venv.close()
