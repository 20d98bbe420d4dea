"""Sweeps: sample generation against closed forms, the sweep file's errors, and tiny sweeps
that must give the same table on a local pool, on Dask, resumed after a kill, and rerun alone."""

import concurrent.futures as cf
import json
import math
import os
import shlex
import signal
import subprocess
import sys
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.stats import truncnorm

from quadformation import cli
from quadformation.errors import QuadformationError
from quadformation import sweeps as sweep
from quadformation.sweeps import (Distribution, ExecutorHandle, SweepError, generate_samples,
                                 load_sweep, run_sweep, toml_value)

REPO = Path(__file__).resolve().parent.parent

# Four 1 s samples of the x case: one completes, one diverges (k_att far beyond the stable
# range of docs/formation.md: a follower tips over at 0.17 s), two are rejected by the
# scenario's validation (a negative radius).
TINY = """
base = "x"
seed = 11
[set]
"sim.duration" = 1.0
"sim.final_window" = 0.5
[grid]
"formation.k_att" = [1.0, 40.0]
"formation.radius" = [2.0, -1.0]
[random]
samples = 1
"quadrotor.mass" = {dist = "normal", mean = 0.486, std = 0.02, low = 0.45, high = 0.52}
"""
TIMING = list(sweep.TIMING_COLUMNS)


def spec_of(text: str, tmp_path: Path, name: str = "tiny"):
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return load_sweep(path)


def thread_handle(workers: int = 1, counter: list | None = None):
    """An in-process executor (the seam takes any Executor); counts submitted samples."""
    class Counting(cf.ThreadPoolExecutor):
        def submit(self, fn, tasks, *a, **kw):
            if counter is not None:
                counter.extend(t.sample.sample_id for t in tasks)
            return super().submit(fn, tasks, *a, **kw)

    ex = Counting(max_workers=workers)
    return lambda: ExecutorHandle(ex, "threads", workers, ex.shutdown)


def without_timing(table):
    return table.drop_columns(TIMING)


# --- sample generation ---------------------------------------------------------------

def test_grid_zip_random_counts_are_products(tmp_path):
    spec = spec_of("""
        base = "x"
        [grid]
        "formation.k_att" = [0.5, 1.0, 1.5]
        "formation.k_rep" = [1.0, 2.0]
        "formation.radius" = [1.5, 1.6, 1.7, 1.8]
        [zip]
        "leader.move_time" = [2.5, 2.0, 1.5]
        "leader.dwell" = [1.5, 1.0, 0.5]
        [random]
        samples = 5
        "quadrotor.mass" = {dist = "uniform", low = 0.45, high = 0.52}
        """, tmp_path)
    samples = generate_samples(spec)
    assert spec.n_samples == len(samples) == 3 * 2 * 4 * 3 * 5
    assert [s.sample_id for s in samples] == list(range(len(samples)))
    cells = {(s.values["formation.k_att"], s.values["formation.k_rep"],
              s.values["formation.radius"], s.values["leader.move_time"]) for s in samples}
    assert len(cells) == 3 * 2 * 4 * 3  # every grid x zip cell, each with 5 draws
    for s in samples:  # zip lists advance together
        assert (s.values["leader.move_time"], s.values["leader.dwell"]) in \
            {(2.5, 1.5), (2.0, 1.0), (1.5, 0.5)}
    # common random numbers: draw j is the same in every cell, with the same scenario seed
    by_draw = {}
    for s in samples:
        by_draw.setdefault(s.sample_id % 5, set()).add((s.seed, s.values["quadrotor.mass"]))
    assert all(len(v) == 1 for v in by_draw.values())
    assert len({next(iter(v)) for v in by_draw.values()}) == 5


def test_seeds_are_the_seed_sequence_spawn(tmp_path):
    spec = spec_of('base = "x"\nseed = 1234\n[random]\nsamples = 6\n'
                   '"formation.k_att" = {dist = "uniform", low = 0.5, high = 2.0}\n', tmp_path)
    samples = generate_samples(spec)
    children = np.random.SeedSequence(1234).spawn(6)
    for s, child in zip(samples, children):
        values_ss, seed_ss = child.spawn(2)
        assert s.seed == int(seed_ss.generate_state(1, np.uint32)[0])
        expect = 0.5 + 1.5 * np.random.default_rng(values_ss).random()
        assert s.values["formation.k_att"] == expect
        assert s.overrides[-1] == f"seed={s.seed}"
    # stable for a given index: a longer sweep starts with the same samples
    longer = generate_samples(spec_of(spec_text(1234, 10), tmp_path, "longer"))
    assert [(s.seed, s.values) for s in longer[:6]] == [(s.seed, s.values) for s in samples]
    other = generate_samples(spec_of(spec_text(1235, 6), tmp_path, "other"))
    assert all(a.seed != b.seed for a, b in zip(other, samples))


def spec_text(seed: int, n: int) -> str:
    return (f'base = "x"\nseed = {seed}\n[random]\nsamples = {n}\n'
            '"formation.k_att" = {dist = "uniform", low = 0.5, high = 2.0}\n')


def test_truncated_normal_within_bounds_with_the_closed_form_mean():
    mean, std, lo, hi = 0.486, 0.03, 0.46, 0.6
    n = 40000
    d = Distribution("normal", {"mean": [mean] * n, "std": std, "low": lo, "high": hi})
    x = np.array(d.draw(np.random.default_rng(3)))
    assert x.min() >= lo and x.max() <= hi
    a, b = (lo - mean) / std, (hi - mean) / std
    ref = truncnorm(a, b, loc=mean, scale=std)  # an independent implementation
    assert abs(x.mean() - ref.mean()) < 4 * ref.std() / math.sqrt(n)
    assert abs(x.std() - ref.std()) < 0.02 * ref.std()
    # untruncated: mean and std of the normal itself
    y = np.array(Distribution("normal", {"mean": [0.0] * n, "std": 2.0})
                 .draw(np.random.default_rng(4)))
    assert abs(y.mean()) < 4 * 2.0 / math.sqrt(n) and abs(y.std() - 2.0) < 0.03


@pytest.mark.parametrize("lo, hi", [(1.9, 2.0), (1.3, 1.35), (0.0, 0.1), (5.0, 6.0)])
def test_truncated_normal_far_in_a_tail_keeps_its_distribution(lo, hi):
    """Windows wholly in a tail, 3 to 50 std from the mean: still the truncated normal
    (scipy's truncnorm, an independent implementation). Phi rounds to 1 beyond about 8 std
    above the mean, where every draw had come out at the window's upper end; a window above
    the mean is now drawn as the mirror of one below it. (5, 6) is 40-50 std out: its
    distribution there is an exponential of scale std^2 / (lo - mean) = 0.25 mm."""
    mean, std, n = 1.0, 0.1, 20000
    d = Distribution("normal", {"mean": [mean] * n, "std": std, "low": lo, "high": hi})
    x = np.array(d.draw(np.random.default_rng(5)))
    assert x.min() >= lo and x.max() <= hi
    ref = truncnorm((lo - mean) / std, (hi - mean) / std, loc=mean, scale=std)
    assert abs(x.mean() - ref.mean()) < 4 * ref.std() / math.sqrt(n) + 1e-12
    assert abs(x.std() - ref.std()) < 0.03 * ref.std()
    assert (x < hi).mean() > 0.99  # not piled at the upper bound


