"""A sweep's design: the sweep file (:class:`SweepSpec`, :func:`load_sweep`) and its samples
(grid cells x zip positions x random draws, :func:`generate_samples`), each a set of
``--set`` overrides of the base scenario with its seed from the sweep's."""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from quadformation import resources
from quadformation.config.fields import toml_value
from quadformation.errors import QuadformationError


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
STATUSES = ("completed", "diverged", "collided", "interrupted", "error")
#: Statuses that are final: a resumed sweep does not fly these samples again.
DONE_STATUSES = ("completed", "diverged", "collided", "error")
#: The bundled studies (the checkout's sweeps/, or the wheel's copy: quadformation.resources).
SWEEP_DIR = resources.sweep_dir()


class SweepError(QuadformationError, ValueError):
    """A sweep file is malformed, or an output folder does not fit the sweep."""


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
            alpha, beta = (lo - mean) / std, (hi - mean) / std
            a, b = ndtr(alpha), ndtr(beta)
            u = rng.random(mean.shape)
            value = np.clip(mean + std * ndtri(a + (b - a) * u), lo, hi)
            # a window wholly above the mean, drawn as the mirror of one below it, in log
            # space: Phi rounds to 1 beyond about 8 std above the mean (every draw came
            # out at the window's top) and Phi(-x) to 0 beyond about 37 std
            above = alpha > 0
            if above.any():
                from scipy.special import log_ndtr, ndtri_exp

                with np.errstate(divide="ignore"):  # log(0) at u = 0: that end's own value
                    log_p = np.logaddexp(log_ndtr(-alpha) + np.log1p(-u),
                                         log_ndtr(-beta) + np.log(u))
                mirrored = np.clip(mean - std * ndtri_exp(log_p), lo, hi)
                value = np.where(above, mirrored, value)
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
    root : the sweep file's folder, which a relative vehicle path of ``vehicle`` (in
        [set], [grid] or [zip]) is taken from, as ``base`` is; the samples' overrides
        hold the absolute path, so every worker (a remote Dask one too) reads that file.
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
    root: str = ""  #: the folder a vehicle file's relative path is taken from ("": cwd)

    @property
    def batched(self) -> bool:
        """Samples fly as worlds of shared MuJoCo models (the default; ``batch = 1``: alone)."""
        return self.batch != 1

    @property
    def axes(self) -> list[str]:
        """Swept keys in column order: grid, zip, random."""
        return list(self.grid) + list(self.zip) + list(self.random)

    @property
    def crossed_axes(self) -> list[str]:
        """The axes that vary independently of each other, whose values make cells (a
        heatmap's candidates): each [grid] key, the first key of the [zip] block (its keys
        move together) and each [random] choice (a continuous draw has no cells)."""
        return (list(self.grid) + list(self.zip)[:1]
                + [k for k, d in self.random.items() if d.dist == "choice"])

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
    def numeric(v) -> bool:  # TOML numbers only: no string, no true/false taken as one
        if isinstance(v, list):
            return all(numeric(x) for x in v)
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    arrays = {}
    for k, v in params.items():
        try:
            a = np.asarray(v, dtype=float) if numeric(v) else None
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
        bundled = ", ".join(resources.bundled_names("scenarios"))
        raise SweepError(f"{src}: base = {base!r}: expected a scenario file path or a bundled "
                         f"name ({bundled})")
    if not (SCENARIO_DIR / f"{base}.toml").exists() or Path(base).suffix:
        path = Path(base) if Path(base).is_absolute() else (root or Path.cwd()) / base
        if not path.is_file():
            bundled = resources.bundled_names("scenarios")
            raise SweepError(f"{src}: base = {base!r}: no such scenario file ({path}; "
                             f"bundled: {', '.join(bundled)}){did_you_mean(base, bundled)}")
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
    metric_names = [f.name for f in dataclasses.fields(Metrics) if f.name != "status"
                    and f.name not in TIMING_COLUMNS]  # the machine's speed, not an outcome
    success = table("success")
    for k, v in success.items():
        if k in TIMING_COLUMNS:
            raise SweepError(f"{src}: [success] {k}: the flight's wall time is the machine's "
                             "speed, not an outcome; a sample's success must rerun the same "
                             "anywhere")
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
                     source=src, batch=batch, root=str((root or Path.cwd()).resolve()))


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


