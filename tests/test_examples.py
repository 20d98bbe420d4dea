"""Every example in examples/ runs (examples/plugin_law is built, installed and flown by
tests/test_plugins.py, examples/plugin_formation registered and flown by
tests/test_formation_plugins.py); train_formation.py's evaluation through the sweep machinery is
checked without stable-baselines3, with fake policies."""

import dataclasses
import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent


def example(name: str):
    """An example script imported as a module (examples/ is not a package)."""
    path = REPO / "examples" / name
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def outcome_fields() -> list[str]:
    """What a sweep row says of its flight: status, message and every metric but the ones
    that time the machine."""
    from quadformation.metrics import Metrics
    from quadformation.sweeps import TIMING_COLUMNS

    return ["status", "message"] + [f.name for f in dataclasses.fields(Metrics)
                                    if f.name not in TIMING_COLUMNS and f.name != "status"]


def same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a)
                      and math.isnan(b))


@pytest.mark.slow
def test_host_law_vs_pdc_example_sweeps_both_laws(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    out = subprocess.run([sys.executable, str(REPO / "examples" / "host_law_vs_pdc.py"),
                          "--duration", "3", "--out", str(tmp_path / "sweep")],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("gusty, numpy_pd: completed")
    rows = [line for line in lines if line.startswith("| pdc") or line.startswith("| numpy_pd")]
    assert len(rows) == 4 and all("| completed |" in r for r in rows)
    assert (tmp_path / "sweep" / "results.parquet").is_file()
    assert (tmp_path / "sweep" / "summary.md").is_file()


@pytest.mark.slow
def test_train_formation_example_trains_saves_and_compares(tmp_path):
    pytest.importorskip("stable_baselines3")  # the optional rl extra
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    out = subprocess.run([sys.executable, str(REPO / "examples" / "train_formation.py"),
                          "--timesteps", "2048", "--duration", "0.4", "--seeds", "1",
                          "--envs", "2", "--out", str(tmp_path / "ppo")],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert out.returncode == 0, out.stderr
    rows = [line for line in out.stdout.splitlines() if line.startswith("| x") or
            line.startswith("| gusty")]
    assert len(rows) == 4 and all("| completed |" in r for r in rows)
    assert (tmp_path / "ppo" / "ppo_formation.zip").is_file()
    assert (tmp_path / "ppo" / "learning_curve.csv").read_text().startswith("episode,step")


SHORT = 0.4  # s per flight in the evaluation tests (100 control updates)


def test_policy_law_sees_the_envs_observations_and_flies_its_episode():
    """A policy flown as a host law (simulate) against the same policy stepped in the env,
    gusty (sensor noise, link delay and loss): the observations it is given are the env's,
    bit for bit, and so is the flight (every array of the result but ref, which the env
    records corrected)."""
    pytest.importorskip("gymnasium")
    from quadformation.envs.episode import PolicyLaw
    from quadformation.results import ARRAYS
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    ex = example("train_formation.py")
    a0 = np.array([[0.4, -0.2, 0.1], [0.0, 0.6, 0.0], [-0.4, 0.0, 0.2]])
    seen = []

    def policy(obs):  # a correction that changes at every update
        seen.append(obs.copy())
        return a0 * np.sin(len(seen) / 10.0)

    env = ex.make_env(SHORT, "gusty")
    sc = load_scenario("gusty", env.overrides + ["seed=5"])
    assert sc.links.active and sc.sensors.active
    res = simulate(sc, law=PolicyLaw(sc, policy), progress=False)
    obs, _ = env.reset(seed=5)
    stepped, k, done = [obs], 0, False
    while not done:
        k += 1
        obs, _, term, trunc, _ = env.step(a0 * np.sin(k / 10.0))
        stepped.append(obs)
        done = term or trunc
    assert res.status == env.result().status == "completed" and res.law == "policy"
    assert len(seen) == len(stepped) - 1 == 100  # the final observation comes with truncated
    assert all(np.array_equal(a, b) for a, b in zip(seen, stepped))
    for name in ARRAYS:
        mine, envs = getattr(res, name), getattr(env.result(), name)
        if name == "ref":  # the env's holds the corrected references, a host law's the layer's
            assert np.array_equal(mine[:, 0], envs[:, 0]) and not np.array_equal(mine, envs)
        elif mine is not None or envs is not None:
            assert np.array_equal(mine, envs), name


def test_train_formation_evaluates_a_policy_through_the_sweep_machinery(tmp_path):
    """train_formation.evaluate with fake policies (no stable-baselines3): the zero policy's
    rows are the PDC's, exactly; a constant correction's are not, and they are the metrics
    of the env's own episode flown with that action at the row's seed."""
    pytest.importorskip("gymnasium")
    from quadformation.laws import laws
    from quadformation.metrics import compute_metrics

    ex = example("train_formation.py")
    fields = outcome_fields()

    def pairs(rows):
        by_law = {law: {r["seed"]: r for r in rows if r["control.law"] == law}
                  for law in ("pdc", "policy")}
        assert len(by_law["pdc"]) == len(by_law["policy"]) == 3
        assert by_law["pdc"].keys() == by_law["policy"].keys()  # common random numbers
        return [(by_law["pdc"][s], by_law["policy"][s]) for s in by_law["pdc"]]

    zero = ex.evaluate(lambda obs: np.zeros((3, 3), np.float32), tmp_path / "zero",
                       duration=SHORT, figures=False)
    assert list(zero) == ["x", "gusty"] and "policy" not in laws()  # unregistered after
    for scenario, (outcome, rows) in zero.items():
        assert outcome.n_done == 6 and outcome.n_failed == 0
        for pdc, pol in pairs(rows):
            assert all(same(pdc[f], pol[f]) for f in fields), scenario
    gusty_seeds = {r["seed"] for r in zero["gusty"][1]}
    assert len(gusty_seeds) == 3

    nudge = np.full((3, 3), 0.1, np.float32)
    moved = ex.evaluate(lambda obs: nudge, tmp_path / "moved", duration=SHORT, figures=False)
    for scenario, (_, rows) in moved.items():
        for pdc, pol in pairs(rows):
            assert not all(same(pdc[f], pol[f]) for f in fields), scenario
        row = pairs(rows)[0][1]
        env = ex.make_env(SHORT, scenario)
        env.reset(seed=row["seed"])
        while not any(env.step(nudge)[2:4]):
            pass
        flown = compute_metrics(env.result()).as_dict()
        assert all(same(flown.get(f, None), row[f]) for f in fields if f != "message"), scenario

    table = ex.comparison_table(moved).splitlines()
    assert len(table) == 2 + 12 and table[2].startswith("| x | 0 |")
    assert sum("| policy | completed |" in line for line in table) == 6
    summary = Path(moved["gusty"][0].files["summary"]).read_text(encoding="utf-8")
    assert "## control.law = policy" in summary and "## control.law = pdc" in summary


def test_every_example_is_tested():
    tested = {"host_law_vs_pdc.py", "plugin_law", "plugin_formation", "train_formation.py"}
    here = {p.name for p in (REPO / "examples").iterdir() if not p.name.startswith((".", "_"))}
    assert here <= tested | {"README.md"}, f"untested examples: {here - tested}"
