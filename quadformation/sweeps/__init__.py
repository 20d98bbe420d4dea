"""Sweeps: many flights of one base scenario over dotted-key axes, one table of results.

A sweep file (TOML) names a base scenario, fixed overrides and axes::

    base = "x"                  # bundled name, or a scenario path (relative to this file)
    seed = 7                    # every sample's seed derives from it
    [set]                       # fixed overrides for every sample
    "sim.duration" = 3.0
    [grid]                      # crossed axes: 3 x 2 = 6 cells
    "formation.k_att" = [0.5, 1.0, 1.5]
    "formation.radius" = [1.5, 2.0]
    [zip]                       # axes advanced together (equal lengths): one more factor
    "leader.move_time" = [2.5, 1.5]
    "leader.dwell" = [1.5, 1.0]
    [random]                    # Monte Carlo draws, `samples` of them per cell
    samples = 500
    "quadrotor.mass" = {dist = "normal", mean = 0.486, std = 0.03, low = 0.4, high = 0.6}
    [success]                   # optional: a completed sample succeeds if each metric <= bound
    formation_radius_error_m = 0.05

The design is grid cells x zip positions x random draws; with no ``[random]`` block each cell
is flown once. Draw ``j`` (its random values and the scenario's ``seed``) comes from
``SeedSequence(seed, spawn_key=(j,))`` and is the same in every cell, so cells are compared on
common random numbers (the same plants and disturbances under each controller). Every key is
generic: it becomes a ``--set KEY=VALUE`` override of the base scenario, so any scenario key
(``control.law``, ``wind.turbulence``, ...) can be an axis.

Work goes to any :class:`concurrent.futures.Executor` (a local process pool, Dask's, or one
thread of this process for laws registered at run time: :func:`in_process_executor`); the
unit of work is a *list* of samples (:func:`run_samples`, :func:`batch_size` of them per
task), flown as worlds of one MuJoCo model where they share a structure. Finished rows go
to ``DIR/rows/`` as atomic Arrow IPC chunks as they complete; :func:`run_sweep` resumes from
them, and writes ``results.parquet``, ``results.csv``, ``summary.md`` and figures at the end.

The package, a module per idea: :mod:`.spec` (the file and its samples), :mod:`.worker`
(flying samples into rows), :mod:`.executors` (local pool, Dask), :mod:`.store` (the
results folder), :mod:`.run` (:func:`run_sweep`), :mod:`.report` (table, summary,
figures), :mod:`.plots` (the figures), :mod:`.cli` (``quadformation sweep``).
"""

from quadformation.sweeps.executors import (ExecutorHandle, dask_executor, in_process_executor,
                                            local_executor)
from quadformation.sweeps.report import outcome_metrics, replot, summary_markdown, write_results
from quadformation.sweeps.run import SweepOutcome, run_sweep
from quadformation.sweeps.spec import (AUTO_BATCH_MAX, AUTO_BATCH_TAIL, DISTRIBUTIONS,
                                       DONE_STATUSES, SETUP_METRICS, STATUSES, SWEEP_DIR,
                                       TIMING_COLUMNS, TOP_KEYS, Distribution, Sample,
                                       SweepError, SweepSpec, batch_size, batch_sizes,
                                       did_you_mean, draw_seed_sequence, fixed_overrides,
                                       generate_samples, load_sweep, sweep_from_dict,
                                       toml_value)
from quadformation.sweeps.store import (ResultsDir, keep_log_ids, make_row, prepare_out_dir,
                                        row_schema, start_out_dir)
from quadformation.sweeps.worker import Task, run_sample, run_samples, settle, warm_up

__all__ = ["AUTO_BATCH_MAX", "AUTO_BATCH_TAIL", "DISTRIBUTIONS", "DONE_STATUSES",
           "SETUP_METRICS", "STATUSES", "SWEEP_DIR", "TIMING_COLUMNS", "TOP_KEYS",
           "Distribution", "ExecutorHandle", "ResultsDir", "Sample", "SweepError",
           "SweepOutcome", "SweepSpec", "Task", "batch_size", "batch_sizes", "dask_executor",
           "did_you_mean", "draw_seed_sequence", "fixed_overrides", "generate_samples",
           "in_process_executor", "keep_log_ids", "load_sweep", "local_executor", "make_row",
           "outcome_metrics", "prepare_out_dir", "replot", "row_schema", "run_sample",
           "run_samples", "run_sweep", "settle", "start_out_dir", "summary_markdown",
           "sweep_from_dict", "toml_value", "warm_up", "write_results"]
