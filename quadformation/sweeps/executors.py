"""Where the work goes: a local process pool or Dask (a :class:`concurrent.futures.Executor`
behind :class:`ExecutorHandle`), each worker warmed up once; a cluster the project starts
listens on loopback only."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import os
import signal
import threading
from dataclasses import dataclass
from typing import Callable, Sequence


from quadformation.sweeps.spec import SweepError
from quadformation.sweeps.worker import settle, warm_up


@dataclass(frozen=True)
class ExecutorHandle:
    """An executor and how to close it (and what it is, for the summary)."""

    executor: cf.Executor
    description: str
    workers: int
    close: Callable[[], None]


def _pool_worker_start(base: str, overrides: Sequence[str]) -> None:
    """Initializer of a local pool's workers: ignore SIGINT and SIGTERM, so that Ctrl-C, or a
    SIGTERM sent to the whole process group (``timeout``, a batch scheduler), stops the sweep
    in the parent only, which keeps every finished row and collects the flights under way,
    instead of killing workers mid-flight (a pool whose worker dies breaks, and its manager
    thread prints a traceback for each cancelled task); then :func:`warm_up` and
    :func:`settle`. (Dask's workers keep their own signal handling.)"""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    warm_up(base, overrides)
    settle()


def local_executor(workers: int | None, *, base: str, overrides: Sequence[str]) -> ExecutorHandle:
    """A process pool with ``workers`` processes (default: every core)."""
    import multiprocessing

    n = workers or os.cpu_count() or 1
    # spawn, not fork: forking a parent that runs threads (pyarrow's, tqdm's) can deadlock
    ex = cf.ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                                initializer=_pool_worker_start,
                                initargs=(base, tuple(overrides)))
    # closing does not wait for the workers' exit (0.5 s of interpreter teardown): every
    # result is in by then, and they leave while the parent writes the tables
    return ExecutorHandle(ex, f"local process pool, {n} worker{'s' * (n != 1)}", n,
                          lambda: ex.shutdown(wait=False, cancel_futures=True))


#: Dask settings of a LocalCluster the project starts (``--dask-local``), which has no
#: dashboard: nothing reads the workers' statistical profiler (a stack sample every 10 ms),
#: a 0.5 s system monitor or a 20 ms event-loop health tick, so the profiler is off and the
#: other two slowed down. See :func:`local_cluster_config` for the rest.
LOCAL_CLUSTER_CONFIG = {"distributed.worker.profile.enabled": False,
                        "distributed.admin.system-monitor.interval": "5s",
                        "distributed.admin.tick.interval": "500ms"}
#: Set by Dask's nannies in the worker processes they start (and in their own process's
#: environment), left out of ours: glibc's trim threshold of 64 KiB, which hands freed
#: memory back to the system at once. A sweep worker frees a flight's log (megabytes) and
#: allocates the next one's, so with it every flight faults in fresh pages the kernel
#: zeroes: measured, +0.55 s of system time per worker in 100 one-world flights (6 % of its
#: CPU), none without it, as in the pool's.
TRIM_VARIABLE = "MALLOC_TRIM_THRESHOLD_"
#: Dask's scheduler setting of how many tasks a worker holds per thread, for a sweep whose
#: tasks are several flights each (batched worlds): one, the one it runs. Dask's default
#: (1.1, rounded up: one more held ready) hides part of the round trip to the scheduler
#: between two tasks, which one-world flights (0.13 s each) keep: measured, a worker's gaps
#: between flights 1.2 ms on average with it, 2.2 ms with 1.0. For tasks of
#: 0.3-2 s it puts a task on a busy worker while the other one runs out of work: measured,
#: the two workers of 200 batched x flights ended 0.18-0.24 s apart (of 8 s) with it, and
#: 0.004-0.09 s apart with 1.0, as with the local pool, whose idle worker takes the next.
SATURATION_KEY = "distributed.scheduler.worker-saturation"
LONG_TASK_SATURATION = 1.0


