"""The one module that writes a run's files: logs, resolved scenario, metrics, figures, video.

Layout of an output folder (default :func:`default_run_dir`: ``renders/<scenario>/``, or
``renders/<scenario>--<key>=<value>.../`` for a run with ``--set`` or ``--duration``)::

    trajectory.npz     time-major arrays (T, N, ...) of every drone, names and units
    trajectory.csv     the same, one row per (time, drone), for spreadsheets
    scenario.toml      the resolved scenario: every default written out, re-runnable
    metrics.json       Metrics, plus status and message
    trajectories.png   3-D, x-y, y-z, x-z views (paper Figs. 6-12)
    distances.png      distances to the leader and between followers, with R and d, and
                       each follower's height against the leader's plane
    inputs.png         rotor speeds and tilt
    disturbances.png   wind, measurement error, motor lag (when any of them is on)
                       (the figures are .svg or .pdf instead with ``--figure-format``)
    <scenario>.mp4     the video (when rendering is on)
    log/               the log streamed while flying: removed once trajectory.npz is
                       written; kept instead of trajectory.npz and .csv for a run of more
                       than NPZ_MAX_BYTES of arrays (SimResult.load maps it from disk)

Every file is written under a temporary name in the same folder and renamed into place
(:func:`atomic_path`), so an interrupted or killed run leaves the previous complete file
or the new one, never a truncated one (docs/reliability.md).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomli_w

from quadformation.errors import OutputError
from quadformation.layout import INPUT_NAMES, STATE_NAMES, STATE_UNITS
from quadformation.metrics import Metrics
from quadformation.files import atomic_path, prepare_dir, write_atomic
from quadformation.results import STREAMED, SimResult, jsonable, write_npz, write_scenario
from quadformation.scenario import LOG_BUDGET_BYTES


#: Rows (time x drone) of trajectory.csv formatted at once: the file is written piece by
#: piece, so its memory does not grow with the run (about 28 MB of table).
CSV_CHUNK_ROWS = 1 << 16
#: Largest run, bytes of arrays, whose trajectory ``quadformation run`` writes as
#: trajectory.npz (and trajectory.csv): the memory budget of a log, as np.load reads an
#: npz back whole. A larger streamed run keeps its log folder instead
#: (:func:`write_run` with ``log_dir``), which SimResult.load maps from disk.
NPZ_MAX_BYTES = LOG_BUDGET_BYTES


@dataclass
class Written:
    """Paths written for a run, by kind; errors, and notes on what was left out and why."""

    files: dict[str, Path] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)
    notes: dict[str, str] = field(default_factory=dict)


def _csv_columns() -> list[str]:
    return (["t_s", "drone"] + [f"{n}_{u.replace('/', 'per')}" for n, u in
                                zip(STATE_NAMES, STATE_UNITS)]
            + [f"ref_{n}" for n in STATE_NAMES]
            + [f"{n}" for n in INPUT_NAMES]
            + [f"thrust{k}_N" for k in range(1, 5)]
            + [f"rotor_speed{k}_radps" for k in range(1, 5)]
            + [f"saturated{k}" for k in range(1, 5)])


def _csv_table(res: SimResult, rows: slice) -> np.ndarray:
    """The CSV's rows of time rows ``rows``: one per (time, drone)."""
    t = res.t[rows]
    T, N = len(t), res.n_drones
    parts = (res.state, res.ref, res.u, res.thrust, res.rotor_speed)
    return np.concatenate(
        [np.repeat(t, N)[:, None], np.tile(np.arange(N), T)[:, None],
         *(a[rows].reshape(T * N, -1) for a in parts),
         res.saturated[rows].reshape(T * N, -1).astype(float)], axis=1)


