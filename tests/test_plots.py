"""Figures: built without pyplot (the user's backend survives), spans that do not magnify
millimetres, every drawn element in a legend, inputs u1-u4 and rotor deviations."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from quadformation import plots
from quadformation.frames import POS
from quadformation.scenario import load_scenario


def fake_result(*, z_ripple: float = 0.003, seconds: float = 4.0):
    """A SimResult of the x case's layout with a known level flight: the leader moves along
    x at z = 2 m with millimetre ripples; the followers keep the start offsets."""
    from quadformation.sim import SimResult

    sc = load_scenario("x")
    t = np.arange(0, seconds + 1e-9, 0.01)
    n = 1 + sc.n_followers
    state = np.zeros((len(t), n, 12))
    start = sc.initial_positions
    for i in range(n):
        state[:, i, POS[0]] = start[i, 0] + 0.5 * t
        state[:, i, POS[1]] = start[i, 1]
        state[:, i, POS[2]] = start[i, 2] + z_ripple * np.sin(3 * t + i)
    p = sc.quadrotor
    rotor = np.full((len(t), n, 4), p.hover_rotor_speed) + np.sin(t)[:, None, None]
    u = np.zeros((len(t), n, 4))
    u[..., 0] = p.mass * p.gravity
    qpos = np.zeros((len(t), n, 7))
    qpos[..., :3] = state[..., POS]
    qpos[..., 3] = 1
    return SimResult(scenario=sc, t=t, state=state, qpos=qpos, qvel=np.zeros((len(t), n, 6)),
                     ref=state.copy(), u=u, thrust=np.zeros_like(u), rotor_speed=rotor,
                     rotor_speed_cmd=rotor, saturated=np.zeros(u.shape, bool),
                     law_log=np.zeros((len(t), n, 9)), status="completed", message="",
                     wall_time_s=1.0)


@pytest.mark.slow  # a fresh interpreter (5 s)
def test_plots_keep_the_users_backend(tmp_path):
    """Importing quadformation.plots and drawing every figure leaves the backend as the
    user chose it (in a fresh interpreter, with a non-default backend chosen first)."""
    code = f"""
