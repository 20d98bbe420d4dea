"""A sweep's report: the results table (Parquet, CSV), its summary and figures, and
:func:`replot` to redraw them from the table without flying."""

from __future__ import annotations

import json
import shlex
import tomllib
from itertools import product
from pathlib import Path

import numpy as np

from quadformation.files import write_atomic
from quadformation.sweeps.spec import (SETUP_METRICS, STATUSES, SweepError, SweepSpec,
                                       generate_samples, sweep_from_dict, toml_value)
from quadformation.sweeps.worker import _metric_fields
from quadformation.sweeps.store import ResultsDir, _cell, _column_type, row_schema


def write_results(spec: SweepSpec, rd: ResultsDir, table, *, executor: str = "",
                  figures: bool = True, tables: bool = True, n_samples: int | None = None,
                  figure_format: str = "png") -> dict:
    """results.parquet and results.csv (unless not ``tables``), summary.md and the figures
    (in ``figure_format``: png, svg or pdf), each written atomically."""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    files = {}
    if tables:
        files["parquet"] = write_atomic(rd.path / "results.parquet",
                                         lambda tmp: pq.write_table(table, str(tmp)))
        files["csv"] = write_atomic(rd.path / "results.csv",
                                     lambda tmp: pacsv.write_csv(table, str(tmp)))
    text = summary_markdown(spec, table, executor=executor, n_samples=n_samples)
    files["summary"] = write_atomic(rd.path / "summary.md",
                                     lambda tmp: tmp.write_text(text, encoding="utf-8"))
    if figures:  # matplotlib only then: its import is 0.8 s of a --no-figures sweep's end
        from quadformation.sweeps import plots as sweep_plots

        # the same writer as sweep-plot: it also removes the vs_ and heatmap_ figures an
        # earlier table made (an interrupted sweep's first rows varied other axes)
        files.update(sweep_plots.write_sweep_figures(
            table, rd.path, axes=list(spec.axes), fmt=figure_format, write=write_atomic,
            crossed=spec.crossed_axes))
    return files


def outcome_metrics(table) -> list[str]:
    """Metric columns that measure an outcome (not the set-up or the machine's speed)."""
    import pyarrow.types as pat

    return [name for name, _ in _metric_fields() if name not in SETUP_METRICS
            and name in table.column_names
            and (pat.is_floating(table.schema.field(name).type)
                 or pat.is_integer(table.schema.field(name).type))]


MAX_GROUPS = 12  #: a categorical axis with more values than this gets no sections


def summary_groups(spec: SweepSpec, rows: list[dict]) -> list[tuple[str, list[dict]]]:
    """The summary's sections after "all samples": one per value of each categorical axis
    (text or true/false: a law, a turbulence level; [grid] or a [random] choice), and one per
    position of a [zip] block that holds such a value (its values together name a variant),
    in the file's order. Numeric axes have their vs_ figures instead."""
    def categorical(values) -> bool:
        return all(isinstance(v, (str, bool)) for v in values)

    def label(key, value) -> str:
        return f"{key} = {value if isinstance(value, str) else toml_value(value)}"

    out: list[tuple[str, list[dict]]] = []
    if spec.zip and any(categorical(vals) for vals in spec.zip.values()):
        n = len(next(iter(spec.zip.values())))
        if n <= MAX_GROUPS:
            for i in range(n):
                variant = {k: vals[i] for k, vals in spec.zip.items()}
                out.append((", ".join(label(k, v) for k, v in variant.items()),
                            [r for r in rows if all(r[k] == v for k, v in variant.items())]))
    axes = dict(spec.grid)
    axes.update({k: d.params.get("values", []) for k, d in spec.random.items()
                 if d.dist == "choice"})
    for key, values in axes.items():
        values = list(dict.fromkeys(values))
        if values and categorical(values) and len(values) <= MAX_GROUPS:
            out += [(label(key, v), [r for r in rows if r[key] == v]) for v in values]
    return out


TIMES = " × "  #: joins the axes of a cell table's title


def _cell_label(value) -> str:
    return value if isinstance(value, str) else toml_value(value)


def cell_axes(spec: SweepSpec) -> list[tuple[str, list]]:
    """The axes whose values make a designed cell, in the file's order: each [grid] key with
    its values, and the [zip] block as one axis (its keys joined by ", ", each value the
    tuple of one position). [random] draws are samples within a cell, not an axis."""
    def as_stored(values: list) -> list:  # as the table holds them: a list as its TOML text
        kind = _column_type(values)
        return [_cell(v, kind) for v in values]

    axes = [(k, as_stored(list(v))) for k, v in spec.grid.items()]
    if spec.zip:
        n = len(next(iter(spec.zip.values())))
        stored = [as_stored(list(v)) for v in spec.zip.values()]
        axes.append((", ".join(spec.zip), [tuple(v[i] for v in stored) for i in range(n)]))
    return axes


