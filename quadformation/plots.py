"""Figures of a run like the paper's Figs. 6-12, of formation distances, inputs, and of the
PRBS model validation (Fig. 4).

Every figure is a :class:`matplotlib.figure.Figure` built without pyplot and without
``matplotlib.use``: importing this module or drawing with it never changes the backend a
notebook or application has chosen. ``*_figure`` functions return the figure;
``plot_*`` functions also write it to a file (PNG, SVG or PDF: :data:`FIGURE_FORMATS`);
:func:`run_figures` and :func:`write_figures` do every figure of a run at once.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from quadformation.layout import (DRONE_COLOURS, INPUT_NAMES, INPUT_UNITS, POS, STATE_NAMES,
                                  STATE_UNITS)

if TYPE_CHECKING:  # the figures only read a result's arrays
    from quadformation.results import SimResult

#: Smallest span of a position axis, m: a flight level to the millimetre is drawn on a
#: metre, so ripples of millimetres do not look like waves.
MIN_SPAN_M = 1.0
#: Resolution of the PNG files, dots per inch.
DPI = 110
#: File formats the figures are written in (``--figure-format``): matplotlib's writers.
FIGURE_FORMATS = ("png", "svg", "pdf")
#: The 3-D view's box keeps x and y to scale (the formation's shape) and gives z at least
#: this fraction of their larger span, so a level flight is not drawn as a flat sheet.
MIN_BOX_Z = 0.45
#: A flight whose altitudes (every drone, every sample) span less than this is level, m:
#: its y-z and x-z views would be flat lines, so altitude against time is drawn instead.
LEVEL_SPAN_M = 0.05
#: Ticks per axis of the 3-D view (matplotlib's MaxNLocator bins), and the zoom of its box
#: in the panel (below 1 keeps the tick and axis labels inside the panel).
TICKS_3D = 5
BOX_ZOOM = 1.0
#: What inputs.png calls each input (Eq. 3): total thrust and the three moments.
INPUT_MEANING = ("total thrust", "roll force difference", "pitch force difference",
                 "yaw torque")
#: Note on the validation figure: the measured departures of the T-S model and of MuJoCo
#: from the nonlinear model that are known and explained (docs/control.md, docs/model.md).
VALIDATION_NOTE = (
    "Known: the T-S blend has a spurious +0.122 m/s\u00b2 lift at hover (the tilted rules' "
    "affine models miss the curvature of cos a), so its altitude climbs ~0.3 m in 2 s while "
    "Eq. (2) holds (docs/control.md \u00a72). MuJoCo's yaw differs because Eq. (2) integrates "
    "body rates as Euler rates (small-angle) while MuJoCo is the exact rigid body; the yaw "
    "signal is tiny, so the gap is a large fraction of it.")
#: The note's line length, characters (8 pt on a 13 in wide figure), and its line height, in.
NOTE_WRAP = 175
NOTE_LINE_IN = 0.16
#: Most samples a run's figures draw per line: a longer run (more than 400 s at 250 Hz)
#: is drawn from every k-th sample and its last, k the least that keeps to this
#: (:func:`drawn_view`); the title says so. A figure is a picture of a few thousand pixels:
#: more points only cost memory and time (a day at 250 Hz is 21.6 million).
PLOT_MAX_SAMPLES = 100_000
#: The arrays the figures read (:func:`drawn_view` thins these and leaves out the others).
DRAWN = ("t", "state", "measured", "ref", "u", "rotor_speed", "rotor_speed_cmd", "wind",
         "leader_ref")
#: Bytes of each array compared at once by :func:`has_disturbances`.
COMPARE_BYTES = 1 << 24


def drawn_stride(samples: int) -> int:
    """Every how many samples a run of ``samples`` is drawn (1: all of them)."""
    return max(1, -(-samples // PLOT_MAX_SAMPLES))


def drawn_view(res: SimResult) -> tuple[SimResult, int]:
    """The run as its figures draw it, and every how many samples: itself and 1 when it has
    at most :data:`PLOT_MAX_SAMPLES` samples; else a copy of every k-th sample and the last
    (k from :func:`drawn_stride`) of the arrays the figures read (:data:`DRAWN`; the others
    empty). Read row by row from a memory-mapped log, its memory is that of the drawn
    samples however long the run."""
    import dataclasses

    T = len(res.t)
    stride = drawn_stride(T)
    if stride == 1:
        return res, 1
    rows = np.arange(0, T, stride)
    if rows[-1] != T - 1:
        rows = np.append(rows, T - 1)
    thinned = {name: (a[rows] if name in DRAWN and len(a) else a[:0])  # kept, or no rows
               for name, a in res.arrays().items()}
    return dataclasses.replace(res, **thinned), stride


def _titled(title: str, every: int) -> str:
    """The title, with ' (1 sample in k drawn)' for a thinned view."""
    return f"{title} (1 sample in {every} drawn)" if every > 1 else title


def _colour(i: int):
    return DRONE_COLOURS[i % len(DRONE_COLOURS)][:3]


def _label(i: int) -> str:
    return "leader" if i == 0 else f"follower {i}"


def figure_format(fmt: str | None, path=None) -> str:
    """The format to write a figure in: ``fmt`` when given (one of :data:`FIGURE_FORMATS`),
    else the suffix of ``path``, else ``png``.

    Raises
    ------
    ValueError
        An unknown format, naming the accepted ones.
    """
    if fmt is None:
        suffix = Path(path).suffix.lower().lstrip(".") if path is not None else ""
        fmt = suffix if suffix in FIGURE_FORMATS else "png"
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"figure format {fmt!r}: accepted values are "
                         f"{', '.join(FIGURE_FORMATS)}")
    return fmt


def save_figure(fig: Figure, path: str | Path, *, fmt: str | None = None) -> Path:
    """Write ``fig`` to ``path`` in ``fmt`` (default: the path's suffix, else PNG) at
    :data:`DPI`; returns the path."""
    fig.savefig(path, dpi=DPI, format=figure_format(fmt, path))
    return Path(path)


def _save(fig: Figure, path: Path, fmt: str | None = None) -> Path:
    return save_figure(fig, path, fmt=fmt)


def padded_limits(values: np.ndarray, *, min_span: float = MIN_SPAN_M,
                  pad: float = 0.05) -> tuple[float, float]:
    """Axis limits around ``values``: the data range plus ``pad`` of it on each side, and
    at least ``min_span`` wide, centred on the data.

    Parameters
    ----------
    values : array of finite numbers (any shape), m.
    min_span : m.
    pad : fraction of the range added on each side.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return -min_span / 2, min_span / 2
    lo, hi = float(v.min()), float(v.max())
    span = max((hi - lo) * (1 + 2 * pad), min_span)
    mid = 0.5 * (lo + hi)
    return mid - span / 2, mid + span / 2


def _formation_polygon(ax, pos: np.ndarray, axes: tuple[int, ...], style: str, alpha: float):
    """Draw the followers' polygon and leader links at one instant."""
    f = pos[1:]
    if len(f) > 2:
        ring = np.vstack([f, f[:1]])
        ax.plot(*[ring[:, a] for a in axes], style, color="0.35", lw=0.8, alpha=alpha)
    for p in f:
        seg = np.vstack([pos[0], p])
        ax.plot(*[seg[:, a] for a in axes], ":", color="0.5", lw=0.7, alpha=alpha)


def _marker_handles() -> list[Line2D]:
    """Legend entries for what is drawn in every drone's colour or in grey."""
    return [Line2D([], [], ls="", marker="o", mfc="white", mec="0.3", label="start"),
            Line2D([], [], ls="", marker="s", color="0.3", label="end"),
            Line2D([], [], ls="--", color="0.35", lw=0.8, label="formation at start"),
            Line2D([], [], ls="-", color="0.35", lw=0.8, label="formation at end"),
            Line2D([], [], ls=":", color="0.5", lw=0.7, label="leader-follower links")]


def box_aspect(limits) -> list[float]:
    """The 3-D view's box: x and y in proportion to their spans (true to scale), z its
    span or :data:`MIN_BOX_Z` of the larger horizontal span, whichever is larger.

    Parameters
    ----------
    limits : three (lo, hi) pairs, m, of x, y and z.
    """
    sx, sy, sz = (hi - lo for lo, hi in limits)
    return [sx, sy, max(sz, MIN_BOX_Z * max(sx, sy))]


def is_level(pos: np.ndarray) -> bool:
    """Whether a flight is level: every drone's altitude, over every sample, within
    :data:`LEVEL_SPAN_M` of one value (its y-z and x-z views would be flat lines).

    Parameters
    ----------
    pos : (T, N, 3) m, world frame, z up.
    """
    z = np.asarray(pos, dtype=float)[..., 2]
    z = z[np.isfinite(z)]
    return z.size == 0 or float(np.ptp(z)) < LEVEL_SPAN_M


def _view_3d(ax3, pos: np.ndarray, limits) -> None:
    """The 3-D view: trails, start and end markers, the formation at start and end, each
    drone named at its end (the legend is then for the markers)."""
    for i in range(pos.shape[1]):
        c = _colour(i)
        ax3.plot(pos[:, i, 0], pos[:, i, 1], pos[:, i, 2], color=c,
                 lw=2.0 if i == 0 else 1.3, label=_label(i))
        ax3.scatter(*pos[0, i], color="white", edgecolor=c, marker="o", s=30)
        ax3.scatter(*pos[-1, i], color=c, marker="s", s=30)
        ax3.text(*pos[-1, i], f"  {_label(i)}", color=c, fontsize=8, zorder=10)
    _formation_polygon(ax3, pos[0], (0, 1, 2), "--", 0.6)
    _formation_polygon(ax3, pos[-1], (0, 1, 2), "-", 0.9)
    ax3.set_xlim(*limits[0]); ax3.set_ylim(*limits[1]); ax3.set_zlim(*limits[2])
    aspect = box_aspect(limits)
    ax3.set_box_aspect(aspect, zoom=BOX_ZOOM)
    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.set_major_locator(MaxNLocator(TICKS_3D))
    ax3.tick_params(labelsize=8, pad=1)
    ax3.set_xlabel("x (m)", labelpad=2); ax3.set_ylabel("y (m)", labelpad=2)
    ax3.set_zlabel("z (m)", labelpad=2)
    stretch = aspect[2] / (limits[2][1] - limits[2][0]) * (limits[0][1] - limits[0][0]) \
        / aspect[0]
    ax3.set_title("3-D view" + (f" (z stretched {stretch:.1f}x)" if stretch > 1.05 else ""))


def _altitude_view(ax, t: np.ndarray, pos: np.ndarray) -> None:
    """Altitude against time, for a level flight (its side views would be flat lines)."""
    for i in range(pos.shape[1]):
        ax.plot(t, pos[:, i, 2], color=_colour(i), lw=2.0 if i == 0 else 1.3, label=_label(i))
    ax.set_ylim(*padded_limits(pos[..., 2], min_span=2 * LEVEL_SPAN_M))
    if t[-1] > t[0]:  # a log of one sample keeps matplotlib's default span
        ax.set_xlim(t[0], t[-1])
    ax.set_xlabel("time (s)")
    ax.set_ylabel("z (m)")
    ax.set_title(f"altitude against time (level flight: all within {100 * LEVEL_SPAN_M:.0f} "
                 "cm, the y-z and x-z views would be flat lines)", fontsize=10)
    ax.grid(True, alpha=0.3)


def trajectories_figure(res: SimResult) -> Figure:
    """3-D view plus x-y, y-z and x-z views, start (o) and end (s) markers (Figs. 6-12).

    The 3-D view takes the top row's larger part, its legend in the panel beside the box
    and each drone named at its end. A level flight (:func:`is_level`) shows altitude
    against time instead of the y-z and x-z views, which would be flat lines. Every
    position axis spans at least :data:`MIN_SPAN_M`; the x-y view (the formation's shape)
    has equal aspect, and so has the 3-D box in x and y (:func:`box_aspect`; its title says
    when z is stretched).
    """
    res, every = drawn_view(res)  # a long run: every k-th sample
    pos = res.positions
    names = ("x", "y", "z")
    limits = [padded_limits(pos[..., a]) for a in range(3)]
    level = is_level(pos)
    # a 3-D axes is square (matplotlib keeps its projection so): it gets a square cell,
    # the top left, or the whole left of a level flight with x-y and altitude beside it
    fig = Figure(figsize=(15, 7.6) if level else (15, 13), layout="constrained")
    if level:
        gs = fig.add_gridspec(2, 2, width_ratios=[1, 1.3])
        ax3 = fig.add_subplot(gs[:, 0], projection="3d")
        axes2 = [fig.add_subplot(gs[0, 1])]
        _altitude_view(fig.add_subplot(gs[1, 1]), res.t, pos)
    else:
        gs = fig.add_gridspec(2, 2, height_ratios=[1.4, 1])
        ax3 = fig.add_subplot(gs[0, 0], projection="3d")
        axes2 = [fig.add_subplot(gs[0, 1]), fig.add_subplot(gs[1, 0]),
                 fig.add_subplot(gs[1, 1])]
    _view_3d(ax3, pos, limits)
    views = [(0, 1), (1, 2), (0, 2)]
    for ax, (a, b) in zip(axes2, views):
        for i in range(res.n_drones):
            c = _colour(i)
            ax.plot(pos[:, i, a], pos[:, i, b], color=c, lw=2.0 if i == 0 else 1.3)
            ax.plot(pos[0, i, a], pos[0, i, b], "o", color=c, ms=6, mfc="white")
            ax.plot(pos[-1, i, a], pos[-1, i, b], "s", color=c, ms=6)
        _formation_polygon(ax, pos[0], (a, b), "--", 0.6)
        _formation_polygon(ax, pos[-1], (a, b), "-", 0.9)
        ax.set_xlim(*limits[a])
        ax.set_ylim(*limits[b])
        ax.set_xlabel(f"{names[a]} (m)")
        ax.set_ylabel(f"{names[b]} (m)")
        ax.set_title(f"{names[a]}-{names[b]} view")
        if (a, b) == (0, 1):  # the formation's shape: true to scale
            ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.3)
    # one legend for every panel (the colours are the same in each), under them
    handles = ax3.get_legend_handles_labels()[0] + _marker_handles()
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=9,
               frameon=False)
    sc = res.scenario
    drawn = f", 1 sample in {every} drawn" if every > 1 else ""
    fig.suptitle(f"{sc.name}: {sc.description}  [{res.status}, t = {res.sim_time_s:.1f} s"
                 f"{drawn}]")
    return fig