def test_a_window_around_the_mean_draws_the_bits_it_always_did():
    """The mirrored form is for windows above the mean only: the bundled sweeps' windows
    (around the mean) give the values of the one formula they were recorded with."""
    from scipy.special import ndtr, ndtri

    mean, std, lo, hi, n = 1.0, 0.1, 0.7, 1.3, 1000
    x = np.array(Distribution("normal", {"mean": [mean] * n, "std": std, "low": lo,
                                         "high": hi}).draw(np.random.default_rng(9)))
    u = np.random.default_rng(9).random(n)
    a, b = ndtr((lo - mean) / std), ndtr((hi - mean) / std)
    assert np.array_equal(x, np.clip(mean + std * ndtri(a + (b - a) * u), lo, hi))


def test_uniform_and_choice_frequencies(tmp_path):
    n = 3000
    spec = spec_of(f"""
        base = "x"
        [random]
        samples = {n}
        "formation.k_att" = {{dist = "uniform", low = 0.5, high = 1.5}}
        "control.law" = {{dist = "choice", values = ["pdc", "lqr", "pid"], weights = [2, 1, 1]}}
        "formation.followers" = {{dist = "uniform", low = [[0, -2, 1.5]], high = [[1, -1, 2.5]]}}
        """, tmp_path)
    samples = generate_samples(spec)
    k = np.array([s.values["formation.k_att"] for s in samples])
    assert 0.5 <= k.min() and k.max() < 1.5
    assert abs(k.mean() - 1.0) < 4 * math.sqrt(1 / 12 / n)
    laws = [s.values["control.law"] for s in samples]
    for law, p in (("pdc", 0.5), ("lqr", 0.25), ("pid", 0.25)):
        assert abs(laws.count(law) / n - p) < 4 * math.sqrt(p * (1 - p) / n)
    f = np.array([s.values["formation.followers"] for s in samples])
    assert f.shape == (n, 1, 3)
    assert (f >= [[0, -2, 1.5]]).all() and (f < [[1, -1, 2.5]]).all()
    assert f"formation.followers=[[{', '.join(repr(float(v)) for v in f[0, 0])}]]" in \
        samples[0].overrides


@pytest.mark.parametrize("value", [0.1, 1 / 3, 1e-17, 2, True, "pdc", [1.0, -2.5, 1 / 7],
                                   [[0.5, -1.4, 2.0], [0.1, 1.2, 2.0]],
                                   {"law": "lqr", "a key": [1.0, {"b": 1 / 3}]}])
def test_override_values_read_back_exactly(value):
    import tomllib

    assert tomllib.loads(f"v = {toml_value(value)}")["v"] == value


@pytest.mark.parametrize("text, words", [
    ('base = "x"\n[grid]\n"formation.k_att" = 1.0\n', ["[grid]", "formation.k_att",
                                                      "non-empty list"]),
    ('base = "x"\n[zip]\n"a.b" = [1, 2]\n"c.d" = [1]\n', ["[zip]", "one length"]),
    ('base = "x"\n[random]\n"a.b" = {dist = "gamma"}\n', ["[random]", "'a.b'", "uniform",
                                                          "normal", "choice"]),
    ('base = "x"\n[random]\n"a.b" = {dist = "normal", mean = 1}\n', ["missing std"]),
    ('base = "x"\n[random]\n"a.b" = {dist = "uniform", low = 2, high = 1}\n', ["low < high"]),
    # a number written as text, or true for 1, is refused as everywhere else in the file
    ('base = "x"\n[random]\n"a.b" = {dist = "uniform", low = 0.4, high = "0.6"}\n',
     ["high = '0.6'", "expected a finite number"]),
    ('base = "x"\n[random]\n"a.b" = {dist = "uniform", low = true, high = 2}\n',
     ["low = True", "expected a finite number"]),
    ('base = "x"\n[random]\n"a.b" = {dist = "normal", mean = [0.5, "1"], std = 0.1}\n',
     ["mean = [0.5, '1']"]),
    ('base = "x"\n[random]\nsamples = 0\n"a.b" = {dist = "uniform", low = 0, high = 1}\n',
     ["samples", ">= 1"]),
    ('base = "x"\n[set]\n"a.b" = 1\n[grid]\n"a.b" = [1, 2]\n', ["'a.b'", "[set]", "[grid]"]),
    ('base = "x"\n[grid]\nseed = [1, 2]\n', ["seed", "derived"]),
    ('base = "nowhere.toml"\n', ["base", "nowhere.toml", "no such scenario file"]),
    ('base = "gusti"\n', ["no such scenario file", "bundled: forest, gusty,",
                           "(did you mean 'gusty'?)"]),
    ('base = "x"\n[success]\nradius_error = 0.05\n', ["[success]", "radius_error",
                                                      "formation_radius_error_m"]),
    ('base = "x"\ngrids = 1\n', ["unknown", "grids", "accepted"]),
    ('base = "x"\n[success]\nwall_time_s = 1.0\n', ["[success] wall_time_s", "machine"]),
    # "did you mean": difflib over the accepted names
    ('base = "x"\nsed = 3\n', ["'sed' (did you mean 'seed' or 'set'?)", "accepted"]),
    ('base = "x"\n[random]\nsamples = 2\n"quadrotor.mass" = {dist = "unifrom", low = 0.4, '
     'high = 0.5}\n', ["'unifrom' (did you mean 'uniform'?)"]),
    ('base = "x"\n[random]\nsamples = 2\n"quadrotor.mass" = {dist = "uniform", low = 0.4, '
     'hihg = 0.5}\n', ["unknown hihg", "(did you mean 'high'?)"]),
    ('base = "x"\n[success]\nformation_radius_error = 0.05\n',
     ["(did you mean 'formation_radius_error_m' or"]),
])
def test_bad_sweep_files_name_the_file_and_key(tmp_path, text, words):
    with pytest.raises(SweepError) as exc:
        spec_of(text, tmp_path, "bad")
    msg = str(exc.value)
    assert "bad.toml" in msg
    for w in words:
        assert w in msg, (w, msg)


def test_the_documented_example_is_a_valid_sweep(tmp_path):
    import tomllib

    from quadformation.scenario import load_scenario

    text = (REPO / "docs" / "sweeps.md").read_text()
    example = text.split("```toml\n", 1)[1].split("```", 1)[0]
    spec = sweep.sweep_from_dict(tomllib.loads(example), source="docs/sweeps.md")
    assert spec.n_samples == 3 * 2 * 2 * 100
    s = generate_samples(spec)[0]
    # every key but control.law (the controller seam's) is a scenario key today
    load_scenario(spec.base, [o for o in s.overrides if not o.startswith("control.law=")])


def test_a_vehicle_file_of_a_sweep_is_taken_from_the_sweep_files_folder(tmp_path,
                                                                      monkeypatch):
    from quadformation.scenario import load_scenario

    study = tmp_path / "study"
    study.mkdir()
    (study / "heavy.toml").write_text('name = "heavy"\nmass = 0.55\n', encoding="utf-8")
    grid = spec_of('base = "x"\n[grid]\nvehicle = ["heavy.toml", "crazyflie2"]\n', study, "g")
    fixed = spec_of('base = "x"\n[set]\nvehicle = "heavy.toml"\n', study, "f")
    monkeypatch.chdir(tmp_path)      # a worker's folder is not the sweep file's
    heavy, named = generate_samples(grid)
    absolute = f"vehicle={toml_value(str(study / 'heavy.toml'))}"
    assert absolute in heavy.overrides and absolute in generate_samples(fixed)[0].overrides
    assert f"vehicle={toml_value('crazyflie2')}" in named.overrides      # a bundled name stays
    assert heavy.values == {"vehicle": "heavy.toml"}      # the row keeps what the file says
    assert load_scenario(grid.base, list(heavy.overrides)).quadrotor.mass == 0.55


