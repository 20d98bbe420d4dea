"""Running a sweep: every sample not yet done, on the executor given, rows streamed to
the results folder, Ctrl-C and SIGTERM keeping every finished row (:func:`run_sweep`)."""

from __future__ import annotations

import concurrent.futures as cf
import queue
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable


from quadformation.errors import QuadformationError
from quadformation.files import removed_if_empty
from quadformation.sweeps.spec import (DONE_STATUSES, Sample, SweepError, SweepSpec,
                                       batch_sizes, generate_samples, in_file_terms,
                                       toml_value)
from quadformation.sweeps.worker import Task, run_samples
from quadformation.sweeps.executors import ExecutorHandle
from quadformation.sweeps.store import make_row, prepare_out_dir, start_out_dir
from quadformation.sweeps.report import earlier_executor, write_results


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep did.

    Attributes
    ----------
    out_dir : the results folder.
    n_samples : samples in the design.
    n_done : samples with a final row (this run and earlier ones).
    n_skipped : samples already done when this run started (--resume).
    n_failed : rows whose status is not "completed".
    interrupted : True if Ctrl-C stopped the sweep before every sample was flown.
    executor : what ran the samples.
    files : written result files by kind.
    lost : (sample id, error) of samples whose worker failed (no row; --resume flies them).
    errors : (sample id, message) of rows whose status is "error": samples that could not
        be set up or flown (their scenario refused, a law's design failed).
    """

    out_dir: Path
    n_samples: int
    n_done: int
    n_skipped: int
    n_failed: int
    interrupted: bool
    executor: str
    files: dict
    lost: tuple = ()
    errors: tuple = ()


def check_design(spec: SweepSpec, samples: list[Sample]) -> None:
    """Refuse, before anything flies, a sweep none of whose samples can be set up: the first
    sample of each grid and zip cell (its first random draw) is loaded as a worker would
    load it, until one loads. A key the scenarios do not have (a misspelt axis) fails them
    all; a value refused in some cells only makes those cells' samples error rows.

    Raises
    ------
    SweepError
        naming the sweep file, the first sample and the loader's own message.
    """
    from quadformation.scenario import load_scenario

    first = None
    for sample in samples[::spec.samples]:
        try:
            load_scenario(spec.base, list(sample.overrides))
            return
        except QuadformationError as exc:
            first = first or (sample, exc)
    if first is not None:
        sample, exc = first
        values = ", ".join(f"{k} = {toml_value(v)}" for k, v in sample.values.items())
        raise SweepError(f"{spec.source}: no sample of the design can be set up on base "
                         f"{spec.base!r}, nothing was flown; sample {sample.sample_id}"
                         f"{f' ({values})' if values else ''}: "
                         f"{in_file_terms(spec, str(exc))}") from None


def run_sweep(spec: SweepSpec, out_dir: Path, handle_factory: Callable[[], ExecutorHandle], *,
              resume: bool = False, keep_logs: set[int] = frozenset(), progress: bool = False,
              flush_s: float = 1.0, figures: bool = True,
              figure_format: str = "png") -> SweepOutcome:
    """Fly every sample not yet done on the executor that ``handle_factory`` makes.

    Parameters
    ----------
    spec : the sweep.
    out_dir : the results folder.
    handle_factory : makes the :class:`ExecutorHandle` (called only if there is work).
    resume : continue a folder that holds part of this sweep.
    keep_logs : sample ids whose trajectory.npz to keep in ``out_dir/logs``.
    progress : show a progress bar (done, failed, time left) on stderr; off unless asked
        (`quadformation sweep` asks for it).
    flush_s : s; pending rows are written as a chunk at least this often.
    figures : write the figures at the end, in ``figure_format`` (png, svg or pdf).

    A Ctrl-C stops submitting, waits for the flights under way, writes every finished row and
    the result files, and returns with ``interrupted`` set.
    """
    from tqdm import tqdm

    samples = generate_samples(spec)
    check_design(spec, samples)
    # a sweep that cannot start (its executor: no Dask scheduler there) leaves no folder
    with removed_if_empty(out_dir):
        rd = prepare_out_dir(spec, samples, out_dir, resume=resume)
        done_table = rd.read_rows()
        status = dict(zip(done_table.column("sample_id").to_pylist(),
                          done_table.column("status").to_pylist()))
        todo = [s for s in samples if status.get(s.sample_id) not in DONE_STATUSES]
        if keep_logs:
            rd.logs_dir.mkdir(exist_ok=True)
        handle = handle_factory() if todo else None
    n_skipped = len(samples) - len(todo)
    interrupted = False
    description = earlier_executor(rd.path) or "nothing to fly"
    failed = sum(1 for v in status.values() if v in DONE_STATUSES and v != "completed")
    lost: list[tuple[list[Sample], str]] = []
    if todo:
        start_out_dir(spec, samples, rd)
        description = handle.description
        pending: list[dict] = []
        last_flush = time.monotonic()
        bar = tqdm(total=len(samples), initial=n_skipped, desc=f"sweep {spec.name}",
                   unit="flight", disable=not progress, smoothing=0.1, dynamic_ncols=True)
        bar.set_postfix(failed=failed, lost=0)
        by_future = {}
        finished_q: queue.SimpleQueue = queue.SimpleQueue()
        try:
            start = 0
            for k in batch_sizes(spec, len(todo), handle.workers):
                group = todo[start:start + k]
                start += k
                tasks = [Task(spec.base, s, str(rd.logs_dir / f"sample-{s.sample_id:06d}.npz")
                              if s.sample_id in keep_logs else None) for s in group]
                fut = handle.executor.submit(run_samples, tasks)
                by_future[fut] = group
                # a queue, not cf.wait: waiting on every pending future costs O(n) per call
                fut.add_done_callback(finished_q.put)
            while by_future:
                try:
                    finished = [finished_q.get(timeout=flush_s)]
                except queue.Empty:
                    finished = []
                while not finished_q.empty():
                    finished.append(finished_q.get())
                for fut in finished:
                    batch = by_future.pop(fut)
                    try:
                        results = fut.result()
                    except Exception as exc:  # noqa: BLE001 - a worker died, not a sample
                        # no row: these samples are not done, and --resume flies them again
                        lost.append((batch, f"{type(exc).__name__}: {exc}"))
                        results = []
                    for s, result in zip(batch, results):
                        row = make_row(spec, s, result)
                        pending.append(row)
                        failed += row["status"] != "completed"
                    bar.update(len(batch))
                bar.set_postfix(failed=failed, lost=sum(len(b) for b, _ in lost))
                if pending and time.monotonic() - last_flush >= flush_s:
                    rd.write_chunk(pending)
                    pending, last_flush = [], time.monotonic()
        except KeyboardInterrupt:
            interrupted = True
            for fut in by_future:
                fut.cancel()
            # flights under way finish (their workers ignore SIGINT); keep their rows
            for fut in list(by_future):
                if fut.cancelled():
                    continue
                try:
                    for s, result in zip(by_future[fut], fut.result()):
                        pending.append(make_row(spec, s, result))
                except (cf.CancelledError, KeyboardInterrupt, Exception):  # noqa: BLE001
                    pass
        finally:
            rd.write_chunk([r for r in pending if r["status"] in DONE_STATUSES])
            bar.close()
            handle.close()
    table = rd.read_rows()
    try:
        files = write_results(spec, rd, table, executor=description, figures=figures,
                              n_samples=len(samples), figure_format=figure_format)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM in the closing tables or figures
        raise KeyboardInterrupt(
            f"interrupted while writing the results of {rd.path}: every finished row is "
            f"kept; write its tables, summary and figures with --resume --out {rd.path} "
            "(it flies only what is not done)") from None
    statuses = table.column("status").to_pylist()
    errors = tuple((sid, msg) for sid, status, msg in zip(
        table.column("sample_id").to_pylist(), statuses, table.column("message").to_pylist())
        if status == "error")
    return SweepOutcome(out_dir=rd.path, n_samples=len(samples), n_done=len(statuses),
                        n_skipped=n_skipped,
                        n_failed=sum(s != "completed" for s in statuses),
                        interrupted=interrupted, executor=description, files=files,
                        lost=tuple((s.sample_id, msg) for b, msg in lost for s in b),
                        errors=errors)
