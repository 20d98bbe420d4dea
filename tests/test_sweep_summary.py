"""summary.md of a sweep: a grid's metrics as tables over its axes, failed samples with their
swept values, no line said twice (quadformation/sweeps/report.py)."""

from pathlib import Path

import pyarrow as pa

from quadformation.sweeps import generate_samples, load_sweep
from quadformation.sweeps.report import cell_axes, summary_markdown
from quadformation.sweeps.store import row_schema

GRID = """
base = "x"
[grid]
"control.law" = ["pdc", "lqr", "pid"]
"leader.move_time" = [2.5, 1.0, 0.75]
[success]
formation_radius_error_m = 0.05
"""
ZIPPED = """
base = "x"
[grid]
"leader.move_time" = [2.5, 0.8]
[zip]
"control.law" = ["pdc", "lqr"]
"control.frame" = ["world", "heading"]
"""


def spec_of(text: str, tmp_path: Path):
    path = tmp_path / "s.toml"
    path.write_text(text, encoding="utf-8")
    return load_sweep(path)


def fake_table(spec, value, failed=()):
    """Rows as a sweep writes them: ``value(values) -> formation_radius_error_m``; the
    samples in ``failed`` diverged."""
    samples = generate_samples(spec)
    rows = []
    for s in samples:
        bad = s.sample_id in failed
        err = value(s.values)
        rows.append({"sample_id": s.sample_id, "seed": s.seed, **s.values,
                     "overrides": " ".join(s.overrides),
                     "status": "diverged" if bad else "completed",
                     "message": "follower 1 tilted past 60 deg" if bad else "",
                     "success": not bad and all(err <= b for b in spec.success.values()),
                     "formation_radius_error_m": err, "max_tilt_deg": 10.0})
    return pa.Table.from_pylist(rows, schema=row_schema(spec, samples))


def test_a_grid_shows_each_metric_as_a_table_over_its_axes(tmp_path):
    spec = spec_of(GRID, tmp_path)
    laws, times = ["pdc", "lqr", "pid"], [2.5, 1.0, 0.75]
    # a value that names its cell: law index + move time / 100
    table = fake_table(spec, lambda v: laws.index(v["control.law"]) + v["leader.move_time"]
                       / 100, failed={5})   # pdc.. : sample 5 = lqr, 0.75
    text = summary_markdown(spec, table)
    lines = text.splitlines()
    head = "| control.law \\ leader.move_time | 2.5 | 1.0 | 0.75 |"
    # the success table, then one per metric, each headed by the axes
    assert lines.count(head) == 3
    i = lines.index("### formation_radius_error_m")
    assert lines[i + 2] == head
    assert lines[i + 4] == "| pdc | 0.025 | 0.01 | 0.0075 |"
    assert lines[i + 5] == "| lqr | 1.025 | 1.01 | diverged |"
    assert lines[i + 6] == "| pid | 2.025 | 2.01 | 2.007 |"
    j = lines.index("### success (completed, formation_radius_error_m <= 0.05)")
    assert lines[j + 4] == "| pdc | yes | yes | yes |"
    assert lines[j + 5] == "| lqr | no | no | no |"
    assert "Quantiles" not in text               # 1 sample per cell: no quantiles of 9
    # the failed sample names its swept values
    assert ("| 5 | control.law = lqr, leader.move_time = 0.75 | diverged | follower 1 tilted"
            in text)
    # nothing said twice (a table's header, rule and blank lines aside)
    said = [x for x in lines if x and not x.startswith("| ---") and x != head]
    assert len(said) == len(set(said)), [x for x in said if said.count(x) > 1]
    assert text.count("No completed sample has a value of") == 1
    assert "preflight_max_eig" in text.split("No completed sample has a value of")[1]


def test_zip_variants_go_down_and_the_last_grid_axis_across(tmp_path):
    spec = spec_of(ZIPPED, tmp_path)
    assert [k for k, _ in cell_axes(spec)] == ["leader.move_time",
                                              "control.law, control.frame"]
    table = fake_table(spec, lambda v: v["leader.move_time"] / 100
                       + (v["control.law"] == "lqr"))
    lines = summary_markdown(spec, table).splitlines()
    i = lines.index("### formation_radius_error_m")
    assert lines[i + 2] == "| control.law, control.frame \\ leader.move_time | 2.5 | 0.8 |"
    assert lines[i + 4:i + 6] == ["| pdc, world | 0.025 | 0.008 |",
                                  "| lqr, heading | 1.025 | 1.008 |"]


def test_one_axis_is_one_table_with_a_row_per_metric(tmp_path):
    spec = spec_of('base = "x"\n[grid]\n"control.law" = ["pdc", "lqr"]\n', tmp_path)
    table = fake_table(spec, lambda v: 0.01 if v["control.law"] == "pdc" else 0.5)
    lines = summary_markdown(spec, table).splitlines()
    i = lines.index("| metric \\ control.law | pdc | lqr |")
    assert lines[i + 2] == "| success | yes | yes |"      # no [success] bound: completed
    assert "| formation_radius_error_m | 0.01 | 0.5 |" in lines
    assert "| max_tilt_deg | 10 | 10 |" in lines


def test_a_random_sweep_keeps_its_quantiles(tmp_path):
    spec = spec_of('base = "x"\n[random]\nsamples = 4\n"quadrotor.mass" = {dist = "uniform",'
                   ' low = 0.48, high = 0.49}\n', tmp_path)
    assert cell_axes(spec) == []
    table = fake_table(spec, lambda v: 0.01)
    text = summary_markdown(spec, table)
    assert "Quantiles over the 4 completed samples:" in text and "By cell" not in text
