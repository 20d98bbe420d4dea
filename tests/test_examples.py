"""Every example in examples/ runs (examples/plugin_law is built, installed and flown by
tests/test_plugins.py)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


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


def test_every_example_is_tested():
    tested = {"host_law_vs_pdc.py", "plugin_law", "train_formation.py"}
    here = {p.name for p in (REPO / "examples").iterdir() if not p.name.startswith((".", "_"))}
    assert here <= tested | {"README.md"}, f"untested examples: {here - tested}"
