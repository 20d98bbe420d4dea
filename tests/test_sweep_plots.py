"""Sweep figures from a results table: scales from the data (no log axis over a range of a
few parts in 1e5, no "cannot be log-scaled" warning), a colour bar in the cells' unit, no
offset labels, and every figure written in each format."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from matplotlib.colors import LogNorm

from quadformation.sweeps import plots as sweep_plots
from quadformation.plots import FIGURE_FORMATS


def table(*, rmse_m, radius_m, k_att=(0.5, 1.0, 2.0), k_rep=(1.0, 2.0)):
    """A results table of a k_att x k_rep grid (a dict of columns, as sweep_plots reads)."""
    rows = [(a, r) for a in k_att for r in k_rep]
    n = len(rows)
    return {"sample_id": list(range(n)), "status": ["completed"] * n, "success": [True] * n,
            "formation.k_att": [a for a, _ in rows], "formation.k_rep": [r for _, r in rows],
            "leader_tracking_rmse_m": list(rmse_m(n)), "formation_radius_error_m":
            list(radius_m(n)), "max_tilt_deg": [8.0 + i for i in range(n)],
            "min_separation_m": [1.45 + 0.001 * i for i in range(n)]}


def nearly_equal(n):
    """1.0880 cm in every sample, apart by 7e-5 cm: the leader flies alone."""
    return 0.010880 + 7e-7 * np.arange(n) / max(n - 1, 1)


def wide(n):
    return 10.0 ** np.linspace(-4, -1, n)


def _figures(tab):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "cannot be log-scaled" and any other warning
        return sweep_plots.sweep_figures(tab, axes=["formation.k_att", "formation.k_rep"])


def _panel(fig, ylabel_start):
    return next(ax for ax in fig.axes if ax.get_ylabel().startswith(ylabel_start))


def test_a_few_parts_in_1e5_are_drawn_flat_on_a_linear_axis():
    figs = _figures(table(rmse_m=nearly_equal, radius_m=wide))
    ax = _panel(figs["vs_formation_k_att"], "leader tracking RMSE")
    assert ax.get_yscale() == "linear"
    lo, hi = ax.get_ylim()
    assert hi - lo >= sweep_plots.MIN_RELATIVE_SPAN * 1.0880 * 0.999  # cm
    # a metric spanning three decades keeps its log axis
    assert _panel(figs["vs_formation_k_att"], "formation radius error").get_yscale() == "log"


def test_no_log_axis_and_no_warning_for_zeros():
    figs = _figures(table(rmse_m=lambda n: np.zeros(n), radius_m=lambda n: np.zeros(n)))
    for name in ("leader tracking RMSE", "formation radius error"):
        assert _panel(figs["vs_formation_k_att"], name).get_yscale() == "linear"


def test_no_offset_labels():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    figs = _figures(table(rmse_m=nearly_equal, radius_m=nearly_equal))
    for name, fig in figs.items():
        if name == "distributions":  # x axes only, as the vs_ figure's metric axes
            continue
        FigureCanvasAgg(fig).draw()
        for ax in fig.axes:
            for axis in (ax.xaxis, ax.yaxis):
                assert axis.get_offset_text().get_text() == "", (name, ax.get_ylabel())


def test_a_numerically_zero_metric_has_short_tick_labels():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    figs = _figures(table(rmse_m=lambda n: np.full(n, 5.9e-18), radius_m=wide))
    ax = _panel(figs["vs_formation_k_att"], "leader tracking RMSE")
    FigureCanvasAgg(figs["vs_formation_k_att"]).draw()
    labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
    assert labels and max(map(len, labels)) <= 8, labels  # were '0.000000000000000590'
    assert ax.yaxis.get_offset_text().get_text().endswith("16")  # 1e-16, said once


def test_heatmap_colour_bar_is_in_the_cells_unit():
    fig = _figures(table(rmse_m=nearly_equal, radius_m=wide))["heatmap_formation_k_rep_formation_k_att"]
    image = fig.axes[1].images[0]
    assert isinstance(image.norm, LogNorm)  # three decades: a log colour scale ...
    bar_label = fig.axes[-1].get_ylabel()
    assert "(cm)" in bar_label and "log10" not in bar_label  # ... labelled in cm
    # the colour scale spans the cells' values in cm, as the cells are labelled
    cells = np.asarray(image.get_array()).ravel()
    assert image.norm.vmin == pytest.approx(np.nanmin(cells))
    assert image.norm.vmax == pytest.approx(np.nanmax(cells))
    flat = _figures(table(rmse_m=nearly_equal, radius_m=nearly_equal))
    norm = flat["heatmap_formation_k_rep_formation_k_att"].axes[1].images[0].norm
    assert not isinstance(norm, LogNorm)
    assert norm.vmax - norm.vmin >= sweep_plots.MIN_RELATIVE_SPAN * 1.088 * 0.999


def test_write_sweep_figures_writes_the_format_asked(tmp_path, monkeypatch):
    """The writer's plumbing, on one small figure (the real figures: the slow test below)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 2))
    fig.add_subplot().plot([0, 1])
    monkeypatch.setattr(sweep_plots, "sweep_figures",
                        lambda table, axes, crossed=None: {"one": fig})
    for fmt, magic in (("pdf", b"%PDF"), ("svg", b"<svg"), ("png", b"\x89PNG")):
        files = sweep_plots.write_sweep_figures({}, tmp_path / "new", axes=[], fmt=fmt)
        assert files["one"].name == f"one.{fmt}" and magic in files["one"].read_bytes()[:200]
    with pytest.raises(ValueError, match="png, svg, pdf"):
        sweep_plots.write_sweep_figures({}, tmp_path, axes=[], fmt="eps")


