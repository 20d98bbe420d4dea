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


def test_every_example_is_tested():
    tested = {"host_law_vs_pdc.py", "plugin_law"}
    here = {p.name for p in (REPO / "examples").iterdir() if not p.name.startswith((".", "_"))}
    assert here <= tested | {"README.md"}, f"untested examples: {here - tested}"
