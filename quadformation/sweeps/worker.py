"""What a worker does: fly a list of samples (batched worlds where they share a
structure) and make one row of metrics each; never raises for a bad sample."""

from __future__ import annotations

import dataclasses
import gc
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence


from quadformation.errors import QuadformationError
from quadformation.sweeps.spec import Sample


@dataclass(frozen=True)
class Task:
    """What a worker needs to fly one sample: picklable, no open handles.

    Attributes
    ----------
    base : the base scenario (bundled name or absolute path).
    sample : the sample.
    log_path : where to write the sample's trajectory.npz, or None.
    """

    base: str
    sample: Sample
    log_path: str | None = None


def _metric_fields() -> list[tuple[str, type]]:
    from quadformation.metrics import Metrics

    return [(f.name, f.type) for f in dataclasses.fields(Metrics) if f.name != "status"]


def _row(task: Task, res, t0: float) -> dict:
    """A sample's row from its flight (and its log kept when asked)."""
    from quadformation.metrics import compute_metrics

    metrics = compute_metrics(res).as_dict()
    status = metrics.pop("status")
    row = {"sample_id": task.sample.sample_id, "status": status, "message": res.message,
           **metrics}
    if task.log_path is not None:
        from quadformation.results import write_npz

        write_npz(res, Path(task.log_path))  # atomic: a temporary name, then renamed
    row["sample_wall_time_s"] = time.perf_counter() - t0
    return row


def _error_row(task: Task, exc: Exception, t0: float) -> dict:
    message = str(exc) if isinstance(exc, QuadformationError) else f"{type(exc).__name__}: {exc}"
    return {"sample_id": task.sample.sample_id, "status": "error", "message": message,
            "sample_wall_time_s": time.perf_counter() - t0}


def run_sample(task: Task) -> dict:
    """Fly one sample; never raises for a bad sample: the row says what went wrong.

    Returns
    -------
    dict : ``sample_id``, ``status``, ``message``, every metric (None where the sample did
        not fly), ``sample_wall_time_s`` (s, everything: scene, gains, flight, metrics).
    """
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    t0 = time.perf_counter()
    try:
        sc = load_scenario(task.base, list(task.sample.overrides))
        return _row(task, simulate(sc, progress=False), t0)
    except Exception as exc:  # noqa: BLE001 - a bug in one sample must not stop the sweep
        return _error_row(task, exc, t0)


def run_samples(tasks: Sequence[Task]) -> list[dict]:
    """The unit of work sent to an executor: a list of samples, one row each, in order.

    Samples of one structure that can fly batched (:func:`quadformation.batch.batchable`)
    fly as worlds of one MuJoCo model (:func:`quadformation.batch.simulate_batch`), every
    one exactly as it would alone; the others fly one by one. A sample's wall time is its
    share of the batch.
    """
    if len(tasks) < 2:
        return [run_sample(t) for t in tasks]
    from quadformation.batch import batchable, simulate_batch, structure_key
    from quadformation.metrics import LOG_READ
    from quadformation.scenario import load_scenario

    rows: dict[int, dict] = {}
    groups: dict[tuple, list] = {}
    t0 = time.perf_counter()
    for i, task in enumerate(tasks):
        try:
            sc = load_scenario(task.base, list(task.sample.overrides))
        except Exception as exc:  # noqa: BLE001 - the row says why
            rows[i] = _error_row(task, exc, t0)
            continue
        if batchable(sc):
            groups.setdefault(structure_key(sc), []).append((i, sc))
        else:
            rows[i] = run_sample(task)
    for members in groups.values():
        if len(members) == 1:
            i = members[0][0]
            rows[i] = run_sample(tasks[i])
            continue
        t1 = time.perf_counter()
        made: dict[int, dict] = {}

        def consume(j: int, res, members=members) -> None:
            i = members[j][0]
            try:
                made[i] = _row(tasks[i], res, time.perf_counter())
            except Exception as exc:  # noqa: BLE001
                made[i] = _error_row(tasks[i], exc, t1)

        # rows only, no log kept: the flight keeps just the arrays the metrics read
        read = (LOG_READ if all(tasks[i].log_path is None for i, _ in members) else None)
        try:
            simulate_batch([sc for _, sc in members], buffers=_worker_buffers(),
                           consume=consume, read=read)
        except Exception:  # noqa: BLE001 - e.g. one sample's gains fail: fly them alone
            for i, _ in members:
                rows[i] = run_sample(tasks[i])
            continue
        share = (time.perf_counter() - t1) / len(members)
        for i, row in made.items():  # a sample's wall time: its share of the batch
            row["sample_wall_time_s"] = share
        rows.update(made)
    return [rows[i] for i in range(len(tasks))]


_BUFFERS = None


def _worker_buffers():
    """This worker process's log memory for batches (:class:`quadformation.logstore.LogBuffers`),
    made on first use and reused by every batch it flies."""
    global _BUFFERS
    if _BUFFERS is None:
        from quadformation.logstore import LogBuffers

        _BUFFERS = LogBuffers()
    return _BUFFERS


def warm_up(base: str, overrides: Sequence[str] = ()) -> None:
    """Pay imports and numba compilation once per worker: fly 0.05 s of the base scenario.

    Also limits BLAS to one thread per worker: OpenBLAS's own threads, one per core, fight
    the other workers (on 2 busy cores an LQR design took 0.25 s instead of 0.04 s and the
    flight 1.6x longer).
    """
    import scipy.linalg  # noqa: F401 - load every BLAS before limiting them
    from threadpoolctl import threadpool_limits

    from quadformation.metrics import compute_metrics
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    threadpool_limits(limits=1)

    try:
        sc = load_scenario(base, list(overrides) + ["sim.duration=0.05", "sim.final_window=0.05"])
        compute_metrics(simulate(sc, progress=False))
        from quadformation.batch import batchable, simulate_batch

        if batchable(sc):  # compile the batched kernel too, once per worker, as a sweep's
            from quadformation.metrics import LOG_READ  # rows fly it (the log they read; a
            # sample that keeps its whole log compiles that variant when it first flies)
            simulate_batch([sc, sc], read=LOG_READ)
    except Exception:  # noqa: BLE001 - a base that cannot fly shows up in every row instead
        pass


def settle() -> None:
    """In a worker process the project started, after :func:`warm_up`: one last collection,
    then every object so far (the imports', numba's, the warm-up flight's, which live as long
    as the process) moved out of the cyclic garbage collector's reach (:func:`gc.freeze`).

    What it buys is the exit: the interpreter's teardown no longer walks those objects, so a
    warmed worker leaves in 0.06 s instead of 0.39 s, and a Dask LocalCluster closes in
    0.09 s instead of 0.73 s (its nannies wait for their workers to leave). Not for a Dask
    worker someone else started (``--scheduler``): it may live on to serve other clients.
    """
    gc.collect()
    gc.freeze()
