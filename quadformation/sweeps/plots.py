"""Figures of a sweep, computed from its results table alone (so any study re-plots without
flying). Each function returns a matplotlib :class:`~matplotlib.figure.Figure` (no pyplot).

Scales follow the data: a metric axis (and the heatmap's colour scale) is logarithmic only
when every value is positive and they span at least :data:`LOG_MIN_RATIO`; a metric whose
values agree to a few parts in 1e5 is drawn on an axis at least :data:`MIN_RELATIVE_SPAN` of
its size wide, so rounding-level differences do not look like gaps; tick labels carry the
full number (no offset label to collide with a title).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.ticker import ScalarFormatter

#: Metrics drawn against the axes, with their axis labels (value scale, unit).
KEY_METRICS = {"formation_radius_error_m": ("formation radius error", 100.0, "cm"),
               "max_tilt_deg": ("max tilt", 1.0, "deg"),
               "leader_tracking_rmse_m": ("leader tracking RMSE", 100.0, "cm"),
               "min_separation_m": ("min separation", 1.0, "m")}
GROUP_KEY = "control.law"
#: A metric axis is logarithmic only if its positive values span at least this ratio.
LOG_MIN_RATIO = 20.0
#: A linear metric axis spans at least this fraction of its largest |value| (a metric
#: equal in every sample to 7e-5 cm is drawn flat, not as a gap).
MIN_RELATIVE_SPAN = 0.1
#: Resolution of the PNG files, dots per inch.
DPI = 110


def use_log_scale(values) -> bool:
    """True when ``values`` (finite ones) are all positive and span >= LOG_MIN_RATIO."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return bool(v.size and v.min() > 0 and v.max() / v.min() >= LOG_MIN_RATIO)


