"""The bundled formation-strategy study (sweeps/formations.toml): its design is what
docs/findings.md says it is, every cell of it loads, and a tiny slice of it flies (batched
worlds, as the sweep does) into a table and a summary that name the conditions."""

import tomllib
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from quadformation import sweeps as sweep
from quadformation.scenario import load_scenario
from quadformation.sweeps import generate_samples, in_process_executor, load_sweep, run_sweep

STRATEGIES = ["potential", "offsets", "consensus", "distance", "bearing", "flocking", "virtual"]


def test_the_study_crosses_every_strategy_graph_condition_and_size():
    spec = load_sweep("formations")
    assert spec.grid["formation.mode"] == STRATEGIES
    assert spec.grid["graph.topology"] == ["complete", "ring", "knn", "range"]
    assert spec.grid["formation.n_followers"] == [4, 10]
    assert spec.zip["description"] == ["clean", "gusty", "loss20"]
    assert spec.zip["links.neighbour_loss"] == [0.0, 0.05, 0.2]
    assert spec.fixed["graph.k"] == 2 and spec.batched
    samples = generate_samples(spec)
    assert len(samples) == spec.n_samples == 7 * 4 * 2 * 3 * spec.samples
    # common random numbers: every cell flies the same scenario seeds, draw by draw
    seeds = {}
    for s in samples:
        cell = tuple(o for o in s.overrides if not o.startswith("seed="))
        seeds.setdefault(cell, []).append(s.seed)
    assert len({tuple(v) for v in seeds.values()}) == 1
    assert len(set(next(iter(seeds.values())))) == spec.samples


def test_the_range_hears_the_polygons_neighbours_and_not_the_squares_diagonal():
    spec = load_sweep("formations")
    r, R = spec.fixed["graph.range"], 1.5
    for n in spec.grid["formation.n_followers"]:
        assert 2 * R * np.sin(np.pi / n) < r            # adjacent vertices
    assert r < 2 * R                                     # the square's diagonal (and N = 10's)
    assert R < r                                         # the leader


def test_every_cell_of_the_study_loads():
    spec = load_sweep("formations")
    for s in generate_samples(spec)[::spec.samples]:
        load_scenario(spec.base, list(s.overrides))


@pytest.mark.slow  # 6 one-second flights, but numba's cache and two strategies' kernels: ~25 s
def test_a_slice_of_the_study_flies_and_its_summary_names_the_conditions(tmp_path):
    raw = tomllib.loads((sweep.SWEEP_DIR / "formations.toml").read_text(encoding="utf-8"))
    raw["grid"] = {"formation.mode": ["potential", "consensus"], "graph.topology": ["ring"],
                   "formation.n_followers": [4]}
    raw["random"] = {"samples": 1}
    raw["set"].update({"sim.duration": 1.0, "sim.final_window": 0.5})
    raw["name"] = "slice"
    spec = sweep.sweep_from_dict(raw, source=str(sweep.SWEEP_DIR / "formations.toml"))
    out = run_sweep(spec, tmp_path / "slice", in_process_executor, progress=False, figures=False)
    rows = pq.read_table(tmp_path / "slice" / "results.parquet").to_pylist()
    assert len(rows) == 6 and out.n_failed == 0
    assert all(r["status"] == "completed" and r["min_connectivity"] > 0 for r in rows)
    assert {r["description"] for r in rows} == {"clean", "gusty", "loss20"}
    assert len({r["seed"] for r in rows}) == 1
    # the overrides fly the condition: gusty's turbulence and loss20's lossy links
    by = {(r["formation.mode"], r["description"]): r for r in rows}
    assert "wind.turbulence=" in by["consensus", "gusty"]["overrides"]
    assert "links.leader_loss=0.2" in by["consensus", "loss20"]["overrides"]
    summary = (out.out_dir / "summary.md").read_text()
    # the zip's list values (wind.mean, the gusts) are cells of the summary's tables
    assert any(line.startswith("| clean, false, [0.0, 0.0, 0.0], off") for line in
               summary.splitlines())
    assert "| gusty, true, [3.0, 0.0, 0.0], moderate" in summary
    # the analysis of docs/findings.md reads the table: one pair per condition, consensus
    # against the potential fields on the same draw
    import importlib.util

    path = Path(__file__).resolve().parent.parent / "scripts" / "formations_findings.py"
    mod_spec = importlib.util.spec_from_file_location("formations_findings", path)
    findings = importlib.util.module_from_spec(mod_spec)
    mod_spec.loader.exec_module(findings)
    table = findings.load(str(tmp_path / "slice" / "results.parquet"))
    for cond in findings.CONDITIONS:
        n, only_a, only_b, (m, lo, hi) = findings.paired(table, "potential", "consensus", cond)
        d = by["consensus", cond]["shape_residual_max_m"] - by["potential", cond][
            "shape_residual_max_m"]
        assert (n, only_a, only_b) == (1, 0, 0) and m == lo == hi == pytest.approx(d)
    assert "| gusty | consensus | 1/1 |" in findings.summary_table(table)