def test_bundled_studies_are_valid():
    names = sorted(p.stem for p in sweep.SWEEP_DIR.glob("*.toml"))
    assert {"aggressiveness", "gains", "scatter", "robustness"} <= set(names)
    for name in names:
        spec = load_sweep(name)
        assert spec.n_samples == len(generate_samples(spec)) > 1
        text = (sweep.SWEEP_DIR / f"{name}.toml").read_text()
        assert "Expected" in text.split("\nbase")[0], f"{name}: header states no expected result"


# --- flights ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The tiny sweep on an in-process executor (reused by several tests)."""
    tmp = tmp_path_factory.mktemp("tiny")
    spec = spec_of(TINY, tmp)
    out = run_sweep(spec, tmp / "threads", thread_handle(), progress=False, figures=False)
    return spec, out, pq.read_table(tmp / "threads" / "results.parquet")


def test_failing_samples_are_rows_and_the_sweep_goes_on(tiny_run):
    spec, out, table = tiny_run
    rows = table.to_pylist()
    assert [r["sample_id"] for r in rows] == [0, 1, 2, 3]
    status = {(r["formation.k_att"], r["formation.radius"]): r for r in rows}
    assert status[1.0, 2.0]["status"] == "completed" and status[1.0, 2.0]["success"]
    assert status[40.0, 2.0]["status"] == "diverged"
    assert "tilted" in status[40.0, 2.0]["message"]
    assert status[40.0, 2.0]["max_tilt_deg"] > 60  # the partial flight's metrics are kept
    for r in (status[1.0, -1.0], status[40.0, -1.0]):
        assert r["status"] == "error" and "radius" in r["message"]
        assert r["formation_radius_error_m"] is None and not r["success"]
    assert out.n_failed == 3 and out.n_done == 4 and not out.interrupted
    # one column per axis, the overrides, every metric of metrics.json
    from quadformation.metrics import Metrics

    for name in ["sample_id", "seed", *spec.axes, "overrides", "status", "message",
                 "sample_wall_time_s"] + [f for f in Metrics.__dataclass_fields__ if
                                          f != "status"]:
        assert name in table.column_names, name
    summary = (out.out_dir / "summary.md").read_text()
    assert "1 of 4 (25.0 %)" in summary and "1 completed, 1 diverged, 2 error" in summary
    # a metric no completed sample has (no pre-flight check here) is said, not an empty row
    assert "| preflight_max_eig |" not in summary
    assert "No completed sample has a value of preflight_max_eig" in summary
    csv = (out.out_dir / "results.csv").read_text().splitlines()
    assert len(csv) == 5 and "formation.k_att" in csv[0]


def test_the_summary_has_a_section_per_categorical_value_and_zipped_variant(tmp_path):
    from quadformation.sweeps.report import summary_groups

    spec = spec_of("""
base = "x"
[grid]
"control.integral" = [false, true]
"formation.k_att" = [1.0, 2.0]
[zip]
"control.law" = ["pdc", "lqr", "lqr"]
"control.frame" = ["world", "world", "heading"]
[random]
samples = 2
"wind.turbulence" = {dist = "choice", values = ["light", "severe"]}
"quadrotor.mass" = {dist = "uniform", low = 0.48, high = 0.49}
""", tmp_path)
    rows = [dict(s.values) for s in generate_samples(spec)]
    groups = {title: len(g) for title, g in summary_groups(spec, rows)}
    turbulence = [r["wind.turbulence"] for r in rows]
    assert groups == {
        "control.law = pdc, control.frame = world": 8,
        "control.law = lqr, control.frame = world": 8,
        "control.law = lqr, control.frame = heading": 8,
        "control.integral = false": 12, "control.integral = true": 12,
        "wind.turbulence = light": turbulence.count("light"),
        "wind.turbulence = severe": turbulence.count("severe")}      # numeric axes: none


def test_a_choice_never_drawn_is_said_not_counted_as_failing(tmp_path):
    import pyarrow as pa

    from quadformation.sweeps.report import summary_markdown
    from quadformation.sweeps.store import row_schema

    spec = spec_of('base = "x"\n[random]\nsamples = 2\n"control.law" = {dist = "choice", '
                   'values = ["pdc", "lqr"], weights = [0, 1]}\n', tmp_path)
    samples = generate_samples(spec)
    rows = [{"sample_id": s.sample_id, "seed": s.seed, **s.values, "overrides": "",
             "status": "completed", "success": True} for s in samples]
    summary = summary_markdown(spec, pa.Table.from_pylist(rows, schema=row_schema(spec, samples)))
    assert "## control.law = lqr: 2 of 2 succeed (100.0 %)" in summary
    assert "## control.law = pdc: no sample of it was drawn" in summary
    assert "0 of 0" not in summary


def test_a_sweep_and_a_run_do_not_share_a_folder(tmp_path):
    from quadformation.errors import OutputError
    from quadformation.outputs import check_overwrite
    from quadformation.scenario import load_scenario
    from quadformation.sweeps.store import prepare_out_dir, start_out_dir

    spec = spec_of('base = "x"\n[grid]\n"formation.radius" = [1.5, 2.0]\n', tmp_path)
    samples = generate_samples(spec)
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.json").write_text("{}")
    with pytest.raises(SweepError, match=r"holds a run \(metrics.json\); a sweep's table"):
        prepare_out_dir(spec, samples, run, resume=False)
    swept = tmp_path / "swept"
    start_out_dir(spec, samples, prepare_out_dir(spec, samples, swept, resume=False))
    with pytest.raises(OutputError, match=r"holds a sweep \(samples.jsonl\); a run's files"):
        check_overwrite(swept, load_scenario("x"))


def test_resume_refuses_a_changed_base_or_vehicle_file_or_batch_setting(tmp_path):
    import dataclasses

    from quadformation.sweeps.store import prepare_out_dir, start_out_dir

    (tmp_path / "mine.toml").write_text('[formation]\nradius = 1.5\n')
    (tmp_path / "heavy.toml").write_text('mass = 0.55\n')
    spec = spec_of('base = "mine.toml"\n[grid]\nvehicle = ["heavy.toml", "table1"]\n',
                   tmp_path, "s")
    samples, out = generate_samples(spec), tmp_path / "out"
    start_out_dir(spec, samples, prepare_out_dir(spec, samples, out, resume=False))

    def resume(spec=spec):
        return prepare_out_dir(spec, generate_samples(spec), out, resume=True)

    resume()      # nothing changed: resumes
    (tmp_path / "mine.toml").write_text('# a comment changes no value\n[formation]\n'
                                        'radius = 1.5\n')
    resume()
    (tmp_path / "mine.toml").write_text('[formation]\nradius = 1.8\n')
    with pytest.raises(SweepError, match=r"the base scenario .*mine.toml is not the one this "
                                         r"folder was started with"):
        resume()
    (tmp_path / "mine.toml").write_text('[formation]\nradius = 1.5\n')
    (tmp_path / "heavy.toml").write_text('mass = 0.6\n')
    with pytest.raises(SweepError, match=r"the vehicle file .*heavy.toml is not the one"):
        resume()
    (tmp_path / "heavy.toml").write_text('mass = 0.55\n')
    with pytest.raises(SweepError, match=r"flew batched .*; resume them the same way "
                                         r"\(without --batch 1\)"):
        resume(dataclasses.replace(spec, batch=1))
    resume()