def draw_seed_sequence(seed: int, draw: int) -> np.random.SeedSequence:
    """The SeedSequence of random draw ``draw``: ``SeedSequence(seed).spawn(n)[draw]`` for
    any n > draw, without spawning the others."""
    return np.random.SeedSequence(seed, spawn_key=(draw,))


def in_file_terms(spec: SweepSpec, text: str) -> str:
    """A loader's error about a sample with each ``--set KEY`` named as the sweep file gave
    the key (``[set] KEY``, ``[grid] KEY``, ``[zip] KEY``, ``[random] KEY``;
    :func:`quadformation.config.loader.renamed_overrides`): a sweep's samples are ``--set``
    overrides, but its user wrote a file. The label of an error found after loading
    (``FILE with --set KEY, KEY, ...``: every key the sample sets) reads ``FILE with the
    sample's overrides`` (its row's ``overrides`` column)."""
    from quadformation.config.loader import relabel_overrides, renamed_overrides

    text = relabel_overrides(text, lambda keys: " with the sample's overrides")
    tables = {"set": spec.fixed, "grid": spec.grid, "zip": spec.zip, "random": spec.random}
    return renamed_overrides(text, {key: f"[{table}] " for table, keys in tables.items()
                                    for key in keys})


def override(spec: SweepSpec, key: str, value: Any) -> str:
    """A sample's ``KEY=VALUE`` of a sweep file's value: a vehicle file's relative path
    made absolute from the sweep file's folder (:attr:`SweepSpec.root`), as its base is."""
    if key == "vehicle" and isinstance(value, str) and value.endswith(".toml"):
        from quadformation.config.vehicle import vehicle_names

        if value not in vehicle_names() and not Path(value).is_absolute() and spec.root:
            value = str(Path(spec.root) / value)
    return f"{key}={toml_value(value)}"


def fixed_overrides(spec: SweepSpec) -> list[str]:
    """What every sample sets before its swept values: the batch settings when batched
    (first, so a key the file's [set] gives wins), then [set]."""
    from quadformation.batch import BATCH_SETTINGS

    batch = [f"{k}={toml_value(v)}" for k, v in BATCH_SETTINGS.items()] if spec.batched else []
    return batch + [override(spec, k, v) for k, v in spec.fixed.items()]


def batch_size(spec: SweepSpec, n_todo: int, workers: int) -> int:
    """Samples per task: the file's ``batch``, or with "auto" enough to fill
    :data:`AUTO_BATCH_MAX` while every worker still gets about four tasks."""
    if spec.batch != "auto":
        return int(spec.batch)
    return max(1, min(AUTO_BATCH_MAX, n_todo // max(1, 4 * workers)))


#: Smallest automatic batch at a sweep's tail (:func:`batch_sizes`).
AUTO_BATCH_TAIL = 4


def batch_sizes(spec: SweepSpec, n_todo: int, workers: int) -> list[int]:
    """The sizes of the tasks, in submission order, summing to ``n_todo``.

    A file's ``batch`` (or one worker): every task of that size (:func:`batch_size`), the
    last one what is left. "auto" on several workers: tasks of :func:`batch_size` while
    there is plenty left, then shrinking to a half worker's share of what remains (down to
    :data:`AUTO_BATCH_TAIL`), so that the workers run out of work together instead of one
    finishing a whole batch while the others wait (guided self-scheduling). The samples'
    results do not depend on their batch (each equals its own single run).
    """
    k = batch_size(spec, n_todo, workers)
    sizes, left = [], n_todo
    while left > 0:
        size = k
        if spec.batch == "auto" and workers > 1:
            size = min(k, max(AUTO_BATCH_TAIL, -(-left // (2 * workers))))
        size = min(size, left)
        sizes.append(size)
        left -= size
    return sizes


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
                overrides = tuple(fixed + [override(spec, k, v) for k, v in values.items()]
                                  + [f"seed={seed}"])
                out.append(Sample(sample_id=len(out), seed=seed, values=values,
                                  overrides=overrides))
    return out