def _cell_key(spec: SweepSpec, row: dict) -> tuple:
    key = tuple(row[k] for k in spec.grid)
    if spec.zip:
        key += (tuple(row[k] for k in spec.zip),)
    return key


def _value_label(value) -> str:
    if isinstance(value, tuple):
        return ", ".join(_cell_label(v) for v in value)
    return _cell_label(value)


def _grid_tables(spec: SweepSpec, rows: list[dict], metrics: list[str]) -> list[str]:
    """One table per metric over the cells: the last cell axis across, the others down.

    A cell shows its completed sample's value (the median of its completed samples when a
    [random] block draws several per cell), or the status of its samples when none
    completed ("diverged", "error"; "not flown" for a cell not done yet)."""
    axes = cell_axes(spec)
    cells: dict[tuple, list[dict]] = {}
    for r in rows:
        cells.setdefault(_cell_key(spec, r), []).append(r)
    # across: the last [grid] axis (short numbers or names); down: the rest, the [zip]
    # variants (long labels) first
    col = len(spec.grid) - 1 if spec.grid else 0
    (col_name, col_values), row_axes = axes[col], axes[col + 1:] + axes[:col]
    order = [len(axes) - 1] * bool(spec.zip and spec.grid) + list(range(col))
    row_keys = list(product(*(v for _, v in row_axes))) or [()]

    def key_of(rk: tuple, cv) -> tuple:  # back to the cell key's order (grid..., zip)
        parts = dict(zip(order, rk))
        parts[col] = cv
        return tuple(parts[i] for i in range(len(axes)))

    head_left = "; ".join(k for k, _ in row_axes) or "metric"
    header = (f"| {head_left} \\ {col_name} | "
              + " | ".join(_value_label(v) for v in col_values) + " |")
    rule = "| --- " * (len(col_values) + 1) + "|"
    per_cell = "" if spec.samples == 1 else (
        f" (median of a cell's completed samples, of {spec.samples} per cell)")

    def cell_text(group: list[dict] | None, metric: str | None) -> str:
        if not group:
            return "not flown"
        ok = [r for r in group if r["status"] == "completed"]
        if metric is None:  # the success row
            gs = sum(bool(r["success"]) for r in group)
            return ("yes" if gs else "no") if len(group) == 1 else f"{gs} of {len(group)}"
        vals = [r[metric] for r in ok if r[metric] is not None and np.isfinite(r[metric])]
        if vals:
            return f"{float(np.median(vals)):.4g}"
        if ok:
            return "-"
        return "/".join(dict.fromkeys(r["status"] for r in group))

    def table(metric: str | None) -> list[str]:
        out = [header, rule]
        if not row_axes:  # one axis: a row per metric, in one table
            return out + [f"| {m or 'success'} | " + " | ".join(
                cell_text(cells.get((cv,)), m) for cv in col_values) + " |"
                for m in [None, *metrics]]
        for rk in row_keys:
            label = "; ".join(_value_label(v) for v in rk)
            out.append(f"| {label} | " + " | ".join(
                cell_text(cells.get(key_of(rk, cv)), metric) for cv in col_values) + " |")
        return out

    crit = "".join(f", {k} <= {v:g}" for k, v in spec.success.items())
    lines = [f"## By cell: {TIMES.join(k for k, _ in axes)}", "",
             f"Each metric over the grid{per_cell}; a cell no sample of which completed "
             "shows its status.", ""]
    if not row_axes:
        return lines + [f"success: completed{crit}", ""] + table(None) + [""]
    lines += [f"### success (completed{crit})", ""] + table(None)
    for m in metrics:
        lines += ["", f"### {m}", ""] + table(m)
    return lines + [""]