def test_one_sample_rerun_alone_reproduces_its_row(tiny_run, tmp_path, capsys):
    spec, out, table = tiny_run
    row = next(r for r in table.to_pylist() if r["status"] == "completed")
    # the row's overrides verbatim; csv and figures off only to save time (no effect on
    # the flight)
    code = cli.main(["run", spec.base, "--no-video", "--no-progress", "--out",
                     str(tmp_path / "rerun"), *shlex.split(row["overrides"]),
                     "--set", "output.csv=false", "--set", "output.figures=false"])
    assert code == 0, capsys.readouterr().err
    metrics = json.loads((tmp_path / "rerun" / "metrics.json").read_text())
    compared = 0
    for key, value in metrics.items():
        if key in row and key not in TIMING and key != "message":
            assert value == row[key], key
            compared += 1
    assert compared >= 12


def test_a_resumed_sweep_removes_the_figures_its_earlier_rows_made(tiny_run, tmp_path):
    spec, _, _ = tiny_run
    out = tmp_path / "figs"
    run_sweep(spec, out, thread_handle(), progress=False, figures=True)
    made = {p.name for p in out.glob("*.png")}
    assert "heatmap_formation_radius_formation_k_att.png" in made, made
    # as an interrupted sweep leaves it: its first rows varied other axes than all of them
    (out / "heatmap_quadrotor_mass_formation_k_att.png").write_bytes(b"stale")
    (out / "vs_quadrotor_mass.png").write_bytes(b"stale")
    run_sweep(spec, out, thread_handle(), resume=True, progress=False, figures=True)
    assert {p.name for p in out.glob("*.png")} == made  # the stale two were kept before
    # docs/sweeps.md: `sweep --replot --out DIR` re-plots a folder without its sweep file
    (out / "summary.md").unlink()
    assert cli.main(["sweep", "--replot", "--out", str(out)]) == 0  # "the sweep is missing"
    assert (out / "summary.md").is_file()


def test_a_sweep_whose_executor_cannot_start_leaves_no_folder(tiny_run, tmp_path):
    spec = tiny_run[0]

    def unreachable():
        raise QuadformationError("cannot reach the Dask scheduler 'tcp://127.0.0.1:1'")

    with pytest.raises(QuadformationError, match="cannot reach"):
        run_sweep(spec, tmp_path / "new" / "out", unreachable, progress=False, figures=False,
                  keep_logs={0})
    assert not (tmp_path / "new").exists()  # not even the empty rows/ and logs/ it made
    (tmp_path / "kept").mkdir()  # a folder that was there stays, and so does what is in it
    (tmp_path / "kept" / "notes.txt").write_text("mine")
    with pytest.raises(QuadformationError):
        run_sweep(spec, tmp_path / "kept", unreachable, progress=False, figures=False)
    assert (tmp_path / "kept" / "notes.txt").read_text() == "mine"


def test_resume_flies_only_the_missing_samples(tiny_run, tmp_path):
    spec, _, full = tiny_run
    out = tmp_path / "resumed"
    run_sweep(spec, out, thread_handle(), progress=False, figures=False, flush_s=0.0)
    chunks = sorted((out / "rows").glob("*.arrow"))
    assert len(chunks) >= 2  # flush_s = 0: a chunk as each row finishes
    gone = set(sweep.ResultsDir(out, sweep.row_schema(spec, generate_samples(spec)))
               .read_rows().column("sample_id").to_pylist())
    # as if killed while the last chunk was written: its temporary is left, not renamed
    chunks[-1].rename(chunks[-1].with_name(f".{chunks[-1].stem}.tmp-0bad.arrow"))
    (out / "rows" / ".000999.tmp-dead.arrow").write_bytes(b"half a chunk")
    kept = set(sweep.ResultsDir(out, sweep.row_schema(spec, generate_samples(spec)))
               .read_rows().column("sample_id").to_pylist())
    with pytest.raises(SweepError, match="--resume"):
        run_sweep(spec, out, thread_handle(), progress=False, figures=False)
    flown: list[int] = []
    res = run_sweep(spec, out, thread_handle(counter=flown), resume=True, progress=False,
                    figures=False)
    assert sorted(flown) == sorted(gone - kept) and flown
    assert res.n_skipped == len(kept)
    again = pq.read_table(out / "results.parquet")
    assert without_timing(again).equals(without_timing(full))
    # a changed sweep file cannot resume this folder
    changed = spec_of(TINY.replace("seed = 11", "seed = 12"), tmp_path, "changed")
    with pytest.raises(SweepError, match="differ"):
        run_sweep(changed, out, thread_handle(), resume=True, progress=False, figures=False)
    # ... nor one that judges success by other bounds (the success column and the
    # summary's counts would mix the two); the same samples, so only [success] tells
    looser = spec_of(TINY + "[success]\nformation_radius_error_m = 0.5\n", tmp_path, "looser")
    assert generate_samples(looser) == generate_samples(spec)
    with pytest.raises(SweepError, match=r"\[success\] \(formation_radius_error_m <= 0.5\) "
                                         r"differs from the one this folder was started with "
                                         r"\(none, sweep.toml\)"):
        run_sweep(looser, out, thread_handle(), resume=True, progress=False, figures=False)


def test_a_lost_worker_leaves_its_sample_for_resume(tiny_run, tmp_path):
    spec, _, full = tiny_run

    class Dying(cf.ThreadPoolExecutor):
        def submit(self, fn, tasks, *a, **kw):
            if tasks[0].sample.sample_id == 2:
                fut = cf.Future()
                fut.set_exception(BrokenProcessPool("worker died"))
                return fut
            return super().submit(fn, tasks, *a, **kw)

    ex = Dying(max_workers=1)
    out = run_sweep(spec, tmp_path / "lost", lambda: ExecutorHandle(ex, "dying", 1, ex.shutdown),
                    progress=False, figures=False)
    assert [sid for sid, _ in out.lost] == [2] and "worker died" in out.lost[0][1]
    assert out.n_done == 3
    flown: list[int] = []
    run_sweep(spec, tmp_path / "lost", thread_handle(counter=flown), resume=True,
              progress=False, figures=False)
    assert flown == [2]
    again = pq.read_table(tmp_path / "lost" / "results.parquet")
    assert without_timing(again).equals(without_timing(full))


@pytest.mark.slow
def test_local_pool_and_dask_give_the_same_table(tiny_run, tmp_path):
    spec, _, threads = tiny_run
    run_sweep(spec, tmp_path / "pool", lambda: sweep.local_executor(1, base=spec.base,
                                                                     overrides=[]),
              progress=False, figures=False)
    run_sweep(spec, tmp_path / "dask",
              lambda: sweep.dask_executor(local_workers=2, processes=False, base=spec.base,
                                          overrides=[]),
              progress=False, figures=False)
    pool = pq.read_table(tmp_path / "pool" / "results.parquet")
    dask = pq.read_table(tmp_path / "dask" / "results.parquet")
    assert without_timing(pool).equals(without_timing(dask))
    assert without_timing(pool).equals(without_timing(threads))