def write_csv(res: SimResult, path: Path) -> Path:
    """trajectory.csv: one row per (time, drone), formatted :data:`CSV_CHUNK_ROWS` rows at
    a time (the same text as all at once)."""
    cols = _csv_columns()
    fmt = ["%.4f", "%d"] + ["%.7g"] * (len(cols) - 6) + ["%d"] * 4
    T, N = len(res.t), res.n_drones
    step = max(1, CSV_CHUNK_ROWS // max(N, 1))

    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            for k in range(0, max(T, 1), step):
                np.savetxt(fh, _csv_table(res, slice(k, k + step)), delimiter=",",
                           header=",".join(cols) if k == 0 else "", comments="", fmt=fmt)

    return write_atomic(path, write)


def trajectory_bytes(res: SimResult) -> int:
    """Bytes of a run's arrays (what trajectory.npz holds and np.load reads back)."""
    return sum(a.nbytes for a in res.arrays().values())


def write_metrics(res: SimResult, metrics: Metrics, path: Path) -> Path:
    data = metrics.as_dict()
    data["message"] = res.message
    data["scenario"] = res.scenario.name
    text = json.dumps(jsonable(data), indent=2) + "\n"
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


RUN_FILES = ("scenario.toml", "metrics.json", "trajectory.npz", "trajectory.csv",
             f"{STREAMED}/progress.json")


#: The figures a run writes, each as one of plots.FIGURE_FORMATS.
RUN_FIGURES = ("trajectories", "distances", "inputs", "disturbances")


def run_files(out_dir: Path) -> list[Path]:
    """The files of a run's layout (above) that ``out_dir`` holds: trajectory, scenario,
    metrics, every figure in every format, and the video its scenario.toml names."""
    import tomllib

    from quadformation.plots import FIGURE_FORMATS

    out_dir = Path(out_dir)
    names = ["trajectory.npz", "trajectory.csv", "scenario.toml", "metrics.json"]
    names += [f"{fig}.{fmt}" for fig in RUN_FIGURES for fmt in FIGURE_FORMATS]
    try:
        scenario = tomllib.loads((out_dir / "scenario.toml").read_text(encoding="utf-8"))
        if isinstance(scenario.get("name"), str) and "/" not in scenario["name"]:
            names.append(f"{scenario['name']}.mp4")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        pass
    return [out_dir / name for name in names if (out_dir / name).is_file()]


#: Characters a default output folder's name keeps from a ``--set`` override; any other
#: (a slash, a space, brackets, quotes) becomes "_", and the name then ends in a short hash
#: of the overrides as given, so two different override lists never share a folder.
_NAME_CHARS = re.compile(r"[^A-Za-z0-9._=+,-]+")
#: Longest default folder name, characters (file systems allow 255 bytes); a longer one is
#: cut and ends in the hash too.
RUN_DIR_MAX_CHARS = 120


def default_run_dir(name: str, overrides: list[str] = (), *,
                    duration: float | None = None, root: str | Path = "renders") -> Path:
    """The folder ``quadformation run`` writes into without ``--out`` or ``[output] dir``.

    ``root/<name>`` for the scenario as its file declares it; each ``--set KEY=VALUE`` (in
    the order given) and ``--duration S`` add ``--KEY=VALUE`` to the name, e.g.
    ``renders/x--control.law=lqr`` or ``renders/x--formation.k_att=2--duration=20``: runs of
    different resolved scenarios land in different folders, and :func:`check_overwrite`
    still refuses a folder of another scenario (e.g. the file was edited since).

    Parameters
    ----------
    name : the scenario's name (``name=`` among the overrides is the name, not a suffix).
    overrides : the ``--set`` strings, ``KEY=VALUE``.
    duration : s, ``--duration``.
    """
    parts = []
    for item in overrides:
        key, _, value = item.partition("=")
        if key.strip() != "name":
            parts.append(f"{key.strip()}={value.strip()}")
    if duration is not None:
        parts.append(f"duration={duration:g}")
    given = "--".join([name, *parts])
    shown = _NAME_CHARS.sub("_", given)
    if shown != given or len(shown) > RUN_DIR_MAX_CHARS:
        digest = hashlib.sha1(given.encode("utf-8")).hexdigest()[:8]
        shown = f"{shown[:RUN_DIR_MAX_CHARS - 9]}-{digest}"
    return Path(root) / shown


def check_overwrite(out_dir: Path, sc, *, force: bool = False) -> list[Path]:
    """Refuse to write into a folder that holds another scenario's run.

    A folder whose ``scenario.toml`` (and, for a flight killed while streaming its log,
    ``log/scenario.toml``) is this resolved scenario may be overwritten (a re-run gives the
    same flight); a folder with a different one, or with run files and no readable
    ``scenario.toml``, raises OutputError unless ``force``.

    Returns
    -------
    With ``force`` over such a folder, the other run's files (:func:`run_files`): what
    the new run does not write again is to go (:func:`remove_stale`), so that its video,
    a figure of another format or of its disturbances is not taken for the new run's.
    Otherwise [].
    """
    import tomllib

    out_dir = Path(out_dir)
    if (out_dir / "samples.jsonl").exists():  # a sweep's folder: its files are not a run's
        raise OutputError(f"output folder {out_dir} holds a sweep (samples.jsonl); a run's "
                          "files would mix with its table and figures: choose another folder "
                          "with --out DIR")
    if not any((out_dir / name).exists() for name in RUN_FILES):
        return []
    mine = tomllib.loads(tomli_w.dumps(sc.resolved()))
    differ, seen = [], False
    for toml in (out_dir / "scenario.toml", out_dir / STREAMED / "scenario.toml"):
        if not toml.exists():
            continue
        seen = True
        try:
            differ += _differences(mine, tomllib.loads(toml.read_text(encoding="utf-8")))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            differ.append(f"(unreadable {toml.relative_to(out_dir)})")
    if not seen:
        differ = ["(no readable scenario.toml)"]
    differ = list(dict.fromkeys(differ))
    if differ and force:
        return run_files(out_dir)
    if differ:
        shown = ", ".join(differ[:5]) + (f" and {len(differ) - 5} more" if len(differ) > 5
                                         else "")
        raise OutputError(f"output folder {out_dir} holds the results of a different scenario "
                          f"(differs in {shown}); choose another folder with --out DIR, or "
                          "overwrite it with --force")
    return []


def remove_stale(stale: list[Path], written) -> list[Path]:
    """Remove the files of ``stale`` (:func:`check_overwrite`) that are not among the paths
    ``written`` by the new run; returns those removed."""
    kept = {Path(p).resolve() for p in written if p is not None}
    removed = []
    for path in stale:
        if path.resolve() not in kept:
            try:
                path.unlink()
                removed.append(path)
            except FileNotFoundError:
                pass
    return removed


def _differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested mappings."""
    out = []
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key), b.get(key)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _differences(va, vb, f"{prefix}{key}.")
        elif va != vb and not (isinstance(va, float) and isinstance(vb, float)
                               and math.isnan(va) and math.isnan(vb)):
            out.append(f"{prefix}{key}")
    return out


def write_run(res: SimResult, metrics: Metrics, out_dir: Path, *, csv: bool = True,
              figures: bool = True, figure_format: str = "png",
              log_dir: Path | None = None) -> Written:
    """Write logs, scenario, metrics and figures (as ``figure_format``: png, svg or pdf).
    Each file is attempted even if another fails, so a problem with one (e.g. a figure)
    never loses the others.

    ``log_dir``: the streamed log ``res`` was flown into. When its arrays exceed
    :data:`NPZ_MAX_BYTES` the log stays the run's trajectory (its memory-mapped ``.npy``
    files, which SimResult.load reads) and neither trajectory.npz nor trajectory.csv is
    written: both would need the disk again, and the npz the memory to load it; the
    ``notes`` say so. The figures of a long run draw a thinned view
    (:data:`quadformation.plots.PLOT_MAX_SAMPLES`)."""
    w = Written()
    try:
        prepare_dir(out_dir)
    except OutputError as exc:
        w.errors["folder"] = str(exc)
        return w
    size = trajectory_bytes(res)
    keep_log = log_dir is not None and size > NPZ_MAX_BYTES
    jobs = [("scenario", lambda: write_scenario(res.scenario, out_dir / "scenario.toml",
                                                    law=res.law)),
            ("metrics", lambda: write_metrics(res, metrics, out_dir / "metrics.json"))]
    if keep_log:
        jobs.append(("log", lambda: keep_streamed_log(res, Path(log_dir))))
        w.notes["npz"] = (f"trajectory.npz not written: the run's {size / 2**30:.1f} GiB of "
                          f"arrays (over {NPZ_MAX_BYTES / 2**30:.0f} GiB) stay in "
                          f"{Path(log_dir).name}/ as .npy files, which SimResult.load "
                          "maps from disk instead of reading them into memory")
        if csv:
            w.notes["csv"] = ("trajectory.csv not written either: its text would be larger "
                              "still (quadformation.outputs.write_csv writes a slice of a "
                              "loaded run)")
    else:
        jobs.insert(0, ("npz", lambda: write_npz(res, out_dir / "trajectory.npz")))
        if csv:
            jobs.append(("csv", lambda: write_csv(res, out_dir / "trajectory.csv")))
    if figures:
        from quadformation import plots

        fmt = plots.figure_format(figure_format)
        # distances.png marks when the formation converged (the metric's own value)
        distances = functools.partial(plots.plot_distances,
                                      convergence_time_s=getattr(metrics, "convergence_time_s",
                                                                 None))
        figures_of_run = list(zip(RUN_FIGURES, (plots.plot_trajectories, distances,
                                                plots.plot_inputs, plots.plot_disturbances)))
        if not plots.has_disturbances(res):
            figures_of_run.pop()
        for kind, plot in figures_of_run:
            jobs.append((kind, lambda plot=plot, kind=kind: write_atomic(
                out_dir / f"{kind}.{fmt}", lambda tmp: plot(res, tmp, fmt=fmt))))
    for kind, job in jobs:
        try:
            w.files[kind] = job()
        except Exception as exc:  # noqa: BLE001 - report and keep writing the rest
            w.errors[kind] = f"{type(exc).__name__}: {exc}"
    return w


def keep_streamed_log(res: SimResult, log_dir: Path) -> Path:
    """Keep a streamed log as the run's trajectory: its progress mark gains the flight's
    wall time (the one fact of a result the log did not hold). Returns the log's folder."""
    from quadformation import logstore

    mark = log_dir / logstore.PROGRESS
    progress = json.loads(mark.read_text(encoding="utf-8"))
    rows, dt = progress.pop("rows"), progress.pop("dt")
    status, message = progress.pop("status"), progress.pop("message", "")
    if rows != len(res.t) or status != res.status:
        raise OutputError(f"{mark}: holds {rows} rows ({status}), not this run's "
                          f"{len(res.t)} ({res.status})")
    progress["wall_time_s"] = float(res.wall_time_s)
    logstore.mark(log_dir, rows=rows, dt=dt, status=status, message=message, meta=progress)
    return log_dir


def write_video(res: SimResult, scene, path: Path, *, progress: bool = False):
    """Render the run's logged motion to an MP4 (off-screen, its own MjData: the physics
    that produced ``res`` is not touched) with the scenario's ``[video]`` options, which
    are the renderer's own :class:`render.VideoOptions`. Returns render.VideoInfo."""
    from quadformation.layout import POS
    from quadformation.render import annotation_for, render_video

    annotation = annotation_for(res.scenario, status=res.status, message=res.message,
                                names=res.drone_names, leader_ref=res.leader_reference[:, POS],
                                wind=res.wind, state=res.state)
    path = Path(path)
    prepare_dir(path.parent, flag="--video")
    with atomic_path(path) as tmp:
        info = render_video(scene, res.t, res.qpos, tmp, options=res.scenario.video,
                            annotation=annotation, progress=progress)
    return dataclasses.replace(info, path=path)
