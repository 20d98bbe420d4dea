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

Work goes to any :class:`concurrent.futures.Executor` (a local process pool or Dask's); the
unit of work is a *list* of samples (:func:`run_samples`, :func:`batch_size` of them per
task), flown as worlds of one MuJoCo model where they share a structure. Finished rows go
to ``DIR/rows/`` as atomic Arrow IPC chunks as they complete; :func:`run_sweep` resumes from
them, and writes ``results.parquet``, ``results.csv``, ``summary.md`` and figures at the end.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import difflib
import json
import math
import os
import queue
import shlex
import signal
import threading
import time
import tomllib
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import tomli_w

from quadformation import resources
from quadformation.errors import OutputError, QuadformationError
from quadformation.files import write_atomic

#: Distributions accepted in ``[random]`` and their parameters (required, optional).
DISTRIBUTIONS = {"uniform": (("low", "high"), ()),
                 "normal": (("mean", "std"), ("low", "high")),
                 "choice": (("values",), ("weights",))}
TOP_KEYS = ("name", "description", "base", "seed", "batch", "set", "grid", "zip", "random",
            "success")
#: Largest automatic batch: beyond it one MuJoCo model of 4-drone worlds gains no more.
AUTO_BATCH_MAX = 32
#: Metric columns that describe the set-up, not the outcome (left out of quantiles/figures).
SETUP_METRICS = ("final_window_s", "sim_time_s", "wall_time_s", "realtime_factor", "radius_m",
                 "neighbour_distance_m", "n_followers")
#: Columns that depend on the machine's speed, not on the flight.
TIMING_COLUMNS = ("wall_time_s", "realtime_factor", "sample_wall_time_s")
STATUSES = ("completed", "diverged", "interrupted", "error")
#: Statuses that are final: a resumed sweep does not fly these samples again.
DONE_STATUSES = ("completed", "diverged", "error")
#: The bundled studies (the checkout's sweeps/, or the wheel's copy: quadformation.resources).
SWEEP_DIR = resources.sweep_dir()


class SweepError(QuadformationError, ValueError):
    """A sweep file is malformed, or an output folder does not fit the sweep."""


# --- the sweep file --------------------------------------------------------------

@dataclass(frozen=True)
class Distribution:
    """One random axis.

    Attributes
    ----------
    dist : "uniform" (on [low, high)), "normal" (mean, std; truncated to [low, high] when
        given, by inverse-CDF sampling: one uniform draw per value, never rejected, so the
        draw count and hence every other value is independent of the bounds) or "choice"
        (one of ``values``, with optional ``weights``).
    params : the distribution's parameters; numbers, or nested lists (arrays) that broadcast
        together, e.g. a mean per follower coordinate for ``formation.followers``.
    """

    dist: str
    params: dict = field(default_factory=dict)

    def draw(self, rng: np.random.Generator) -> Any:
        """One value (a float, a nested list of floats, or one of the choices)."""
        p = self.params
        if self.dist == "choice":
            values = p["values"]
            w = p.get("weights")
            prob = None if w is None else np.asarray(w, float) / np.sum(w)
            return values[int(rng.choice(len(values), p=prob))]
        if self.dist == "uniform":
            lo, hi = np.broadcast_arrays(np.asarray(p["low"], float), np.asarray(p["high"], float))
            value = lo + (hi - lo) * rng.random(lo.shape)
        else:
            from scipy.special import ndtr, ndtri

            mean, std, lo, hi = np.broadcast_arrays(
                np.asarray(p["mean"], float), np.asarray(p["std"], float),
                np.asarray(p.get("low", -np.inf), float), np.asarray(p.get("high", np.inf), float))
            a, b = ndtr((lo - mean) / std), ndtr((hi - mean) / std)
            u = rng.random(mean.shape)
            value = np.clip(mean + std * ndtri(a + (b - a) * u), lo, hi)
        return value.tolist() if value.ndim else float(value)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file.

    Attributes
    ----------
    name, description : as in the file (name defaults to the file's stem).
    base : the base scenario: a bundled name or an absolute path.
    seed : int >= 0, the root of every sample's random values and scenario seed.
    fixed : dotted key -> value set in every sample.
    grid, zip : dotted key -> list of values (zip lists have one length).
    random : dotted key -> :class:`Distribution`; ``samples`` draws of them per cell.
    samples : random draws per cell (1 without a ``[random]`` block).
    success : metric name -> upper bound for a completed sample to count as a success.
    source : the file read.
    batch : samples per MuJoCo model ("auto", or a whole number; 1 flies each sample alone).
        Batched samples fly with contacts off and the wrench path (recorded in every row's
        overrides, :data:`quadformation.batch.BATCH_SETTINGS`), each exactly as it would
        alone; ``contact_possible`` flags a sample in which a contact could have occurred.
    """

    name: str
    description: str
    base: str
    seed: int
    fixed: dict
    grid: dict
    zip: dict
    random: dict
    samples: int
    success: dict
    source: str
    batch: int | str = "auto"

    @property
    def batched(self) -> bool:
        """Samples fly as worlds of shared MuJoCo models (the default; ``batch = 1``: alone)."""
        return self.batch != 1

    @property
    def axes(self) -> list[str]:
        """Swept keys in column order: grid, zip, random."""
        return list(self.grid) + list(self.zip) + list(self.random)

    @property
    def n_samples(self) -> int:
        n_zip = len(next(iter(self.zip.values()))) if self.zip else 1
        return math.prod(len(v) for v in self.grid.values()) * n_zip * self.samples


@dataclass(frozen=True)
class Sample:
    """One flight of a sweep.

    Attributes
    ----------
    sample_id : index in the design, 0-based (grid cells outer, random draws inner).
    seed : the scenario's ``seed`` for this flight.
    values : swept key -> value.
    overrides : every ``KEY=VALUE`` applied to the base scenario, in order (fixed, swept,
        then ``seed=``): ``quadformation run BASE --set ...`` with these reruns the flight.
    """

    sample_id: int
    seed: int
    values: dict
    overrides: tuple



def toml_value(value: Any) -> str:
    """A value as one line of TOML value text that reads back equal (floats keep every
    digit), e.g. for ``--set KEY=VALUE``."""
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return tomli_w.dumps({"v": value}).strip()[len("v = "):]


def _check_key(src: str, table: str, key: Any) -> str:
    parts = key.split(".") if isinstance(key, str) else [""]
    if not all(p.strip() == p and p for p in parts) or key == "seed":
        raise SweepError(f"{src}: [{table}] key {key!r}: expected a dotted scenario key such as "
                         "\"formation.k_att\" (quote it in TOML; the seed is derived per "
                         "sample from the sweep's own seed)")
    return key


def _check_dist(src: str, key: str, spec: Any) -> Distribution:
    where = f"{src}: [random] {key!r}"
    if not isinstance(spec, dict) or "dist" not in spec:
        raise SweepError(f"{where}: expected a table such as {{dist = \"uniform\", low = 0.5, "
                         f"high = 1.5}}; accepted dist values: {', '.join(DISTRIBUTIONS)}")
    dist = spec["dist"]
    if dist not in DISTRIBUTIONS:
        raise SweepError(f"{where}: dist = {dist!r}{did_you_mean(dist, DISTRIBUTIONS)}; "
                         f"accepted values: {', '.join(DISTRIBUTIONS)}")
    required, optional = DISTRIBUTIONS[dist]
    params = {k: v for k, v in spec.items() if k != "dist"}
    missing = [k for k in required if k not in params]
    unknown = sorted(set(params) - set(required) - set(optional))
    if missing or unknown:
        raise SweepError(f"{where}: dist = {dist!r} takes {', '.join(required)}"
                         + (f" and optionally {', '.join(optional)}" if optional else "")
                         + (f"; missing {', '.join(missing)}" if missing else "")
                         + (f"; unknown {', '.join(unknown)}" if unknown else "")
                         + "".join(did_you_mean(u, required + optional) for u in unknown))
    if dist == "choice":
        values, weights = params["values"], params.get("weights")
        if not isinstance(values, list) or not values:
            raise SweepError(f"{where}: values must be a non-empty list")
        if weights is not None and (not isinstance(weights, list) or len(weights) != len(values)
                                    or not all(_is_number(w) and w >= 0 for w in weights)
                                    or sum(weights) <= 0):
            raise SweepError(f"{where}: weights must be {len(values)} numbers >= 0, not all 0")
        return Distribution(dist, params)
    arrays = {}
    for k, v in params.items():
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            a = None
        if a is None or a.dtype == object or not np.isfinite(a).all() and k in required:
            raise SweepError(f"{where}: {k} = {v!r}: expected a finite number or a nested list "
                             "of numbers")
        arrays[k] = a
    try:
        b = np.broadcast_arrays(*arrays.values())
    except ValueError:
        raise SweepError(f"{where}: the shapes of {', '.join(arrays)} do not broadcast "
                         "together") from None
    a = dict(zip(arrays, b))
    if dist == "uniform" and not (a["low"] < a["high"]).all():
        raise SweepError(f"{where}: needs low < high")
    if dist == "normal":
        if not (a["std"] > 0).all():
            raise SweepError(f"{where}: std must be > 0")
        lo = a.get("low", np.full_like(a["mean"], -np.inf))
        hi = a.get("high", np.full_like(a["mean"], np.inf))
        if not (lo < hi).all():
            raise SweepError(f"{where}: needs low < high")
    return Distribution(dist, params)


def did_you_mean(word: Any, accepted: Sequence[str]) -> str:
    """" (did you mean 'x'?)" for the accepted names closest to ``word`` (difflib), or ""."""
    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word, list(accepted), n=3, cutoff=0.6)
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(c) for c in close) + "?)"


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def sweep_from_dict(raw: dict, *, source: str = "<sweep>", default_name: str = "sweep",
                    root: Path | None = None) -> SweepSpec:
    """Validate a raw sweep mapping (as from TOML) into a :class:`SweepSpec`."""
    from quadformation.metrics import Metrics
    from quadformation.scenario import SCENARIO_DIR

    src = source
    unknown = sorted(set(raw) - set(TOP_KEYS))
    if unknown:
        hints = "".join(f"; {u!r}{did_you_mean(u, TOP_KEYS)}" for u in unknown
                        if did_you_mean(u, TOP_KEYS))
        raise SweepError(f"{src}: unknown key(s) or table(s) {', '.join(unknown)}{hints}; "
                         f"accepted: {', '.join(TOP_KEYS)}")
    name = raw.get("name", default_name)
    description = raw.get("description", "")
    if not isinstance(name, str) or not name or not isinstance(description, str):
        raise SweepError(f"{src}: name and description must be strings")
    base = raw.get("base")
    if not isinstance(base, str) or not base:
        bundled = ", ".join(sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")))
        raise SweepError(f"{src}: base = {base!r}: expected a scenario file path or a bundled "
                         f"name ({bundled})")
    if not (SCENARIO_DIR / f"{base}.toml").exists() or Path(base).suffix:
        path = Path(base) if Path(base).is_absolute() else (root or Path.cwd()) / base
        if not path.is_file():
            raise SweepError(f"{src}: base = {base!r}: no such scenario file ({path})")
        base = str(path.resolve())
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepError(f"{src}: seed = {seed!r}: expected a whole number >= 0")

    def table(key: str) -> dict:
        t = raw.get(key, {})
        if not isinstance(t, dict):
            raise SweepError(f"{src}: {key} must be a table ([{key}]), got {type(t).__name__}")
        return t

    fixed = {_check_key(src, "set", k): v for k, v in table("set").items()}
    grid, zipped = {}, {}
    for tname, out in (("grid", grid), ("zip", zipped)):
        for k, v in table(tname).items():
            _check_key(src, tname, k)
            if not isinstance(v, list) or not v:
                raise SweepError(f"{src}: [{tname}] {k!r} = {v!r}: expected a non-empty list "
                                 "of values")
            out[k] = v
    lengths = {len(v) for v in zipped.values()}
    if len(lengths) > 1:
        raise SweepError(f"{src}: [zip] lists must have one length; got "
                         + ", ".join(f"{k!r}: {len(v)}" for k, v in zipped.items()))
    rnd = dict(table("random"))
    samples = rnd.pop("samples", 1 if not rnd else None)
    random = {_check_key(src, "random", k): _check_dist(src, k, v) for k, v in rnd.items()}
    if samples is None:
        raise SweepError(f"{src}: [random] needs samples = N, the number of draws per grid cell")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SweepError(f"{src}: [random] samples = {samples!r}: expected a whole number >= 1 "
                         "(draws per grid cell)")
    seen: dict[str, str] = {}
    for tname, keys in (("set", fixed), ("grid", grid), ("zip", zipped), ("random", random)):
        for k in keys:
            if k in seen:
                raise SweepError(f"{src}: key {k!r} is in both [{seen[k]}] and [{tname}]")
            seen[k] = tname
    metric_names = [f.name for f in dataclasses.fields(Metrics) if f.name != "status"]
    success = table("success")
    for k, v in success.items():
        if k not in metric_names:
            raise SweepError(f"{src}: [success] {k!r}: not a metric"
                             f"{did_you_mean(k, metric_names)}; accepted: "
                             f"{', '.join(metric_names)}")
        if not _is_number(v):
            raise SweepError(f"{src}: [success] {k} = {v!r}: expected a number (upper bound)")
    batch = raw.get("batch", "auto")
    if batch != "auto" and (isinstance(batch, bool) or not isinstance(batch, int) or batch < 1):
        raise SweepError(f"{src}: batch = {batch!r}: expected \"auto\" or a whole number >= 1 "
                         "(samples per MuJoCo model; 1 flies each sample alone)")
    return SweepSpec(name=name, description=description, base=base, seed=seed, fixed=fixed,
                     grid=grid, zip=zipped, random=random, samples=samples, success=success,
                     source=src, batch=batch)


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file (a path, or the name of a bundled study in sweeps/)."""
    p = Path(path)
    if not p.exists() and (SWEEP_DIR / f"{path}.toml").exists():
        p = SWEEP_DIR / f"{path}.toml"
    if not p.is_file():
        bundled = resources.bundled_names("sweeps")
        raise SweepError(f"{path}: no such sweep file{did_you_mean(p.stem, bundled)} "
                         f"(bundled: {', '.join(bundled)})")
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{p}: not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise SweepError(f"{p}: not a UTF-8 text file") from None
    return sweep_from_dict(raw, source=str(p), default_name=p.stem, root=p.resolve().parent)


# --- samples -----------------------------------------------------------------------

def draw_seed_sequence(seed: int, draw: int) -> np.random.SeedSequence:
    """The SeedSequence of random draw ``draw``: ``SeedSequence(seed).spawn(n)[draw]`` for
    any n > draw, without spawning the others."""
    return np.random.SeedSequence(seed, spawn_key=(draw,))


def fixed_overrides(spec: SweepSpec) -> list[str]:
    """What every sample sets before its swept values: the batch settings when batched
    (first, so a key the file's [set] gives wins), then [set]."""
    from quadformation.batch import BATCH_SETTINGS

    batch = [f"{k}={toml_value(v)}" for k, v in BATCH_SETTINGS.items()] if spec.batched else []
    return batch + [f"{k}={toml_value(v)}" for k, v in spec.fixed.items()]


def batch_size(spec: SweepSpec, n_todo: int, workers: int) -> int:
    """Samples per task: the file's ``batch``, or with "auto" enough to fill
    :data:`AUTO_BATCH_MAX` while every worker still gets about four tasks."""
    if spec.batch != "auto":
        return int(spec.batch)
    return max(1, min(AUTO_BATCH_MAX, n_todo // max(1, 4 * workers)))


def generate_samples(spec: SweepSpec) -> list[Sample]:
    """Every sample of the design, in id order (grid cells, then zip positions, then draws).

    Draw ``j`` takes its random values from the first child of its SeedSequence and the
    scenario seed (a 32-bit int) from the second; both are the same in every cell.
    """
    draws = []
    for j in range(spec.samples):
        values_ss, seed_ss = draw_seed_sequence(spec.seed, j).spawn(2)
        rng = np.random.default_rng(values_ss)
        values = {k: d.draw(rng) for k, d in spec.random.items()}
        draws.append((int(seed_ss.generate_state(1, np.uint32)[0]), values))
    n_zip = len(next(iter(spec.zip.values()))) if spec.zip else 1
    fixed = fixed_overrides(spec)
    out = []
    for cell in product(*spec.grid.values()):
        for z in range(n_zip):
            for seed, rvalues in draws:
                values = dict(zip(spec.grid, cell))
                values.update({k: v[z] for k, v in spec.zip.items()})
                values.update(rvalues)
                overrides = tuple(fixed + [f"{k}={toml_value(v)}" for k, v in values.items()]
                                  + [f"seed={seed}"])
                out.append(Sample(sample_id=len(out), seed=seed, values=values,
                                  overrides=overrides))
    return out


# --- running samples (in the workers) ------------------------------------------------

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
        from quadformation.outputs import write_npz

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

        try:
            simulate_batch([sc for _, sc in members], buffers=_worker_buffers(),
                           consume=consume)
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

        if batchable(sc):  # compile the batched kernel too, once per worker
            simulate_batch([sc, sc])
    except Exception:  # noqa: BLE001 - a base that cannot fly shows up in every row instead
        pass


# --- executors -------------------------------------------------------------------------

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
    thread prints a traceback for each cancelled task); then :func:`warm_up`. (Dask's
    workers keep their own signal handling.)"""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    warm_up(base, overrides)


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
    return ExecutorHandle(ex, f"local process pool, {n} workers", n,
                          lambda: ex.shutdown(wait=False, cancel_futures=True))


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


def dask_executor(*, address: str | None = None, local_workers: int | None = None,
                  base: str, overrides: Sequence[str], processes: bool = True) -> ExecutorHandle:
    """Dask's executor on the scheduler at ``address``, or on a new ``LocalCluster``.

    Every worker present is warmed up once (:func:`warm_up`) before the first sample.
    """
    try:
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
            # loopback only; in-process workers (processes=False) talk over inproc://
            where_to = {"host": "127.0.0.1"} if processes else {}
            with _children_ignore_sigterm(processes):
                cluster = LocalCluster(n_workers=local_workers, threads_per_worker=1,
                                       processes=processes, dashboard_address=None,
                                       **where_to)
            client = Client(cluster)
            where = f"Dask LocalCluster, {local_workers} workers"
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        raise SweepError(f"cannot reach the Dask scheduler {address!r}: {exc}; start one with "
                         "`dask scheduler` and workers with `dask worker ADDRESS`") from None
    client.run(warm_up, base, tuple(overrides))
    n = len(client.scheduler_info()["workers"])

    def close():
        client.close()
        if cluster is not None:
            cluster.close()

    return ExecutorHandle(client.get_executor(), where, n, close)


# --- the results folder ------------------------------------------------------------------

def _column_type(values: list):
    import pyarrow as pa

    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(_is_number(v) or isinstance(v, float) for v in values):
        return pa.float64()
    return pa.string()


def _cell(value: Any, kind) -> Any:
    import pyarrow as pa

    if kind == pa.string() and not isinstance(value, str):
        return toml_value(value)
    return value


def row_schema(spec: SweepSpec, samples: Sequence[Sample]):
    """The results table's schema: ids, swept values, overrides, outcome, metrics, times."""
    import pyarrow as pa

    cols = [("sample_id", pa.int64()), ("seed", pa.int64())]
    cols += [(k, _column_type([s.values[k] for s in samples])) for k in spec.axes]
    cols += [("overrides", pa.string()), ("status", pa.string()), ("message", pa.string()),
             ("success", pa.bool_())]
    kinds = {"int": pa.int64(), "bool": pa.bool_(), "str": pa.string()}
    for name, typ in _metric_fields():
        cols.append((name, kinds.get(getattr(typ, "__name__", typ), pa.float64())))
    cols.append(("sample_wall_time_s", pa.float64()))
    return pa.schema(cols)


def _is_success(spec: SweepSpec, row: dict) -> bool:
    if row["status"] != "completed":
        return False
    return all(row.get(k) is not None and row[k] <= bound for k, bound in spec.success.items())


def make_row(spec: SweepSpec, sample: Sample, result: dict) -> dict:
    """The table row of a sample from its worker's result."""
    row = {"sample_id": sample.sample_id, "seed": sample.seed, **sample.values,
           "overrides": shlex.join(x for o in sample.overrides for x in ("--set", o))}
    row.update({k: v for k, v in result.items() if k != "sample_id"})
    row["success"] = _is_success(spec, row)
    return row


class ResultsDir:
    """The output folder of a sweep::

        sweep.toml          the sweep file as run (for --resume and sweep-plot)
        sweep.json          where it was read from, and its base scenario as resolved
        samples.jsonl       the design: one line per sample (id, seed, values, overrides)
        rows/NNNNNN.arrow   finished rows, Arrow IPC chunks, each written atomically
        logs/               sample-NNNNNN.npz per kept sample (--keep-logs)
        results.parquet / results.csv / summary.md / *.png   at the end
    """

    def __init__(self, path: Path, schema):
        self.path = Path(path)
        self.rows_dir = self.path / "rows"
        self.logs_dir = self.path / "logs"
        self.schema = schema
        self._next: int | None = None  # index of the next chunk

    def chunk_paths(self) -> list[Path]:
        """The finished chunks; a temporary one left by a killed write (hidden, named by
        :func:`quadformation.files.atomic_path`) is not one of them."""
        return sorted(p for p in self.rows_dir.glob("*.arrow") if not p.name.startswith("."))

    def write_chunk(self, rows: list[dict]) -> Path | None:
        """Write rows as one new chunk (atomically: temp file, then os.replace)."""
        import pyarrow as pa

        if not rows:
            return None
        if self._next is None:
            existing = self.chunk_paths()
            self._next = int(existing[-1].stem) + 1 if existing else 0
        index, self._next = self._next, self._next + 1
        cols = {f.name: [_cell(r.get(f.name), f.type) for r in rows] for f in self.schema}
        table = pa.table(cols, schema=self.schema)

        def write(tmp: Path):
            with pa.OSFile(str(tmp), "wb") as sink, pa.ipc.new_file(sink, self.schema) as w:
                w.write_table(table)
        return write_atomic(self.rows_dir / f"{index:06d}.arrow", write)

    def read_rows(self):
        """Every chunk's rows as one table (the last row of a sample wins)."""
        import pyarrow as pa

        tables = []
        for p in self.chunk_paths():
            with pa.memory_map(str(p)) as src:
                tables.append(pa.ipc.open_file(src).read_all().cast(self.schema))
        if not tables:
            return self.schema.empty_table()
        t = pa.concat_tables(tables)
        ids = t.column("sample_id").to_pylist()
        last = {sid: i for i, sid in enumerate(ids)}
        keep = sorted(last.values(), key=lambda i: ids[i])
        return t.take(keep)


def _write_manifest(path: Path, spec: SweepSpec, samples: Sequence[Sample]) -> None:
    lines = [json.dumps({"sample_id": s.sample_id, "seed": s.seed,
                         "overrides": list(s.overrides)}) for s in samples]
    write_atomic(path / "samples.jsonl",
                  lambda tmp: tmp.write_text("\n".join(lines) + "\n", encoding="utf-8"))


def _check_manifest(path: Path, samples: Sequence[Sample]) -> None:
    try:
        lines = (path / "samples.jsonl").read_text(encoding="utf-8").splitlines()
        old = [(d["sample_id"], d["seed"], tuple(d["overrides"])) for d in map(json.loads, lines)]
    except (OSError, ValueError, KeyError) as exc:
        raise SweepError(f"{path}/samples.jsonl: cannot read the design of the sweep to resume "
                         f"({exc}); start again with another --out") from None
    new = [(s.sample_id, s.seed, s.overrides) for s in samples]
    if old != new:
        raise SweepError(f"{path}: the sweep file's samples differ from those this folder was "
                         "started with (samples.jsonl); resume with the same file, or choose "
                         "another --out")


# --- the sweep ---------------------------------------------------------------------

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


def keep_log_ids(option: str | None, n_samples: int) -> set[int]:
    """Sample ids whose logs to keep: None -> none, "all" -> every one, "1,5,9" -> those."""
    if option is None:
        return set()
    if option == "all":
        return set(range(n_samples))
    try:
        ids = {int(x) for x in option.split(",") if x.strip()}
    except ValueError:
        raise SweepError(f"--keep-logs {option!r}: expected no value (every sample) or a comma "
                         "list of sample ids, e.g. 0,5,12") from None
    bad = sorted(i for i in ids if not 0 <= i < n_samples)
    if bad:
        raise SweepError(f"--keep-logs: sample ids {bad} are outside 0..{n_samples - 1}")
    return ids


def prepare_out_dir(spec: SweepSpec, samples: Sequence[Sample], out_dir: Path, *,
                    resume: bool) -> ResultsDir:
    """Create (or check, when resuming) a results folder for this sweep."""
    out_dir = Path(out_dir)
    rd = ResultsDir(out_dir, row_schema(spec, samples))
    started = (out_dir / "samples.jsonl").exists()
    if started and not resume:
        raise SweepError(f"{out_dir} already holds a sweep; pass --resume to continue it, or "
                         "choose another --out")
    try:
        rd.rows_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the sweep folder {out_dir}: {exc.strerror or exc}; "
                          "choose another with --out") from None
    if started:
        _check_manifest(out_dir, samples)
    return rd


def start_out_dir(spec: SweepSpec, samples: Sequence[Sample], rd: ResultsDir) -> None:
    """Write the design into a new results folder (once the executor is up, so that a
    scheduler that cannot be reached leaves no half-started sweep behind)."""
    out_dir = rd.path
    if not (out_dir / "samples.jsonl").exists():
        src = Path(spec.source)
        text = src.read_text(encoding="utf-8") if src.is_file() else tomli_w.dumps(
            {"base": spec.base})
        write_atomic(out_dir / "sweep.toml", lambda tmp: tmp.write_text(text, encoding="utf-8"))
        info = json.dumps({"source": spec.source, "base": spec.base}) + "\n"
        write_atomic(out_dir / "sweep.json", lambda tmp: tmp.write_text(info, encoding="utf-8"))
        _write_manifest(out_dir, spec, samples)


def run_sweep(spec: SweepSpec, out_dir: Path, handle_factory: Callable[[], ExecutorHandle], *,
              resume: bool = False, keep_logs: set[int] = frozenset(), progress: bool = True,
              flush_s: float = 1.0, figures: bool = True) -> SweepOutcome:
    """Fly every sample not yet done on the executor that ``handle_factory`` makes.

    Parameters
    ----------
    spec : the sweep.
    out_dir : the results folder.
    handle_factory : makes the :class:`ExecutorHandle` (called only if there is work).
    resume : continue a folder that holds part of this sweep.
    keep_logs : sample ids whose trajectory.npz to keep in ``out_dir/logs``.
    progress : show a progress bar (done, failed, time left) on stderr.
    flush_s : s; pending rows are written as a chunk at least this often.
    figures : write the figures at the end.

    A Ctrl-C stops submitting, waits for the flights under way, writes every finished row and
    the result files, and returns with ``interrupted`` set.
    """
    from tqdm import tqdm

    samples = generate_samples(spec)
    rd = prepare_out_dir(spec, samples, out_dir, resume=resume)
    done_table = rd.read_rows()
    status = dict(zip(done_table.column("sample_id").to_pylist(),
                      done_table.column("status").to_pylist()))
    todo = [s for s in samples if status.get(s.sample_id) not in DONE_STATUSES]
    n_skipped = len(samples) - len(todo)
    if keep_logs:
        rd.logs_dir.mkdir(exist_ok=True)
    interrupted = False
    description = "nothing to fly"
    failed = sum(1 for v in status.values() if v in DONE_STATUSES and v != "completed")
    lost: list[tuple[list[Sample], str]] = []
    if todo:
        handle = handle_factory()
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
            k = batch_size(spec, len(todo), handle.workers)
            for start in range(0, len(todo), k):
                group = todo[start:start + k]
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
    files = write_results(spec, rd, table, executor=description, figures=figures,
                          n_samples=len(samples))
    statuses = table.column("status").to_pylist()
    return SweepOutcome(out_dir=rd.path, n_samples=len(samples), n_done=len(statuses),
                        n_skipped=n_skipped,
                        n_failed=sum(s != "completed" for s in statuses),
                        interrupted=interrupted, executor=description, files=files,
                        lost=tuple((s.sample_id, msg) for b, msg in lost for s in b))


def write_results(spec: SweepSpec, rd: ResultsDir, table, *, executor: str = "",
                  figures: bool = True, tables: bool = True, n_samples: int | None = None
                  ) -> dict:
    """results.parquet and results.csv (unless not ``tables``), summary.md and the figures,
    each written atomically."""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    from quadformation import sweep_plots

    files = {}
    if tables:
        files["parquet"] = write_atomic(rd.path / "results.parquet",
                                         lambda tmp: pq.write_table(table, str(tmp)))
        files["csv"] = write_atomic(rd.path / "results.csv",
                                     lambda tmp: pacsv.write_csv(table, str(tmp)))
    text = summary_markdown(spec, table, executor=executor, n_samples=n_samples)
    files["summary"] = write_atomic(rd.path / "summary.md",
                                     lambda tmp: tmp.write_text(text, encoding="utf-8"))
    if figures:
        for name, fig in sweep_plots.sweep_figures(table, axes=spec.axes).items():
            files[name] = write_atomic(rd.path / f"{name}.png",
                                        lambda tmp, f=fig: f.savefig(tmp, format="png", dpi=110))
    return files


def outcome_metrics(table) -> list[str]:
    """Metric columns that measure an outcome (not the set-up or the machine's speed)."""
    import pyarrow.types as pat

    return [name for name, _ in _metric_fields() if name not in SETUP_METRICS
            and name in table.column_names
            and (pat.is_floating(table.schema.field(name).type)
                 or pat.is_integer(table.schema.field(name).type))]


def summary_markdown(spec: SweepSpec, table, *, executor: str = "",
                     n_samples: int | None = None) -> str:
    """summary.md: counts, success rate, quantiles of each metric (per controller where
    ``control.law`` is an axis)."""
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
    groups = [("all samples", rows)]
    if "control.law" in spec.axes:
        laws = list(dict.fromkeys(r["control.law"] for r in rows))
        groups += [(f"control.law = {law}", [r for r in rows if r["control.law"] == law])
                   for law in laws]
    qs = (0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0)
    for title, group in groups:
        ok = [r for r in group if r["status"] == "completed"]
        gs = sum(bool(r["success"]) for r in group)
        lines += [f"## {title}: {gs} of {len(group)} succeed "
                  f"({100 * gs / max(len(group), 1):.1f} %)", "",
                  f"Quantiles over the {len(ok)} completed samples:", "",
                  "| metric | min | 5 % | 25 % | median | 75 % | 95 % | max |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for m in outcome_metrics(table):
            vals = np.array([r[m] for r in ok if r[m] is not None and np.isfinite(r[m])], float)
            if vals.size == 0:
                lines.append(f"| {m} |" + " |" * len(qs))
                continue
            lines.append(f"| {m} | " + " | ".join(f"{q:.4g}" for q in np.quantile(vals, qs))
                         + " |")
        lines.append("")
    errors = [r for r in rows if r["status"] in ("error", "diverged")]
    if errors:
        lines += ["## Failed samples (first 20)", "", "| sample | status | message |",
                  "| --- | --- | --- |"]
        for r in errors[:20]:
            msg = (r["message"] or "").replace("|", "\\|").replace("\n", " ")
            lines.append(f"| {r['sample_id']} | {r['status']} | {msg[:300]} |")
        lines.append("")
    return "\n".join(lines)


def replot(out_dir: Path) -> dict:
    """Rewrite summary.md and the figures of a results folder from its table, flying nothing."""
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
    return write_results(spec, rd, table, tables=False, n_samples=len(samples))