def test_replot_rewrites_figures_from_the_table(tiny_run, tmp_path, capsys):
    spec, out, _ = tiny_run
    assert cli.main(["sweep-plot", str(out.out_dir)]) == 0
    for name in ("distributions", "vs_formation_k_att", "vs_formation_radius",
                 "heatmap_formation_radius_formation_k_att"):
        assert (out.out_dir / f"{name}.png").stat().st_size > 10_000, name
    assert "re-plotted" in capsys.readouterr().out


def test_tables_without_figures_leave_matplotlib_unimported(tiny_run):
    """A --no-figures sweep's parent writes its tables and summary without importing
    matplotlib (0.36 s at the end of every such sweep)."""
    spec, out, _ = tiny_run
    code = ("import sys, tomllib; from pathlib import Path\n"
            "from quadformation.sweeps import report, spec as s, store\n"
            f"d = Path({str(out.out_dir)!r})\n"
            "sp = s.sweep_from_dict(tomllib.loads((d / 'sweep.toml').read_text()))\n"
            "rd = store.ResultsDir(d, store.row_schema(sp, s.generate_samples(sp)))\n"
            "files = report.write_results(sp, rd, rd.read_rows(), figures=False, tables=False)\n"
            "print(sorted(files), 'matplotlib' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["['summary']", "False"]


def test_keep_logs_writes_the_chosen_samples(tmp_path):
    spec = spec_of(TINY, tmp_path)
    run_sweep(spec, tmp_path / "logs", thread_handle(), keep_logs={0, 2}, progress=False,
              figures=False)
    files = sorted(p.name for p in (tmp_path / "logs" / "logs").iterdir())
    assert files == ["sample-000000.npz", "sample-000002.npz"]
    with np.load(tmp_path / "logs" / "logs" / "sample-000000.npz") as z:
        assert str(z["status"]) == "completed" and z["state"].shape[1] == 4
    assert sweep.keep_log_ids("all", 3) == {0, 1, 2}
    with pytest.raises(SweepError, match="outside"):
        sweep.keep_log_ids("1,7", 4)


@pytest.mark.parametrize("args, words", [
    (["sweep", "no-such-sweep.toml"], ["no-such-sweep.toml", "no such sweep file", "gains"]),
    (["sweep", "gain"], ["no such sweep file (did you mean 'gains'?)", "bundled: "]),
    (["sweep", "gains", "--workers", "2", "--dask-local", "2"], ["--workers", "Dask"]),
    (["sweep-plot", "."], ["not a sweep folder"]),
    # `--keep-logs FILE`: the flag's optional IDS would take the file; it is the sweep
    (["sweep", "--keep-logs", "no-such-sweep.toml"], ["no-such-sweep.toml: no such sweep file"]),
    (["sweep"], ["the sweep is missing", "gains"]),
    (["sweep", "--keep-logs", "1,2"], ["the sweep is missing"]),
])
def test_cli_input_errors_exit_2_without_traceback(args, words, capsys):
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)