def _quantile_section(title: str, group: list[dict], metrics: list[str], *,
                      n_done: int, total: int) -> list[str]:
    if not group:  # a choice never drawn, or a part of the design not flown yet
        return [f"## {title}: no sample of it " + ("is done yet" if n_done < total else
                                                   "was drawn"), ""]
    qs = (0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0)
    ok = [r for r in group if r["status"] == "completed"]
    gs = sum(bool(r["success"]) for r in group)
    lines = [f"## {title}: {gs} of {len(group)} succeed "
             f"({100 * gs / max(len(group), 1):.1f} %)", "",
             f"Quantiles over the {len(ok)} completed samples:", "",
             "| metric | min | 5 % | 25 % | median | 75 % | 95 % | max |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for m in metrics:
        vals = np.array([r[m] for r in ok if r[m] is not None and np.isfinite(r[m])], float)
        lines.append(f"| {m} | " + (" | ".join(f"{q:.4g}" for q in np.quantile(vals, qs))
                                     if vals.size else " | ".join("-" * 7)) + " |")
    return lines + [""]


def summary_markdown(spec: SweepSpec, table, *, executor: str = "",
                     n_samples: int | None = None) -> str:
    """summary.md: counts and success rate; for a sweep with [grid] or [zip] cells, each
    metric as a table over the cells (:func:`cell_axes`); otherwise quantiles of each metric
    over all samples and per section of :func:`summary_groups`; then the failed samples with
    their swept values."""
    rows = table.to_pylist()
    n = len(rows)
    total = n_samples if n_samples is not None else spec.n_samples
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    succ = sum(bool(r["success"]) for r in rows)
    lines = [f"# Sweep {spec.name}", ""]
    if spec.description:
        lines += [spec.description, ""]
    crit = ("completed" + "".join(f", {k} <= {v:g}" for k, v in spec.success.items()))
    lines += [f"- base scenario: `{spec.base}`, sweep seed {spec.seed}",
              f"- samples: {n} of {total} done"
              + ("" if n == total else " (incomplete: rerun with --resume)"),
              "- status: " + ", ".join(f"{counts[s]} {s}" for s in STATUSES if counts[s]),
              f"- success ({crit}): {succ} of {n} ({100 * succ / max(n, 1):.1f} %)"]
    if executor:
        lines.append(f"- ran on: {executor}")
    walls = [r["sample_wall_time_s"] for r in rows if r["sample_wall_time_s"] is not None]
    if walls:
        lines.append(f"- wall time per sample: median {np.median(walls):.2f} s, total "
                     f"{np.sum(walls):.1f} worker-s")
    example = next((r for r in rows if r["status"] == "completed"), rows[0] if rows else None)
    if example is not None:
        lines += ["", f"Rerun one sample alone, e.g. sample {example['sample_id']}: "
                  f"`quadformation run {shlex.quote(spec.base)} --no-video "
                  f"{example['overrides']}` (any row: its `overrides` column).", ""]
    ok = [r for r in rows if r["status"] == "completed"]
    metrics, unrecorded = [], []
    for m in outcome_metrics(table):
        has = any(r[m] is not None and np.isfinite(r[m]) for r in ok)
        (metrics if has else unrecorded).append(m)
    if unrecorded and ok:  # said once, for the whole sweep
        lines += [f"No completed sample has a value of {', '.join(unrecorded)} (the metrics "
                  "and when each is recorded: quadformation.metrics.Metrics).", ""]
    groups = [("all samples", rows)] + summary_groups(spec, rows)
    if cell_axes(spec):
        lines += _grid_tables(spec, rows, metrics)
        if spec.samples == 1:  # a cell is one flight: its table says all, quantiles nothing
            groups = []
    for title, group in groups:
        lines += _quantile_section(title, group, metrics, n_done=n, total=total)
    errors = [r for r in rows if r["status"] in ("error", "diverged")]
    if errors:
        lines += [f"## Failed samples" + (f" (first 20 of {len(errors)})"
                                          if len(errors) > 20 else ""), "",
                  "| sample | swept values | status | message |", "| --- | --- | --- | --- |"]
        for r in errors[:20]:
            msg = (r["message"] or "").replace("|", "\\|").replace("\n", " ")
            swept = ", ".join(f"{k} = {_cell_label(r[k])}" for k in spec.axes)
            lines.append(f"| {r['sample_id']} | {swept} | {r['status']} | {msg[:300]} |")
        lines.append("")
    return "\n".join(lines)


def earlier_executor(out_dir: Path) -> str:
    """What flew a folder's rows, as its summary.md says ("" if it says nothing): a resume
    with nothing left to fly, and a replot, rewrite the summary without replacing it."""
    prefix = "- ran on: "
    try:
        lines = (Path(out_dir) / "summary.md").read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError):
        return ""
    return next((line[len(prefix):] for line in lines if line.startswith(prefix)
                 and line[len(prefix):] != "nothing to fly"), "")


def replot(out_dir: Path, figure_format: str = "png") -> dict:
    """Rewrite summary.md and the figures (in ``figure_format``) of a results folder from
    its table, flying nothing."""
    out_dir = Path(out_dir)
    src = out_dir / "sweep.toml"
    if not src.is_file():
        raise SweepError(f"{out_dir}: not a sweep folder (no sweep.toml); give the --out folder "
                         "of a sweep")
    raw = tomllib.loads(src.read_text(encoding="utf-8"))
    try:  # the base as resolved when the sweep started (a relative path moved with its file)
        raw["base"] = json.loads((out_dir / "sweep.json").read_text(encoding="utf-8"))["base"]
    except (OSError, ValueError, KeyError):
        pass
    spec = sweep_from_dict(raw, source=str(src), default_name=out_dir.name)
    samples = generate_samples(spec)
    rd = ResultsDir(out_dir, row_schema(spec, samples))
    table = rd.read_rows()
    if table.num_rows == 0:
        raise SweepError(f"{out_dir}: no finished samples to plot yet")
    return write_results(spec, rd, table, tables=False, n_samples=len(samples),
                         executor=earlier_executor(out_dir), figure_format=figure_format)