def linear_limits(values, *, pad: float = 0.05) -> tuple[float, float] | None:
    """Limits of a linear axis over ``values``: their range plus ``pad`` of it each side,
    and at least MIN_RELATIVE_SPAN of the largest |value| wide (None: no finite values)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    lo, hi = float(v.min()), float(v.max())
    span = max((hi - lo) * (1 + 2 * pad), MIN_RELATIVE_SPAN * max(abs(lo), abs(hi)))
    if span == 0:
        span = 1.0
    mid = 0.5 * (lo + hi)
    return mid - span / 2, mid + span / 2


def _plain_ticks(axis) -> None:
    """Full numbers on the ticks: no offset label beside the axis, and no exponent label
    for values from 1e-4 to 1e6; beyond (a metric of 6e-16 cm, numerically zero) one
    exponent label, not ticks twenty digits long."""
    fmt = ScalarFormatter(useOffset=False)
    fmt.set_powerlimits((-4, 6))
    axis.set_major_formatter(fmt)


def _metric_axis(ax, values) -> None:
    """The y scale and limits of a metric panel from its values (module docstring)."""
    if use_log_scale(values):
        ax.set_yscale("log")
        return
    lim = linear_limits(values)
    if lim is not None:
        ax.set_ylim(*lim)
    _plain_ticks(ax.yaxis)


def _columns(table) -> dict[str, list]:
    return table.to_pydict() if hasattr(table, "to_pydict") else dict(table)


def _numeric(values: list) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _groups(cols: dict, axes: list[str]) -> list[tuple[str, np.ndarray]]:
    """(label, row mask) per value of control.law when it is an axis, else one group."""
    n = len(cols["sample_id"])
    if GROUP_KEY in axes and GROUP_KEY in cols:
        vals = cols[GROUP_KEY]
        return [(f"{v}", np.array([x == v for x in vals], bool)) for v in dict.fromkeys(vals)]
    return [("", np.ones(n, bool))]


def _metric(cols: dict, name: str) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in cols[name]], float)


def distributions(table, *, axes: list[str]) -> Figure:
    """Histograms of the key metrics over the completed samples (per controller)."""
    cols = _columns(table)
    done = np.array([s == "completed" for s in cols["status"]], bool)
    names = [m for m in KEY_METRICS if m in cols]
    fig = Figure(figsize=(4.0 * len(names), 3.4), layout="constrained")
    axs = fig.subplots(1, len(names), squeeze=False)[0]
    for ax, m in zip(axs, names):
        label, scale, unit = KEY_METRICS[m]
        vals = _metric(cols, m) * scale
        finite = vals[done & np.isfinite(vals)]
        lim = linear_limits(finite, pad=0.0)
        bins = np.linspace(*lim, 31) if lim is not None else 10
        if lim is not None:
            ax.set_xlim(*linear_limits(finite))
        _plain_ticks(ax.xaxis)
        for glabel, mask in _groups(cols, axes):
            v = vals[mask & done & np.isfinite(vals)]
            if v.size:
                ax.hist(v, bins=bins, alpha=0.6, label=glabel or None)
        ax.set_xlabel(f"{label} ({unit})")
        ax.set_ylabel("samples")
        if any(g for g, _ in _groups(cols, axes)):
            ax.legend(fontsize=8)
    fig.suptitle(f"metric distributions, {int(done.sum())} of {len(done)} samples completed")
    return fig


def metric_vs_axis(table, axis: str, *, axes: list[str]) -> Figure:
    """Success rate and key metrics (median and every sample) against one numeric axis."""
    cols = _columns(table)
    x = np.array(cols[axis], float)
    done = np.array([s == "completed" for s in cols["status"]], bool)
    success = np.array(cols["success"], bool)
    names = [m for m in KEY_METRICS if m in cols]
    fig = Figure(figsize=(3.6 * (1 + len(names)), 3.4), layout="constrained")
    axs = fig.subplots(1, 1 + len(names), squeeze=False)[0]
    drawn: dict[str, list] = {m: [] for m in names}
    for glabel, mask in _groups(cols, axes):
        xs = np.unique(x[mask])
        rate = [success[mask & (x == v)].mean() * 100 for v in xs]
        axs[0].plot(xs, rate, "o-", label=glabel or None)
        for ax, m in zip(axs[1:], names):
            _, scale, _ = KEY_METRICS[m]
            vals = _metric(cols, m) * scale
            ok = mask & done & np.isfinite(vals)
            line = ax.plot(x[ok], vals[ok], ".", alpha=0.3)[0]
            med = [np.median(vals[ok & (x == v)]) if (ok & (x == v)).any() else np.nan for v in xs]
            ax.plot(xs, med, "o-", color=line.get_color(), label=glabel or None)
            drawn[m] += list(vals[ok])
    axs[0].set_ylabel("success (%)")
    axs[0].set_ylim(-5, 105)
    for ax, m in zip(axs[1:], names):
        label, _, unit = KEY_METRICS[m]
        ax.set_ylabel(f"{label} ({unit}), completed")
        _metric_axis(ax, drawn[m])
    for ax in axs:
        ax.set_xlabel(axis)
        if ax.get_xscale() == "linear":
            _plain_ticks(ax.xaxis)
        ax.grid(alpha=0.3)
        if any(g for g, _ in _groups(cols, axes)):
            ax.legend(fontsize=8)
    fig.suptitle(f"outcome against {axis} (dots: samples; lines: success rate, median)")
    return fig


def heatmap(table, x_axis: str, y_axis: str, *, metric: str = "formation_radius_error_m"
            ) -> Figure:
    """Success rate and the median of ``metric`` over the cells of two axes."""
    cols = _columns(table)
    xv, yv = cols[x_axis], cols[y_axis]
    xs, ys = list(dict.fromkeys(sorted(set(xv), key=_sort_key))), \
        list(dict.fromkeys(sorted(set(yv), key=_sort_key)))
    success = np.array(cols["success"], bool)
    done = np.array([s == "completed" for s in cols["status"]], bool)
    label, scale, unit = KEY_METRICS.get(metric, (metric, 1.0, ""))
    vals = _metric(cols, metric) * scale
    rate = np.full((len(ys), len(xs)), np.nan)
    med = np.full((len(ys), len(xs)), np.nan)
    xi = np.array([xs.index(v) for v in xv])
    yi = np.array([ys.index(v) for v in yv])
    for i in range(len(ys)):
        for j in range(len(xs)):
            cell = (yi == i) & (xi == j)
            if cell.any():
                rate[i, j] = success[cell].mean() * 100
                ok = cell & done & np.isfinite(vals)
                if ok.any():
                    med[i, j] = np.median(vals[ok])
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    a0, a1 = fig.subplots(1, 2)
    im0 = a0.imshow(rate, origin="lower", cmap="RdYlGn", vmin=0, vmax=100, aspect="auto")
    fig.colorbar(im0, ax=a0, label="success (%)")
    norm = cell_norm(med)
    im1 = a1.imshow(np.ma.masked_invalid(med), origin="lower", cmap="viridis", aspect="auto",
                    norm=norm)
    bar = fig.colorbar(im1, ax=a1, label=f"median {label} ({unit}), completed")
    if not isinstance(norm, LogNorm):
        _plain_ticks(bar.ax.yaxis)
    with np.errstate(invalid="ignore"):
        shade = np.asarray(norm(np.ma.masked_invalid(med)).filled(np.nan), float)
    dark = {id(a0): np.zeros_like(rate, bool),
            id(a1): shade < 0.4}  # viridis is dark at the bottom
    for ax, data, fmt in ((a0, rate, "{:.0f}"), (a1, med, "{:.2g}")):
        ax.set_xticks(range(len(xs)), [f"{v:g}" if isinstance(v, float) else str(v) for v in xs],
                      rotation=45)
        ax.set_yticks(range(len(ys)), [f"{v:g}" if isinstance(v, float) else str(v) for v in ys])
        ax.set_xlabel(x_axis)
        ax.set_ylabel(y_axis)
        for i in range(len(ys)):
            for j in range(len(xs)):
                if np.isfinite(data[i, j]):
                    ax.text(j, i, fmt.format(data[i, j]), ha="center", va="center", fontsize=7,
                            color="white" if dark[id(ax)][i, j] else "black")
    a0.set_title("success rate")
    a1.set_title(f"median {label}")
    return fig


def cell_norm(values) -> Normalize:
    """The heatmap's colour scale over its cells' values, in their own unit: logarithmic
    when :func:`use_log_scale` says so, else linear over :func:`linear_limits`."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if use_log_scale(v):
        return LogNorm(vmin=float(v.min()), vmax=float(v.max()))
    lim = linear_limits(v, pad=0.0)
    return Normalize(*(lim if lim is not None else (0.0, 1.0)))