import matplotlib
matplotlib.use("svg")
import sys
sys.path.insert(0, {str(__import__('pathlib').Path(__file__).parent)!r})
import quadformation.plots as plots
print("matplotlib.pyplot" in sys.modules)  # python-control, used by the run, imports it
from test_plots import fake_result
res = fake_result()
from pathlib import Path
out = Path({str(tmp_path)!r})
plots.plot_trajectories(res, out / "t.png")
plots.plot_distances(res, out / "d.png")
plots.plot_inputs(res, out / "i.png")
print(matplotlib.get_backend())
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    pyplot, backend = out.stdout.split()
    assert backend == "svg" and pyplot == "False"
    for name in ("t.png", "d.png", "i.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_level_flight_is_drawn_on_a_metre_not_a_millimetre():
    res = fake_result(z_ripple=0.003)
    fig = plots.trajectories_figure(res)
    ax3 = fig.axes[0]
    lo, hi = ax3.get_zlim()
    assert hi - lo >= plots.MIN_SPAN_M - 1e-12
    views = [ax for ax in fig.axes[1:] if ax.get_title().endswith(" view")]
    assert [ax.get_title() for ax in views] == ["x-y view"]  # level: no flat side views
    for ax in views:
        for lim in (ax.get_xlim(), ax.get_ylim()):
            assert lim[1] - lim[0] >= plots.MIN_SPAN_M - 1e-9
    # altitude against time instead, its span at least twice the level band
    (alt,) = [ax for ax in fig.axes if ax.get_title().startswith("altitude against time")]
    lo, hi = alt.get_ylim()
    assert hi - lo >= 2 * plots.LEVEL_SPAN_M - 1e-12 and hi - lo < plots.MIN_SPAN_M
    # and a wide axis keeps its data range (plus the pad)
    x = res.positions[..., 0]
    lo, hi = ax3.get_xlim()
    assert lo <= x.min() and hi >= x.max() and hi - lo < 1.2 * np.ptp(x)


@pytest.mark.parametrize("values, span", [([2.0, 2.006], 1.0), ([0.0, 10.0], 11.0),
                                          ([5.0], 1.0)])
def test_padded_limits_closed_form(values, span):
    lo, hi = plots.padded_limits(np.array(values))
    assert hi - lo == pytest.approx(span)
    assert (lo + hi) / 2 == pytest.approx((min(values) + max(values)) / 2)


def test_every_drawn_element_is_in_a_legend():
    res = fake_result()
    labels = [t.get_text() for t in plots.trajectories_figure(res).legends[0].texts]
    for want in ("leader", "follower 1", "start", "end", "formation at start",
                 "formation at end", "leader-follower links"):
        assert want in labels
    dist = plots.distances_figure(res)
    labels = [t.get_text() for t in dist.axes[0].get_legend().texts]
    assert "R = 1.5 m" in labels and "final window of the metrics" in labels


def test_inputs_figure_shows_u1_to_u4_and_rotor_deviation():
    res = fake_result()
    fig = plots.inputs_figure(res)
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    for name, unit in zip(("u1", "u2", "u3", "u4"), ("N", "N", "N", "N m")):
        assert f"{name} ({unit})" in ylabels
    a_w = next(ax for ax in fig.axes if ax.get_ylabel().startswith("rotor speed"))
    # the traces are deviations from hover: the fake rotors swing +-1 rad/s about w_eq
    ys = np.concatenate([line.get_ydata() for line in a_w.get_lines()
                         if len(line.get_ydata()) == len(res.t)])
    assert np.abs(ys).max() == pytest.approx(1.0, abs=1e-3)
    labels = [t.get_text() for t in a_w.get_legend().texts]
    w_max = res.scenario.quadrotor.max_rotor_speed
    assert any(lab.startswith(f"\u03c9_max = {w_max:.0f} rad/s") for lab in labels)
    assert "rotor 1" in labels


def test_validation_figure_names_nrmse_and_the_known_differences():
    from types import SimpleNamespace

    t = np.linspace(0, 1, 50)
    x = np.tile(np.sin(t)[:, None], (1, 12))
    agree = [SimpleNamespace(nrmse_ts=0.0123, nrmse_mujoco=None) for _ in range(12)]
    fig = plots.validation_figure(t, x, x, x, title="v", agreement=agree)
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert sum("NRMSE T-S 1.2e-02, MuJoCo flat" in s for s in texts) == 12
    note = " ".join(t.get_text() for t in fig.texts)
    assert "altitude" in note and "yaw" in note


# --- layout: the 3-D panel, labels that do not collide, the validation note --------------
def _drawn(fig):
    """Lay out and draw ``fig`` off-screen (Agg), so text extents are final."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_3d_box_is_true_to_scale_in_x_y_and_not_flat():
    res = fake_result()
    fig = plots.trajectories_figure(res)
    ax3 = fig.axes[0]
    limits = [ax3.get_xlim(), ax3.get_ylim(), ax3.get_zlim()]
    spans = [hi - lo for lo, hi in limits]
    box = ax3.get_box_aspect()
    # x and y in proportion (a regular polygon looks regular), z not squashed flat
    assert box[0] / box[1] == pytest.approx(spans[0] / spans[1], rel=1e-6)
    assert box[2] / max(box[:2]) >= plots.MIN_BOX_Z - 1e-9
    assert "stretched" in ax3.get_title()  # and the title says z is stretched
    xy = fig.axes[1]
    assert xy.get_title() == "x-y view" and xy.get_aspect() == 1.0
    # a tall flight keeps its own proportions and says nothing of stretching
    assert plots.box_aspect([(0, 4), (0, 4), (0, 6)]) == [4, 4, 6]


def test_3d_tick_labels_axis_labels_and_legend_do_not_collide():
    fig = plots.trajectories_figure(fake_result())
    renderer = _drawn(fig)
    ax3 = fig.axes[0]
    legend = fig.legends[0].get_window_extent(renderer)
    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        ticks = [t.get_window_extent(renderer) for t in axis.get_ticklabels()
                 if t.get_visible() and t.get_text()]
        assert 3 <= len(ticks) <= plots.TICKS_3D + 2
        for i, a in enumerate(ticks):
            assert not _overlap(a, legend)
            for b in ticks[i + 1:]:
                assert not _overlap(a, b), axis.get_label_text()
        label = axis.label.get_window_extent(renderer)
        assert not any(_overlap(label, t) for t in ticks), axis.get_label_text()
        assert not _overlap(label, legend)


def test_the_3d_view_has_the_room_and_the_legend_labels_every_panel():
    """The 3-D panel is the largest, its drones named at their ends; the one legend sits
    under the panels, clear of every one of them."""
    for res in (fake_result(), fake_result(z_ripple=1.0)):
        fig = plots.trajectories_figure(res)
        renderer = _drawn(fig)
        ax3, others = fig.axes[0], fig.axes[1:]
        area = [ax.get_position().width * ax.get_position().height * fig.bbox.width
                * fig.bbox.height for ax in fig.axes]
        assert area[0] == max(area) and area[0] > 1.3 * max(area[1:])
        assert [t.get_text().strip() for t in ax3.texts] == [
            "leader", *(f"follower {i}" for i in range(1, res.n_drones))]
        legend = fig.legends[0].get_window_extent(renderer)
        for ax in fig.axes:
            assert not _overlap(legend, ax.get_tightbbox(renderer)), ax.get_title()
        assert legend.y1 < min(ax.get_tightbbox(renderer).y0 for ax in fig.axes) + 1


def test_a_log_of_one_sample_draws_without_warnings():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")   # e.g. matplotlib's identical-limits warning
        fig = plots.trajectories_figure(fake_result(seconds=0.0))
        fig.draw_without_rendering()
    assert fig.axes[-1].get_title().startswith("altitude against time")


def test_a_flight_with_vertical_motion_keeps_its_side_views():
    res = fake_result(z_ripple=1.0)              # a metre of altitude: not level
    assert not plots.is_level(res.positions) and plots.is_level(fake_result().positions)
    fig = plots.trajectories_figure(res)
    assert [ax.get_title() for ax in fig.axes[1:]] == ["x-y view", "y-z view", "x-z view"]
    # the boundary: a 4.9 cm band is level, 5.1 cm is not
    assert plots.is_level(fake_result(z_ripple=0.0245).positions)
    assert not plots.is_level(fake_result(z_ripple=0.0255).positions)


def test_distances_figure_draws_a_convergence_time_when_given():
    res = fake_result()
    labels = [t.get_text() for t in plots.distances_figure(
        res, convergence_time_s=2.5).axes[0].get_legend().texts]
    assert "converged at 2.50 s" in labels
    for none in (None, float("nan")):
        fig = plots.distances_figure(res, convergence_time_s=none)
        assert not any(t.get_text().startswith("converged")
                       for t in fig.axes[0].get_legend().texts)


def test_validation_note_does_not_overprint_the_axes():
    from types import SimpleNamespace

    t = np.linspace(0, 2, 50)
    x = np.tile(np.sin(t)[:, None], (1, 12))
    agree = [SimpleNamespace(nrmse_ts=0.01, nrmse_mujoco=0.02) for _ in range(12)]
    fig = plots.validation_figure(t, x, x, x, title="v", agreement=agree)
    renderer = _drawn(fig)
    note = fig.texts[0].get_window_extent(renderer)
    assert note.y0 >= 0 and note.x0 >= 0 and note.x1 <= fig.bbox.width
    for ax in fig.axes:
        assert not _overlap(note, ax.get_tightbbox(renderer)), ax.get_ylabel()


def test_distances_figure_shows_heights_against_the_leaders_plane():
    res = fake_result(z_ripple=0.0)
    state = res.state.copy()
    state[:, 2, POS[2]] -= 0.45  # follower 2 sits 45 cm below the leader's plane
    import dataclasses

    fig = plots.distances_figure(dataclasses.replace(res, state=state))
    ax = next(a for a in fig.axes if a.get_ylabel() == "height vs leader (cm)")
    lines = {line.get_label(): line.get_ydata() for line in ax.get_lines()}
    np.testing.assert_allclose(lines["follower 2"], -45.0, atol=1e-9)
    np.testing.assert_allclose(lines["follower 1"], 0.0, atol=1e-9)


# --- formats -----------------------------------------------------------------------------
MAGIC = {"png": b"\x89PNG", "pdf": b"%PDF"}


def _is_format(path, fmt) -> bool:
    head = path.read_bytes()[:200]
    return head.startswith(MAGIC[fmt]) if fmt in MAGIC else b"<svg" in head


@pytest.mark.slow  # draws and writes the three run figures (~3 s)
def test_run_figures_are_written_as_svg(tmp_path):
    # (PDF: test_write_run_takes_the_figure_format; PNG: every run and the tests above)
    out = tmp_path / "new"  # created
    files = plots.write_figures(fake_result(), out, fmt="svg")
    assert set(files) == {"trajectories", "distances", "inputs"}
    for path in files.values():
        assert path.suffix == ".svg" and _is_format(path, "svg"), path
    assert not list(out.glob(".*"))  # no temporary file left behind
    one = plots.save_figure(plots.inputs_figure(fake_result()), tmp_path / "u.png", fmt="pdf")
    assert _is_format(one, "pdf")  # an explicit format wins over the suffix


def test_write_run_takes_the_figure_format(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from quadformation import outputs
    from quadformation.metrics import compute_metrics

    def small(res, **kw):  # the plumbing, not the drawing (that is the slow test above)
        fig = Figure(figsize=(2, 2))
        fig.add_subplot().plot([0, 1])
        return fig

    for name in ("trajectories", "distances", "inputs"):
        monkeypatch.setattr(plots, f"{name}_figure", small)
    res = fake_result()
    w = outputs.write_run(res, compute_metrics(res), tmp_path, csv=False, figure_format="pdf")
    assert not w.errors
    assert _is_format(w.files["trajectories"], "pdf")
    assert not (tmp_path / "trajectories.png").exists()


def test_unknown_figure_format_names_the_accepted_ones():
    with pytest.raises(ValueError, match="png, svg, pdf"):
        plots.figure_format("jpeg")
    assert plots.figure_format(None, "a/b.svg") == "svg"
    assert plots.figure_format(None, "a/b.tmp") == "png"


def test_cli_figure_format_options_match_the_plots():
    from quadformation import cli
    from quadformation.sweeps import cli as sweep_cli

    assert sweep_cli.FIGURE_FORMATS == plots.FIGURE_FORMATS
    parser = cli._parser()
    assert parser.parse_args(["run", "x", "--figure-format", "svg"]).figure_format == "svg"
    assert parser.parse_args(["run", "x"]).figure_format == "png"
    assert parser.parse_args(["sweep", "gains", "--figure-format", "pdf"]).figure_format == "pdf"
    assert parser.parse_args(["sweep-plot", "d", "--figure-format", "svg"]).figure_format == "svg"
    with pytest.raises(SystemExit):
        parser.parse_args(["run", "x", "--figure-format", "gif"])


def test_public_api_has_figures_and_video():
    import quadformation as qf

    for name in ("run_figures", "write_figures", "trajectories_figure", "sweep_figures",
                 "write_sweep_figures", "render_result", "render_video", "render_saved_run",
                 "iter_frames", "VideoOptions", "FIGURE_FORMATS"):
        assert name in qf.__all__ and getattr(qf, name) is not None, name
    assert qf.write_figures is plots.write_figures