def plot_trajectories(res: SimResult, path: Path, *, fmt: str | None = None) -> Path:
    """Write :func:`trajectories_figure` to ``path`` (``fmt``, default the path's suffix or PNG)."""
    return _save(trajectories_figure(res), path, fmt)


def distances_figure(res: SimResult, *, convergence_time_s: float | None = None) -> Figure:
    """Leader-follower and nearest-neighbour distances over time, with R and d drawn, each
    follower's height against the leader's plane, and the leader's tracking error.

    Parameters
    ----------
    res : the run.
    convergence_time_s : s, when the formation converged (a metric's value, e.g.
        ``getattr(metrics, "convergence_time_s", None)``), drawn as a line on the two
        distance panels; None draws none (not converged, or not measured).
    """
    res, every = drawn_view(res)  # a long run: every k-th sample
    from quadformation.metrics import leader_distances, nearest_follower_distances

    sc = res.scenario
    pos = res.positions
    t = res.t
    fig = Figure(figsize=(11, 11.5), layout="constrained")
    a1, a2, a_h, a3 = fig.subplots(4, 1, sharex=True)
    r0 = leader_distances(pos)
    for i in range(r0.shape[1]):
        a1.plot(t, r0[:, i], color=_colour(i + 1), label=_label(i + 1))
    a1.axhline(sc.formation.radius, color="k", ls="--", lw=1,
               label=f"R = {sc.formation.radius:g} m")
    a1.set_ylabel("distance to leader (m)")
    if r0.shape[1] > 1:
        nn = nearest_follower_distances(pos)
        for i in range(nn.shape[1]):
            a2.plot(t, nn[:, i], color=_colour(i + 1), label=_label(i + 1))
    a2.axhline(sc.d, color="k", ls="--", lw=1, label=f"d = {sc.d:.3f} m")
    a2.set_ylabel("to nearest follower (m)")
    # the paper's formation keeps the leader's plane; a steady vertical force does not
    dz = pos[:, 1:, 2] - pos[:, :1, 2]
    for i in range(dz.shape[1]):
        a_h.plot(t, 100 * dz[:, i], color=_colour(i + 1), label=_label(i + 1))
    a_h.axhline(0.0, color="k", ls="--", lw=1, label="leader's plane")
    a_h.set_ylabel("height vs leader (cm)")
    a_h.set_title("each follower's height above the leader's horizontal plane", fontsize=10)
    err = np.linalg.norm(pos[:, 0] - res.leader_reference[:, POS], axis=-1)
    a3.plot(t, err * 100, color=_colour(0), label="leader tracking error")
    a3.set_ylabel("leader error (cm)")
    a3.set_xlabel("time (s)")
    if convergence_time_s is not None and np.isfinite(convergence_time_s):
        for ax in (a1, a2):
            ax.axvline(convergence_time_s, color="0.25", ls="-.", lw=1,
                       label=f"converged at {convergence_time_s:.2f} s")
    w0 = t[-1] - min(sc.sim.final_window, t[-1])
    for ax in (a1, a2, a_h, a3):
        ax.axvspan(w0, t[-1], color="0.9", zorder=0, label="final window of the metrics")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    a1.set_title(_titled(f"{sc.name}: formation distances", every))
    return fig