def _sort_key(v):
    return (0, v, "") if isinstance(v, (int, float)) and not isinstance(v, bool) else (1, 0, str(v))


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]+", "_", name)


def sweep_figures(table, *, axes: list[str], crossed: list[str] | None = None
                  ) -> dict[str, Figure]:
    """Every figure for a results table: name (file stem) -> Figure.

    ``distributions``; ``vs_<axis>`` for each numeric axis with more than one value (per
    controller where ``control.law`` is an axis); ``heatmap_<a>_<b>`` over the first two axes
    with 2 to 40 distinct values each among ``crossed`` (axes that vary independently:
    :attr:`SweepSpec.crossed_axes`; None: every axis).
    """
    cols = _columns(table)
    if not cols.get("sample_id"):
        return {}
    figs = {"distributions": distributions(table, axes=axes)}
    varied = [a for a in axes if a in cols and len(set(map(str, cols[a]))) > 1]
    for a in varied:
        if _numeric(cols[a]):
            figs[f"vs_{_safe(a)}"] = metric_vs_axis(table, a, axes=axes)
    cells = [a for a in varied if (crossed is None or a in crossed)
             and len(set(map(str, cols[a]))) <= 40
             and all(isinstance(v, (int, float, str)) for v in cols[a])]
    if len(cells) >= 2:
        x, y = cells[1], cells[0]
        if GROUP_KEY in cells[:2]:  # the controller reads best down the side
            y = GROUP_KEY
            x = next(c for c in cells if c != GROUP_KEY)
        figs[f"heatmap_{_safe(x)}_{_safe(y)}"] = heatmap(table, x, y)
    return figs


def write_sweep_figures(table, out_dir: str | Path, *, axes: list[str], fmt: str = "png",
                        write=None, crossed: list[str] | None = None) -> dict[str, Path]:
    """Write every figure of :func:`sweep_figures` into ``out_dir`` (created) as ``<name>.<fmt>``
    (png, svg or pdf), and remove the ``vs_*`` and ``heatmap_*`` figures of that format it
    did not write (an earlier table's); returns name -> path. ``write(path, writer)``
    writes one file (the sweep's atomic writer; default: straight to the path)."""
    from quadformation.plots import figure_format

    fmt = figure_format(fmt)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {}
    for name, fig in sweep_figures(table, axes=axes, crossed=crossed).items():
        path = out_dir / f"{name}.{fmt}"

        def writer(tmp, f=fig):
            f.savefig(tmp, format=fmt, dpi=DPI)

        if write is None:
            writer(path)
        else:
            write(path, writer)
        files[name] = path
    # a figure of this format the table no longer makes (e.g. a heatmap of the axes that
    # varied in an interrupted sweep's first rows) would be read as one of these
    written = set(files.values())
    for pattern in (f"vs_*.{fmt}", f"heatmap_*.{fmt}"):
        for stale in out_dir.glob(pattern):
            if stale not in written:
                stale.unlink(missing_ok=True)
    return files