def test_a_misspelt_axis_is_refused_before_anything_flies(tmp_path, capsys):
    """A key the scenarios do not have makes every sample an error row: the sweep is
    refused before it flies or writes anything (exit 2), naming the file, the sample, the
    key and the accepted ones. A value refused in some cells only still flies the others,
    as test_failing_samples_are_rows_and_the_sweep_goes_on has it."""
    for table, line in (("grid", '"formation.k_atr" = [1.0, 2.0]'),
                        ("random", 'samples = 2\n"quadrotor.mas" = {dist = "uniform", '
                                   'low = 0.45, high = 0.5}')):
        f = tmp_path / f"{table}.toml"
        f.write_text(f'base = "x"\n[set]\n"sim.duration" = 1.0\n"sim.final_window" = 0.5\n'
                     f"[{table}]\n{line}\n")
        out = tmp_path / f"out_{table}"
        assert cli.main(["sweep", str(f), "--no-progress", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        (only,) = err.strip().splitlines()
        assert only.startswith(f"error: {f}: no sample of the design can be set up")
        assert "nothing was flown; sample 0 (" in only and "did you mean" in only
        assert ("'k_atr'" if table == "grid" else "'mas'") in only
        assert not out.exists()
    # a bad [set] value: named as the file has it (was "--set sim.duration"), and a design
    # with no swept values has no "()" after the sample
    f = tmp_path / "set.toml"
    f.write_text('base = "x"\n[set]\n"sim.duration" = -1.0\n')
    assert cli.main(["sweep", str(f), "--no-progress", "--out", str(tmp_path / "o")]) == 2
    (only,) = capsys.readouterr().err.strip().splitlines()
    assert "nothing was flown; sample 0: [set] sim.duration: [sim] duration = -1.0" in only


def test_sample_errors_name_the_sweep_files_tables():
    from quadformation.sweeps.spec import in_file_terms

    spec = sweep.sweep_from_dict({
        "base": "x", "set": {"sim.duration": 1.0, "vehicle": "table1"},
        "grid": {"formation.k_att": [1.0]}, "zip": {"wind.mean": [[1.0, 0.0, 0.0]]},
        "random": {"samples": 1, "quadrotor.mass": {"dist": "uniform", "low": 0.4,
                                                    "high": 0.5}}}, source="s.toml")
    assert in_file_terms(spec, "--set sim.duration: bad; --set formation.k_att: bad; "
                               "--set wind.mean: bad; --set quadrotor.mass: bad; "
                               "--set vehicle: bad; --set sim.timestep: bad") == (
        "[set] sim.duration: bad; [grid] formation.k_att: bad; [zip] wind.mean: bad; "
        "[random] quadrotor.mass: bad; [set] vehicle: bad; --set sim.timestep: bad")
    # a key that merely starts like one of the file's is left alone, a key inside one of
    # its tables and a table holding one of its keys are the file's
    assert in_file_terms(spec, "--set sim.duration_x: bad") == "--set sim.duration_x: bad"
    assert in_file_terms(spec, "--set wind.mean.x: a; --set sim: b; --set formation: c") == (
        "[zip] wind.mean.x: a; [set] sim: b; [grid] formation: c")
    from quadformation.config.loader import renamed_overrides

    # a given key wins over a table that merely holds another given key, at one length
    assert renamed_overrides("--set control: x", {"control.law": "[grid] ",
                                                  "control": "[set] "}) == "[set] control: x"
    backslash = sweep.sweep_from_dict({"base": "x", "grid": {"formation.k\\q": [1.0]}},
                                      source="s.toml")  # a quoted TOML key: no regex escape
    assert in_file_terms(backslash, "--set formation.k\\q: bad") == "[grid] formation.k\\q: bad"
    # the label of an error found after loading lists every key the sample sets
    assert in_file_terms(spec, "/x.toml with --set formation.k_att, seed, sim.duration: "
                               "the scene could not be built") == (
        "/x.toml with the sample's overrides: the scene could not be built")


def test_an_interrupt_while_writing_the_results_says_how_to_finish_them(tiny_run, tmp_path,
                                                                       capsys, monkeypatch):
    """Ctrl-C (or SIGTERM) in the closing figures: exit 130, every row kept, and the message
    says what writes the rest; --resume then writes them without flying anything."""
    from quadformation import sweeps
    from quadformation.sweeps import report

    spec = tiny_run[0]
    out = tmp_path / "cut"

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sweeps, "load_sweep", lambda path: spec)
    monkeypatch.setattr(sweeps, "local_executor", lambda *a, **k: thread_handle()())
    monkeypatch.setattr(report, "summary_markdown", interrupted)
    assert cli.main(["sweep", "tiny", "--out", str(out), "--no-progress"]) == 130
    err = capsys.readouterr().err
    assert f"interrupted while writing the results of {out}: every finished row is kept" in err
    assert f"--resume --out {out}" in err
    assert not (out / "summary.md").exists() and list((out / "rows").iterdir())
    monkeypatch.undo()
    monkeypatch.setattr(sweeps, "load_sweep", lambda path: spec)
    assert cli.main(["sweep", "tiny", "--resume", "--out", str(out), "--no-progress"]) == 0
    assert (out / "summary.md").is_file() and (out / "results.parquet").is_file()
    assert "none left to fly, 4 from before" in capsys.readouterr().out


@pytest.mark.slow
def test_sweep_figures_take_the_figure_format(tiny_run, tmp_path, capsys, monkeypatch):
    """--figure-format reaches a sweep's closing figures and a replot's alike."""
    from quadformation import sweeps

    spec = tiny_run[0]
    monkeypatch.setattr(sweeps, "load_sweep", lambda path: spec)
    monkeypatch.setattr(sweeps, "local_executor", lambda *a, **k: thread_handle()())
    out = tmp_path / "svg"
    assert cli.main(["sweep", "tiny", "--out", str(out), "--no-progress",
                     "--figure-format", "svg"]) == 0
    assert (out / "distributions.svg").is_file() and not list(out.glob("*.png"))
    assert cli.main(["sweep-plot", str(out), "--figure-format", "pdf"]) == 0
    assert (out / "distributions.pdf").is_file() and (out / "summary.md").is_file()
    assert "re-plotted" in capsys.readouterr().out


def test_a_sweep_with_error_rows_says_so_on_stderr(tiny_run, capsys, monkeypatch):
    """The CLI's closing lines count the samples that could not be flown (status error) and
    show the first one's message, not only "N not completed"."""
    from quadformation import sweeps

    spec, out, _ = tiny_run
    monkeypatch.setattr(sweeps, "load_sweep", lambda path: spec)
    monkeypatch.setattr(sweeps, "local_executor", lambda *a, **k: thread_handle()())
    assert cli.main(["sweep", "tiny", "--resume", "--out", str(out.out_dir),
                     "--no-progress"]) == 0
    out, err = capsys.readouterr()
    assert "warning: 2 samples could not be flown (status error;" in err
    assert "e.g. sample 1: " in err and "radius" in err
    assert "4 of 4 samples done (none left to fly, 4 from before)" in out


def test_a_resume_with_nothing_left_and_a_replot_keep_the_summarys_executor(tiny_run,
                                                                            tmp_path):
    """A replot, and a resume of a finished sweep, rewrite summary.md without flying:
    its 'ran on' line stays the executor that flew the rows (they had written nothing, and
    'nothing to fly')."""
    spec = tiny_run[0]
    out = tmp_path / "done"
    run_sweep(spec, out, thread_handle(), progress=False, figures=False)

    def ran_on():
        return [x for x in (out / "summary.md").read_text().splitlines()
                if x.startswith("- ran on: ")]

    assert ran_on() == ["- ran on: threads"]
    assert cli.main(["sweep-plot", str(out)]) == 0
    assert ran_on() == ["- ran on: threads"]
    again = run_sweep(spec, out, thread_handle(), resume=True, progress=False, figures=False)
    assert again.n_skipped == again.n_samples == 4
    assert ran_on() == ["- ran on: threads"]


def test_resume_of_a_folder_holding_no_sweep_says_it_flies_everything(tmp_path, capsys,
                                                                        monkeypatch):
    (tmp_path / "tiny.toml").write_text(TINY, encoding="utf-8")
    from quadformation.sweeps import plots

    monkeypatch.setattr(sweep, "local_executor", lambda *a, **k: thread_handle()())
    monkeypatch.setattr(plots, "write_sweep_figures", lambda *a, **k: {})  # not about them
    out = tmp_path / "typo"  # a misspelt --out: it re-flew every sample without a word
    assert cli.main(["sweep", str(tmp_path / "tiny.toml"), "--out", str(out), "--resume",
                     "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert f"note: --resume: {out} holds no sweep yet; every sample is flown" in err, err
    assert cli.main(["sweep", str(tmp_path / "tiny.toml"), "--out", str(out), "--resume",
                     "--no-progress"]) == 0
    assert "note: --resume" not in capsys.readouterr().err  # now it holds one


# --- slow: real processes, a real kill, a real Dask scheduler ------------------------------

def sweep_cmd(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "quadformation", "sweep", *args],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, **kw)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT, signal.SIGTERM])
def test_resume_after_a_kill_skips_finished_samples(tmp_path, sig):
    text = TINY.replace('"formation.radius" = [2.0, -1.0]', '"formation.radius" = [1.5, 1.6]')
    # one flight per task (batched tasks finish too fast for a kill to land mid-sweep)
    text = "batch = 1\n" + text.replace("samples = 1", "samples = 3")
    (tmp_path / "s.toml").write_text(text.replace('"sim.duration" = 1.0', '"sim.duration" = 3.0')
                                     .replace('"formation.k_att" = [1.0, 40.0]',
                                              '"formation.k_att" = [1.0, 1.2]'))
    out = tmp_path / "out"
    proc = sweep_cmd(str(tmp_path / "s.toml"), "--out", str(out), "--workers", "1",
                     "--no-progress")
    deadline = time.monotonic() + 300
    while not list((out / "rows").glob("*.arrow")) and time.monotonic() < deadline:
        time.sleep(0.2)
    os.killpg(proc.pid, sig)  # the whole group, as Ctrl-C in a terminal does
    _, err = proc.communicate(timeout=300)
    if sig in (signal.SIGINT, signal.SIGTERM):  # SIGTERM as Ctrl-C, its own exit code
        assert proc.returncode == (130 if sig == signal.SIGINT else 143), err
        assert "--resume" in err and (out / "results.parquet").exists()
        assert "Traceback" not in err, err  # neither the parent's nor a worker's
    spec = load_sweep(tmp_path / "s.toml")
    rd = sweep.ResultsDir(out, sweep.row_schema(spec, generate_samples(spec)))
    before = rd.read_rows()
    assert 0 < before.num_rows < spec.n_samples
    flown: list[int] = []
    res = run_sweep(spec, out, thread_handle(counter=flown), resume=True, progress=False,
                    figures=False)
    assert set(flown).isdisjoint(before.column("sample_id").to_pylist())
    assert res.n_done == spec.n_samples == res.n_skipped + len(flown)
    after = pq.read_table(out / "results.parquet")
    # no row missing, none twice
    assert after.column("sample_id").to_pylist() == list(range(spec.n_samples))
    # the rows from before the kill are kept as they were (not flown again)
    old = {r["sample_id"]: r for r in before.to_pylist()}
    for r in after.to_pylist():
        if r["sample_id"] in old:
            assert r == old[r["sample_id"]]