def plot_distances(res: SimResult, path: Path, *, fmt: str | None = None,
                   convergence_time_s: float | None = None) -> Path:
    """Write :func:`distances_figure` to ``path`` (``fmt``, default the path's suffix or PNG)."""
    kw = {} if convergence_time_s is None else {"convergence_time_s": convergence_time_s}
    return _save(distances_figure(res, **kw), path, fmt)


def inputs_figure(res: SimResult) -> Figure:
    """The inputs u1-u4 (Eq. 3: thrust N and the three moments, with units) of every drone,
    each rotor's speed as its deviation from the hover speed w_eq (with the limit w_max),
    and the tilt."""
    res, every = drawn_view(res)  # a long run: every k-th sample
    from quadformation.metrics import tilt_deg

    p = res.scenario.quadrotor
    fig = Figure(figsize=(12, 10), layout="constrained")
    axes = fig.subplots(3, 2, sharex=True)
    for k, ax in enumerate(axes.ravel()[:4]):
        for i in range(res.n_drones):
            ax.plot(res.t, res.u[:, i, k], color=_colour(i), lw=1, label=_label(i))
        ax.set_ylabel(f"{INPUT_NAMES[k]} ({INPUT_UNITS[k]})")
        ax.set_title(f"{INPUT_NAMES[k]}: {INPUT_MEANING[k]}", fontsize=10)
    a_w, a_tilt = axes[2]
    styles = ("-", "--", "-.", ":")
    w_eq = p.hover_rotor_speed
    for i in range(res.n_drones):
        for r in range(res.rotor_speed.shape[-1]):
            a_w.plot(res.t, res.rotor_speed[:, i, r] - w_eq, color=_colour(i), lw=0.9,
                     ls=styles[r % len(styles)])
        a_tilt.plot(res.t, tilt_deg(res.state[:, i]), color=_colour(i), lw=1,
                    label=_label(i))
    a_w.set_ylabel("rotor speed - \u03c9_eq (rad/s)")
    a_w.set_title(f"rotor speeds about hover, \u03c9_eq = {w_eq:.1f} rad/s", fontsize=10)
    top = float(np.nanmax(res.rotor_speed - w_eq)) if res.rotor_speed.size else 0.0
    handles = [Line2D([], [], color="0.3", ls=styles[r], label=f"rotor {r + 1}")
               for r in range(min(4, res.rotor_speed.shape[-1]))]
    if p.max_rotor_speed - w_eq <= 1.5 * max(top, 1.0):  # the limit is near: draw it
        handles.append(a_w.axhline(p.max_rotor_speed - w_eq, color="r", ls="--", lw=1,
                                   label=f"\u03c9_max = {p.max_rotor_speed:.0f} rad/s"))
    else:  # far off the scale: say so instead of squashing the traces
        handles.append(Line2D([], [], color="r", ls="--", lw=1,
                              label=f"\u03c9_max = {p.max_rotor_speed:.0f} rad/s "
                                    f"(+{p.max_rotor_speed - w_eq:.0f}, off scale)"))
    a_w.legend(handles=handles, loc="upper right", fontsize=8)
    a_tilt.set_ylabel("tilt (deg)")
    a_tilt.set_title("tilt: angle of the thrust axis from vertical", fontsize=10)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    fig.suptitle(_titled(f"{res.scenario.name}: inputs", every))
    return fig