def test_figures_an_earlier_table_made_are_removed_with_the_new_ones(tmp_path, monkeypatch):
    """An interrupted sweep's figures follow the axes its first rows varied: a heatmap of
    other axes than the finished sweep's would stay beside the final figures. Rewriting
    the figures removes the vs_* and heatmap_* figures of that format it does not write;
    other formats and other files are kept."""
    from matplotlib.figure import Figure

    def figs(names):
        out = {}
        for name in names:
            fig = Figure(figsize=(1, 1))
            fig.add_subplot().plot([0, 1])
            out[name] = fig
        return out

    monkeypatch.setattr(sweep_plots, "sweep_figures", lambda table, axes, crossed=None: figs(
        ["distributions", "vs_a", "heatmap_a_b"]))
    sweep_plots.write_sweep_figures({}, tmp_path, axes=[], fmt="png")
    sweep_plots.write_sweep_figures({}, tmp_path, axes=[], fmt="svg")
    (tmp_path / "notes.png").write_bytes(b"mine")
    monkeypatch.setattr(sweep_plots, "sweep_figures", lambda table, axes, crossed=None: figs(
        ["distributions", "vs_c", "heatmap_c_d"]))
    sweep_plots.write_sweep_figures({}, tmp_path, axes=[], fmt="png")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "distributions.png", "distributions.svg", "heatmap_a_b.svg", "heatmap_c_d.png",
        "notes.png", "vs_a.svg", "vs_c.png"]


@pytest.mark.slow  # draws and writes every sweep figure twice (~5 s)
@pytest.mark.parametrize("fmt", [f for f in FIGURE_FORMATS if f != "png"])  # png: test_sweep
def test_sweep_figures_are_written_in_each_format(tmp_path, fmt):
    files = sweep_plots.write_sweep_figures(table(rmse_m=nearly_equal, radius_m=wide),
                                            tmp_path, axes=["formation.k_att",
                                                            "formation.k_rep"], fmt=fmt)
    assert len(files) == 4
    for path in files.values():
        head = path.read_bytes()[:200]
        assert path.suffix == f".{fmt}"
        assert {"png": head.startswith(b"\x89PNG"), "pdf": head.startswith(b"%PDF"),
                "svg": b"<svg" in head}[fmt]


TWO = """
base = "x"
seed = 3
[set]
"sim.duration" = 0.5
"sim.final_window" = 0.25
[grid]
"formation.k_att" = [1.0, 2.0]
"""


@pytest.mark.slow  # flies two short samples and draws every figure twice (~8 s)
def test_sweep_and_sweep_plot_write_the_chosen_format(tmp_path, monkeypatch, capsys):
    """`sweep --figure-format svg` and `sweep-plot --figure-format pdf` end to end (the
    sweep on in-process threads instead of worker processes)."""
    import concurrent.futures as cf

    from quadformation import cli
    from quadformation import sweeps as sweep

    def threads(workers=None, **_):
        ex = cf.ThreadPoolExecutor(max_workers=1)
        return sweep.ExecutorHandle(ex, "threads", 1, ex.shutdown)

    monkeypatch.setattr(sweep, "local_executor", threads)
    src = tmp_path / "two.toml"
    src.write_text(TWO, encoding="utf-8")
    out = tmp_path / "out"
    assert cli.main(["sweep", str(src), "--out", str(out), "--no-progress",
                     "--figure-format", "svg"]) == 0
    assert (out / "vs_formation_k_att.svg").is_file() and not list(out.glob("*.png"))
    assert "vs_formation_k_att.svg" in capsys.readouterr().out
    assert cli.main(["sweep-plot", str(out), "--figure-format", "pdf"]) == 0
    assert (out / "vs_formation_k_att.pdf").read_bytes().startswith(b"%PDF")
    assert (out / "summary.md").is_file() and not list(out.glob("*.png"))


def test_a_heatmap_crosses_only_axes_that_vary_independently(tmp_path):
    from quadformation.sweeps import load_sweep

    tab = table(rmse_m=wide, radius_m=wide)
    assert any(n.startswith("heatmap_") for n in _figures(tab))
    # k_att as a zipped partner or a continuous draw: no cells to cross with k_rep
    figs = sweep_plots.sweep_figures(tab, axes=["formation.k_att", "formation.k_rep"],
                                     crossed=["formation.k_rep"])
    assert not any(n.startswith("heatmap_") for n in figs) and "vs_formation_k_att" in figs
    (tmp_path / "s.toml").write_text("""
base = "x"
[grid]
"formation.radius" = [1.5, 2.0]
[zip]
"control.law" = ["pdc", "lqr"]
"control.integral" = [false, true]
[random]
samples = 3
"quadrotor.mass" = {dist = "uniform", low = 0.48, high = 0.49}
"wind.turbulence" = {dist = "choice", values = ["light", "severe"]}
""")
    assert load_sweep(tmp_path / "s.toml").crossed_axes == ["formation.radius", "control.law",
                                                            "wind.turbulence"]