def local_cluster_config(batch: int | str = 1) -> dict:
    """:data:`LOCAL_CLUSTER_CONFIG` and the nannies' environment for their workers without
    :data:`TRIM_VARIABLE` (Dask's way to unset one: None; the rest of Dask's, one BLAS thread
    each, kept; a value in this process's environment still wins, as Dask has it); for a
    sweep's ``batch`` other than 1 (tasks of several flights), the scheduler's
    :data:`SATURATION_KEY` at :data:`LONG_TASK_SATURATION`. With these,
    ``memory_limit=0`` (no memory manager polling each worker every 100 ms: the local
    pool's workers have none either) and :func:`settle`, a sweep on a LocalCluster takes
    about the local pool's wall time (docs/performance.md)."""
    import dask

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    environ[TRIM_VARIABLE] = None
    long_tasks = {} if batch == 1 else {SATURATION_KEY: LONG_TASK_SATURATION}
    return {**LOCAL_CLUSTER_CONFIG, **long_tasks, "distributed.nanny.pre-spawn-environ": environ}


@contextlib.contextmanager
def _children_ignore_sigterm(processes: bool):
    """While a LocalCluster starts its worker processes: SIGTERM ignored, which they inherit,
    so that a SIGTERM to the whole process group (``timeout``, a batch scheduler) stops the
    sweep in the parent only, as with the local pool, instead of killing the workers under
    their nannies. The parent's own handler comes back at once."""
    if not processes or threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _environment_kept():
    """This process's environment as it was, after the block and again whenever the returned
    function is called: a LocalCluster's nannies run in this process and write their workers'
    ``distributed.nanny.pre-spawn-environ`` (one BLAS thread each) into its ``os.environ``
    before each spawn, which would otherwise stay there for whatever this process starts
    after the sweep (a notebook's next subprocess, a process pool)."""
    before = dict(os.environ)

    def restore():
        for key in [k for k in os.environ if k not in before]:
            del os.environ[key]
        for key, value in before.items():
            if os.environ.get(key) != value:
                os.environ[key] = value

    try:
        yield restore
    finally:
        restore()


def dask_executor(*, address: str | None = None, local_workers: int | None = None,
                  base: str, overrides: Sequence[str], processes: bool = True,
                  batch: int | str = 1) -> ExecutorHandle:
    """Dask's executor on the scheduler at ``address``, or on a new ``LocalCluster``.

    Every worker present is warmed up once (:func:`warm_up`) before the first sample; a
    LocalCluster's worker processes are settled too (:func:`settle`) and run with
    :func:`local_cluster_config` (of the sweep's ``batch``) and no memory manager. A
    scheduler at ``address`` keeps its own settings.
    """
    try:
        import dask
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise SweepError("Dask is not installed: pip install 'quadformation[dask]' (needed by "
                         "--scheduler and --dask-local)") from None
    cluster = None
    try:
        if address is not None:
            client = Client(address, timeout="10s")
            where = f"Dask scheduler {address}"
        else:
            # loopback only. In-process workers (processes=False) talk over inproc://, but
            # every scheduler and worker also serves HTTP (health, metrics; the dashboard
            # only with bokeh), which Dask binds to the comm's host, or to every interface
            # when there is none (inproc): so each is given 127.0.0.1, on a free port
            # (Dask's default 8787 is taken by any other cluster on the machine)
            where_to = {"host": "127.0.0.1"} if processes else {
                "worker_dashboard_address": "127.0.0.1:0"}
            # the nannies hand the settings to their workers as they start them
            with (_environment_kept() as restore_environment, _children_ignore_sigterm(processes),
                  dask.config.set(local_cluster_config(batch))):
                cluster = LocalCluster(n_workers=local_workers, threads_per_worker=1,
                                       processes=processes, dashboard_address=None,
                                       scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                       memory_limit=0, **where_to)
            client = Client(cluster)
            where = f"Dask LocalCluster, {local_workers} worker{'s' * (local_workers != 1)}"
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        raise SweepError(f"cannot reach the Dask scheduler {address!r}: {exc}; start one with "
                         "`dask scheduler` and workers with `dask worker ADDRESS`") from None
    client.run(warm_up, base, tuple(overrides))
    if cluster is not None and processes:  # worker processes of our own, not this one
        client.run(settle)
    n = len(client.scheduler_info()["workers"])

    def close():
        client.close()
        if cluster is not None:
            cluster.close()
            restore_environment()  # a nanny that restarted its worker wrote it again

    return ExecutorHandle(client.get_executor(), where, n, close)


def in_process_executor() -> ExecutorHandle:
    """One worker thread in this process, for samples that need what only this process
    holds: a law registered at run time (:func:`quadformation.laws.register`), a policy in
    memory. No warm-up: the first sample loads numba's cache."""
    pool = cf.ThreadPoolExecutor(1)
    return ExecutorHandle(pool, "in-process thread", 1, pool.shutdown)