def plot_inputs(res: SimResult, path: Path, *, fmt: str | None = None) -> Path:
    """Write :func:`inputs_figure` to ``path`` (``fmt``, default the path's suffix or PNG)."""
    return _save(inputs_figure(res), path, fmt)


def has_disturbances(res: SimResult) -> bool:
    """True when the run logged a wind, a measured state or lagging rotors (compared
    :data:`COMPARE_BYTES` at a time: a memory-mapped log is not read into memory)."""
    if res.wind is not None or res.measured is not None:
        return True
    a, b = res.rotor_speed, res.rotor_speed_cmd
    if a.shape != b.shape:
        return True
    step = max(1, COMPARE_BYTES // max(1, a[:1].nbytes))
    return not all(np.array_equal(a[k:k + step], b[k:k + step])
                   for k in range(0, len(a), step))


def _moving_rms(x: np.ndarray, n: int) -> np.ndarray:
    """RMS of x (T,) over a centred window of n samples (edges: what the window holds)."""
    n = max(1, min(int(n), len(x)))
    c = np.convolve(np.asarray(x, float) ** 2, np.ones(n) / n, mode="same")
    return np.sqrt(np.maximum(c, 0.0))


def disturbances_figure(res: SimResult) -> Figure:
    """What the disturbance features did: the wind at each drone (world frame), the
    measurement error of position and attitude, and the rotors' lag behind their command."""
    res, every = drawn_view(res)  # a long run: every k-th sample
    fig = Figure(figsize=(12, 9), layout="constrained")
    a_wind, a_pos, a_motor = fig.subplots(3, 1, sharex=True)
    t = res.t
    if res.wind is not None:
        for i in range(res.n_drones):
            a_wind.plot(t, np.linalg.norm(res.wind[:, i], axis=-1), color=_colour(i), lw=1,
                        label=f"{_label(i)} |v_wind|")
        for k, (name, style) in enumerate(zip("xyz", ("--", "-.", ":"))):
            a_wind.plot(t, res.wind[:, 0, k], color="0.3", lw=0.8, ls=style,
                        label=f"leader v_wind,{name}")
        a_wind.legend(loc="upper right", fontsize=8, ncol=2)
    else:
        a_wind.text(0.5, 0.5, "still air", transform=a_wind.transAxes, ha="center")
    a_wind.set_ylabel("wind (m/s)")
    a_wind.set_title("wind at each drone (world frame; the air's velocity)", fontsize=10)
    window = max(1, int(round(0.5 / (t[1] - t[0])))) if len(t) > 1 else 1
    # a thinned view's samples may lie more than 0.5 s apart: then each is drawn as it is
    rms = "RMS over 0.5 s" if window > 1 or every == 1 else "at the drawn samples"
    if res.measured is not None:
        err = res.measured - res.state
        for i in range(res.n_drones):
            a_pos.plot(t, 100 * _moving_rms(np.linalg.norm(err[:, i][:, POS], axis=-1), window),
                       color=_colour(i), lw=1, label=_label(i))
        a_pos.legend(loc="upper right", fontsize=8)
    else:
        a_pos.text(0.5, 0.5, "true state measured", transform=a_pos.transAxes, ha="center")
    a_pos.set_ylabel("|position error| (cm)")
    a_pos.set_title(f"measured minus true position (sensor noise and bias), {rms}",
                    fontsize=10)
    lag = res.rotor_speed - res.rotor_speed_cmd
    for i in range(res.n_drones):
        a_motor.plot(t, _moving_rms(np.abs(lag[:, i]).max(axis=-1), window), color=_colour(i),
                     lw=1, label=_label(i))
    a_motor.set_ylabel("|w - w_cmd| (rad/s)")
    a_motor.set_title(f"rotor speed behind its command (motor lag), {rms} of the "
                      "largest of the four", fontsize=10)
    a_motor.set_xlabel("time (s)")
    for ax in (a_wind, a_pos, a_motor):
        ax.grid(True, alpha=0.3)
    fig.suptitle(_titled(f"{res.scenario.name}: disturbances", every))
    return fig


def plot_disturbances(res: SimResult, path: Path, *, fmt: str | None = None) -> Path:
    """Write :func:`disturbances_figure` to ``path`` (``fmt``, default the path's suffix or PNG)."""
    return _save(disturbances_figure(res), path, fmt)


def run_figures(res: SimResult) -> dict[str, Figure]:
    """Every figure of a run: name (file stem) -> Figure; ``disturbances`` only when the run
    logged a wind, a measured state or lagging rotors (:func:`has_disturbances`)."""
    makers = {"trajectories": trajectories_figure, "distances": distances_figure,
              "inputs": inputs_figure}
    if has_disturbances(res):
        makers["disturbances"] = disturbances_figure
    return {name: make(res) for name, make in makers.items()}


def write_figures(res: SimResult, out_dir: str | Path, *, fmt: str = "png") -> dict[str, Path]:
    """Write every figure of a run into ``out_dir`` (created) as ``<name>.<fmt>`` (png,
    svg, pdf), each atomically (``files.atomic_path``); returns name -> path."""
    from quadformation.files import prepare_dir, write_atomic

    fmt = figure_format(fmt)
    out_dir = prepare_dir(Path(out_dir))
    return {name: write_atomic(out_dir / f"{name}.{fmt}",
                               lambda tmp, f=fig: save_figure(f, tmp, fmt=fmt))
            for name, fig in run_figures(res).items()}


def validation_figure(t: np.ndarray, x_nl: np.ndarray, x_ts: np.ndarray, x_mj: np.ndarray, *,
                      title: str, agreement=None) -> Figure:
    """Twelve panels like the paper's Fig. 4: each state vs time, three models.

    Parameters
    ----------
    t : (T,) s.
    x_nl, x_ts, x_mj : (T, 12) paper states of the nonlinear model, the T-S model, MuJoCo.
    title : figure title.
    agreement : optional sequence of ``validation.StateAgreement`` in state order: each
        panel then names its measured NRMSE of the T-S model and of MuJoCo.
    """
    # the panels are laid out above a band kept for the note, so it never overprints them
    note = textwrap.fill(VALIDATION_NOTE, NOTE_WRAP)
    band = NOTE_LINE_IN * (note.count("\n") + 1.6) / 11.5
    fig = Figure(figsize=(13, 11.5),
                 layout=ConstrainedLayoutEngine(rect=(0.0, band, 1.0, 1.0 - band)))
    axes = fig.subplots(4, 3, sharex=True)
    for k, ax in enumerate(axes.T.ravel()):
        ax.plot(t, x_nl[:, k], color="black", lw=1.6, label="nonlinear Eq. (2)")
        ax.plot(t, x_ts[:, k], color="tab:orange", lw=1.2, ls="--",
                label="T-S model Eq. (11)")
        ax.plot(t, x_mj[:, k], color="tab:blue", lw=1.0, ls=":", label="MuJoCo")
        ax.set_ylabel(f"{STATE_NAMES[k]} [{STATE_UNITS[k]}]")
        ax.grid(alpha=0.3)
        if agreement is not None:
            a = agreement[k]

            def txt(v):
                return "flat" if v is None else f"{v:.1e}"

            ax.text(0.02, 0.95, f"NRMSE T-S {txt(a.nrmse_ts)}, MuJoCo {txt(a.nrmse_mujoco)}",
                    transform=ax.transAxes, fontsize=7, va="top",
                    bbox=dict(facecolor="white", alpha=0.8, lw=0))
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(loc="lower left", fontsize=8)
    fig.suptitle(title)
    fig.text(0.5, 0.004, note, ha="center", va="bottom", fontsize=8)
    return fig