@pytest.mark.slow
def test_sweep_on_a_dask_scheduler_started_from_the_command_line(tmp_path):
    port = 18786 + os.getpid() % 1000
    addr = f"tcp://127.0.0.1:{port}"
    dask = Path(sys.executable).with_name("dask")
    procs = [subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port",
                               str(port), "--no-dashboard"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        time.sleep(3)
        procs.append(subprocess.Popen([str(dask), "worker", addr, "--nworkers", "2",
                                       "--nthreads", "1", "--no-dashboard",
                                       "--host", "127.0.0.1"], cwd=REPO,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      start_new_session=True))
        (tmp_path / "s.toml").write_text(TINY)
        proc = sweep_cmd(str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"),
                         "--scheduler", addr, "--no-progress")
        out, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err
        assert f"Dask scheduler {addr}" in out
        table = pq.read_table(tmp_path / "o" / "results.parquet")
        assert table.column("status").to_pylist() == ["completed", "error", "diverged", "error"]
    finally:
        for p in procs[::-1]:
            os.killpg(p.pid, signal.SIGTERM)
            p.wait(timeout=60)


@pytest.mark.slow
def test_dask_gets_batches_of_samples_and_flies_them_as_worlds(tmp_path):
    """On Dask as on the local pool, the unit of work is a batch of samples
    (:func:`sweep.batch_size`), flown as worlds of one MuJoCo model (their wall time is
    their share of the batch), and the table equals one flown on threads."""
    text = ('base = "x"\nseed = 3\n[set]\n"sim.duration" = 0.5\n"sim.final_window" = 0.5\n'
            '[random]\nsamples = 8\n"quadrotor.mass" = {dist = "uniform", low = 0.48, '
            'high = 0.49}\n')
    spec = spec_of(text, tmp_path)
    sizes: list[int] = []

    def factory():
        handle = sweep.dask_executor(local_workers=1, processes=False, base=spec.base,
                                     overrides=sweep.fixed_overrides(spec))

        class Counting:
            def submit(self, fn, tasks, *a, **kw):
                sizes.append(len(tasks))
                return handle.executor.submit(fn, tasks, *a, **kw)

        return ExecutorHandle(Counting(), handle.description, handle.workers, handle.close)

    run_sweep(spec, tmp_path / "dask", factory, progress=False, figures=False)
    expected = sweep.batch_size(spec, spec.n_samples, 1)
    assert expected > 1 and sizes == [expected] * (spec.n_samples // expected)
    dask = pq.read_table(tmp_path / "dask" / "results.parquet")
    walls = dask.column("sample_wall_time_s").to_pylist()
    assert all(len(set(walls[i:i + expected])) == 1 for i in range(0, len(walls), expected))
    run_sweep(spec, tmp_path / "threads", thread_handle(), progress=False, figures=False)
    threads = pq.read_table(tmp_path / "threads" / "results.parquet")
    assert without_timing(dask).equals(without_timing(threads))


@pytest.mark.slow
def test_a_local_pool_worker_is_settled_after_its_warm_up():
    """The pool's workers freeze what their warm-up made (sweeps.settle), so their exit does
    not walk it; this process, which started them, is left alone."""
    import gc

    handle = sweep.local_executor(1, base="x", overrides=[])
    try:
        assert handle.executor.submit(gc.get_freeze_count).result() > 10_000
    finally:
        handle.close()
    assert gc.get_freeze_count() == 0


def _worker_settings(dask_worker):
    import gc

    import dask

    return {"profiler": "profile" in dask_worker.periodic_callbacks,
            "monitor_ms": dask_worker.periodic_callbacks["monitor"].callback_time,
            "tick_ms": dask_worker.periodic_callbacks["tick"].callback_time,
            "memory_limit": dask_worker.memory_manager.memory_limit,
            "frozen": gc.get_freeze_count(),
            "config": dask.config.get("distributed.worker.profile.enabled"),
            "trim": os.environ.get("MALLOC_TRIM_THRESHOLD_")}


def _listening(pid: int) -> set[str]:
    """The local addresses (IPv4 dotted, IPv6 hex) of every TCP socket process ``pid``
    listens on, read from Linux's /proc (independent of Dask's own account)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    hosts = set()
    for table in ("tcp", "tcp6"):
        for line in Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state == "0A" and inode in inodes:  # LISTEN
                ip = local.split(":")[0]
                hosts.add(".".join(str(int(ip[i:i + 2], 16)) for i in (6, 4, 2, 0))
                          if len(ip) == 8 else ip)
    return hosts


@pytest.mark.skipif(not Path("/proc/self/net/tcp").exists(), reason="reads Linux's /proc")
@pytest.mark.parametrize("processes", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_a_local_cluster_listens_on_loopback_only(processes):
    """Every TCP socket a LocalCluster the project starts listens on is on 127.0.0.1: the
    scheduler's and workers' comms and their HTTP servers (Dask binds an in-process
    worker's to every interface unless told; its default scheduler port 8787 is then also
    taken from any other cluster on the machine)."""
    handle = sweep.dask_executor(local_workers=2, processes=processes, base="x", overrides=[])
    try:
        from dask.distributed import get_client

        pids = {os.getpid()}  # the scheduler, the nannies, in-process workers
        if processes:
            pids |= set(get_client().run(os.getpid).values())  # the worker processes
        for pid in pids:
            hosts = _listening(pid)
            assert hosts and hosts <= {"127.0.0.1"}, (pid, hosts)
    finally:
        handle.close()


def _blas_threads():
    """OMP_NUM_THREADS in the process this runs in (os.environ.get itself would be pickled
    with this process's environment)."""
    return os.environ.get("OMP_NUM_THREADS")


@pytest.mark.slow
def test_a_local_cluster_of_processes_runs_without_what_only_a_dashboard_reads():
    """A LocalCluster the project starts (as ``--dask-local``): loopback only, and in its
    worker processes (where the nannies carried the settings) no statistical profiler, the
    system monitor and event-loop tick slowed down, no memory manager, and the warm-up's
    objects frozen out of the garbage collector (sweeps.settle), and glibc's trim threshold,
    which Dask's nannies would set, left as this process has it; its nannies poll no memory
    either. The settings do not leak into this process's Dask configuration, nor the
    nannies' environment for their workers (one BLAS thread each) into its environment."""
    import dask
    from dask.distributed import get_client

    from quadformation.sweeps.executors import LOCAL_CLUSTER_CONFIG, TRIM_VARIABLE

    trim = os.environ.get(TRIM_VARIABLE)
    environment = dict(os.environ)
    handle = sweep.dask_executor(local_workers=2, base="x", overrides=[])
    try:
        client = get_client()
        assert dict(os.environ) == environment
        workers_blas = set(client.run(_blas_threads).values())  # what the nannies gave them
        assert workers_blas == {environment.get("OMP_NUM_THREADS", "1")}
        seen = client.run(_worker_settings)
        assert len(seen) == 2 and all(a.startswith("tcp://127.0.0.1:") for a in seen)
        for settings in seen.values():
            assert settings["profiler"] is False and settings["config"] is False
            assert settings["monitor_ms"] == 5000 and settings["tick_ms"] == 500
            assert settings["memory_limit"] is None and settings["frozen"] > 10_000
            assert settings["trim"] == trim
        assert os.environ.get(TRIM_VARIABLE) == trim  # nor set here by the nannies
        for nanny in client.cluster.workers.values():
            assert "memory_monitor" not in nanny.periodic_callbacks
        assert client.cluster.scheduler.periodic_callbacks["tick"].callback_time == 500
    finally:
        handle.close()
    assert dict(os.environ) == environment
    for key in LOCAL_CLUSTER_CONFIG:
        assert dask.config.get(key) != LOCAL_CLUSTER_CONFIG[key], key


@pytest.mark.slow
@pytest.mark.parametrize("batch, held", [(1, 2), ("auto", 1)])
def test_a_local_cluster_worker_holds_a_task_ahead_only_for_one_flight_tasks(batch, held):
    """Dask's scheduler sends each one-thread worker ceil(worker saturation) tasks of a large
    group at a time, by Dask's own account of what each worker is processing: with Dask's
    default (1.1) a second one held ready, kept for one flight a task (it hides the round
    trip between two short tasks); for tasks of several flights only the one it runs (1.0),
    so that no task waits on a busy worker while the other has run out at the sweep's end."""
    from dask.distributed import get_client

    handle = sweep.dask_executor(local_workers=2, processes=False, base="x", overrides=[],
                                 batch=batch)
    try:
        client = get_client()
        # one graph, so Dask counts them one group from the start (it sends the first few
        # of a group submitted one by one before it is large enough to queue)
        futures = client.map(time.sleep, [1.0 + k / 1000 for k in range(8)])
        deadline = time.monotonic() + 10
        while (sum(map(len, client.processing().values())) < 2 * held
               and time.monotonic() < deadline):
            time.sleep(0.02)
        time.sleep(0.2)  # what more the scheduler would send, it has sent by now
        assert sorted(map(len, client.processing().values())) == [held, held]
        client.cancel(futures)
    finally:
        handle.close()


def _dask_cli(*args, **kw):
    dask = Path(sys.executable).with_name("dask")
    return subprocess.Popen([str(dask), *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True, **kw)


@pytest.mark.slow
def test_a_dask_worker_killed_mid_sweep_loses_no_row_and_duplicates_none(tmp_path):
    """A scheduler and two `dask worker` processes started from the command line (loopback
    only); one worker is SIGKILLed once rows are coming in: Dask gives its tasks to the other,
    and every sample has exactly one row, in the chunks as written, not only in the table."""
    port = 19786 + os.getpid() % 1000
    addr = f"tcp://127.0.0.1:{port}"
    procs = [_dask_cli("scheduler", "--host", "127.0.0.1", "--port", str(port),
                       "--no-dashboard")]
    try:
        time.sleep(3)
        workers = [_dask_cli("worker", addr, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                             "--host", "127.0.0.1", cwd=REPO) for _ in range(2)]
        procs += workers
        text = ('base = "x"\nseed = 5\nbatch = 1\n[set]\n"sim.duration" = 20.0\n'
                '"sim.final_window" = 5.0\n[random]\nsamples = 40\n"quadrotor.mass" = '
                '{dist = "uniform", low = 0.48, high = 0.49}\n')
        (tmp_path / "s.toml").write_text(text)
        out = tmp_path / "o"
        proc = sweep_cmd(str(tmp_path / "s.toml"), "--out", str(out), "--scheduler", addr,
                         "--no-progress")
        deadline = time.monotonic() + 300
        while not list((out / "rows").glob("*.arrow")) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert proc.poll() is None, "the sweep ended before a worker could be killed"
        os.killpg(workers[0].pid, signal.SIGKILL)
        workers[0].wait(timeout=30)
        stdout, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err
        assert "lost" not in err and "40 of 40 samples done" in stdout, (stdout, err)
        spec = load_sweep(tmp_path / "s.toml")
        import pyarrow as pa

        raw = []
        for chunk in sorted((out / "rows").glob("*.arrow")):
            with pa.memory_map(str(chunk)) as src:
                raw += pa.ipc.open_file(src).read_all().column("sample_id").to_pylist()
        assert sorted(raw) == list(range(spec.n_samples))  # none missing, none twice
        table = pq.read_table(out / "results.parquet")
        assert table.column("sample_id").to_pylist() == list(range(spec.n_samples))
        assert set(table.column("status").to_pylist()) == {"completed"}
    finally:
        for p in procs[::-1]:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
                p.wait(timeout=60)


def test_the_docs_name_only_scenario_keys_that_exist():
    """Every dotted name of a scenario section quoted in docs/sweeps.md, the README and
    docs/reliability.md is a key of the schema (`quadformation keys`) or a Python object of
    the package (e.g. `fuzzy.memberships`, `sim.Loop.build`)."""
    import importlib
    import re

    from quadformation.scenario import SECTIONS, describe_schema

    keys = set(re.findall(r"^\| `([^`]+)` \|", describe_schema(), re.M))
    assert "plant.mass" in keys and "formation.k_att" in keys

    def python_object(name: str) -> bool:
        module, *attrs = name.split(".")
        try:
            obj = importlib.import_module(f"quadformation.{module}")
            for a in attrs:
                obj = getattr(obj, a)
        except (ImportError, AttributeError):
            return False
        return True

    unknown = []
    for doc in ("docs/sweeps.md", "README.md", "docs/reliability.md"):
        text = (REPO / doc).read_text(encoding="utf-8")
        for name in set(re.findall(r"[\"`']([a-z_]+(?:\.[A-Za-z_0-9]+)+)", text)):
            if (name.split(".")[0] in SECTIONS and name not in keys
                    and not re.search(r"\.(py|md|toml|png|json|npz|csv)$", name)
                    and not python_object(name)):
                unknown.append(f"{doc}: {name}")
    assert unknown == []


def test_auto_batches_shrink_at_the_tail_on_several_workers(tmp_path):
    """"auto" on several workers: tasks of batch_size while plenty is left, then smaller
    ones (never below AUTO_BATCH_TAIL but for what is left), so the workers finish
    together; one worker, or a file's own batch, keeps one size. Every sample is in
    exactly one task, in order."""
    spec = spec_of('base = "x"\nseed = 3\n[random]\nsamples = 200\n"quadrotor.mass" = '
                   '{dist = "uniform", low = 0.48, high = 0.49}\n', tmp_path)
    two = sweep.batch_sizes(spec, 200, 2)
    assert sum(two) == 200 and two[0] == sweep.batch_size(spec, 200, 2) == 25
    assert all(a >= b for a, b in zip(two, two[1:])) and len(two) > 200 // 25
    assert min(two) >= sweep.AUTO_BATCH_TAIL
    one = sweep.batch_sizes(spec, 200, 1)
    assert one == [32] * 6 + [8]
    assert sweep.batch_sizes(spec, 3, 2) == [1, 1, 1]
    fixed = spec_of('base = "x"\nseed = 3\nbatch = 30\n[random]\nsamples = 200\n'
                    '"quadrotor.mass" = {dist = "uniform", low = 0.48, high = 0.49}\n',
                    tmp_path, name="fixed")
    assert sweep.batch_sizes(fixed, 200, 2) == [30] * 6 + [20]
