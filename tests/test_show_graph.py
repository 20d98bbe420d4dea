"""The communication graph shown (quadformation/rendering/graph_view.py, decoration.py, hud.py,
replay.py): each update's edges rebuilt from the logged states and the [links] table drawn
again from the seed, against closed forms; edges drawn between the right drones in a
rendered frame and a faded one fainter; the HUD's lambda2 row clear of the other text;
distances.png's convergence line; the replay's edge entities. The default complete graph
without [links] adds nothing: today's video."""

from __future__ import annotations

import dataclasses
import math

import quadformation  # noqa: F401  (first: sets MUJOCO_GL before mujoco is imported)

import numpy as np
import pytest

from quadformation.rendering.annotation import annotation_for
from quadformation.rendering.graph_view import FADE_SECONDS, graph_view
from quadformation.rendering.hud import graph_row, hud_frames, hud_text
from quadformation.scenario import load_scenario

NAMES = ("leader", "follower1", "follower2", "follower3")
R = 1.5  # the x case's formation radius, m


def hover_state(sc, seconds: float = 2.0) -> np.ndarray:
    """(T, 4, 12) at the control rate: the leader at (1, 0, 2), each follower on the x
    case's target triangle of radius R, still."""
    T = int(round(seconds * sc.sim.control_rate)) + 1
    state = np.zeros((T, 4, 12))
    lead = np.array([1.0, 0.0, 2.0])
    for i in range(4):
        a = 2 * math.pi * (i - 1) / 3
        p = lead if i == 0 else lead + R * np.array([math.cos(a), math.sin(a), 0.0])
        state[:, i, 6], state[:, i, 8], state[:, i, 10] = p
    return state


def x_case(*overrides: str):
    return load_scenario("x", list(overrides))


# --- the graph rebuilt from the log ------------------------------------------------------
def test_the_default_graph_adds_nothing_to_the_video():
    """complete, [links] off: no graph (the frames and HUD of today); with [links] on, the
    leader's links alone, and no lambda2 row (it is 1 whatever the flight)."""
    sc = x_case()
    assert graph_view(sc, hover_state(sc)) is None
    assert annotation_for(sc, state=hover_state(sc)).graph is None
    lossy = x_case("links.leader_loss=0.2")
    view = graph_view(lossy, hover_state(lossy))
    assert view.leader_only and not view.shows_connectivity
    assert view.pairs.tolist() == [[0, 1], [0, 2], [0, 3]]


def test_a_ring_heard_by_follower1_is_its_table_and_its_lambda2():
    """Ring over the x case's three followers, the leader heard by follower 1 only: edges
    0-1 and the triangle 1-2-3; L + B = [[3, -1, -1], [-1, 2, -1], [-1, -1, 2]], whose
    smallest eigenvalue is 2 - sqrt(3) (the roots of l^2 - 4 l + 1 on (a, b, b))."""
    sc = x_case("graph.topology=ring", "graph.leader=first")
    view = graph_view(sc, hover_state(sc))
    assert view.pairs.tolist() == [[0, 1], [1, 2], [1, 3], [2, 3]]
    np.testing.assert_array_equal(view.strength, 1.0)
    np.testing.assert_array_equal(view.edges, 4)
    np.testing.assert_allclose(view.connectivity, 2 - math.sqrt(3), atol=1e-12)
    assert graph_row(view.topology, 4, view.connectivity[0]) == (
        "graph (ring)", "4 edges, lambda2 0.268")


def test_a_knn_graph_is_each_followers_nearest_made_two_way():
    """k = 1 on followers at x = 1, 2 and 4 m (leader 10 m off, heard by all): 1 and 2 pick
    each other, 3 picks 2; undirected, the pairs 1-2 and 2-3 and the leader's three. L + B
    is the path's Laplacian plus I, whose smallest eigenvalue is 1."""
    sc = x_case("graph.topology=knn", "graph.k=1")
    state = hover_state(sc, seconds=0.1)
    state[:, :, 6] = [0.0, 1.0, 2.0, 4.0]
    state[:, :, 8] = [10.0, 0.0, 0.0, 0.0]
    view = graph_view(sc, state)
    assert view.pairs.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]
    np.testing.assert_array_equal(view.edges, 5)
    np.testing.assert_allclose(view.connectivity, 1.0, atol=1e-12)


def test_an_edge_lost_to_the_range_fades_out_in_fade_seconds():
    """Range 2.7 m (the triangle's side is 2.60 m, R 1.5 m: everyone in range), the leader
    by the same rule; follower 3 jumps 20 m away at row k0: its three edges stay in the
    table until k0 and their strength then falls linearly, (W - 1 - (k - k0)) / W over the
    W = FADE_SECONDS x rate rows, to 0; lambda2 falls to 0 (follower 3 cut off)."""
    sc = x_case("graph.topology=range", "graph.range=2.7", "graph.leader=range")
    state = hover_state(sc)
    k0 = 200
    state[k0:, 3, 6] += 20.0
    view = graph_view(sc, state)
    assert view.pairs.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]
    W = int(round(FADE_SECONDS * sc.sim.control_rate))
    lost = [2, 4, 5]  # the pairs with follower 3
    kept = [0, 1, 3]
    np.testing.assert_array_equal(view.strength[:, kept], 1.0)
    np.testing.assert_array_equal(view.strength[:k0, lost], 1.0)
    k = np.arange(k0, k0 + W)
    expect = (W - 1 - (k - k0)) / W
    np.testing.assert_allclose(view.strength[k][:, lost], np.repeat(expect[:, None], 3, 1),
                               atol=1e-6)
    np.testing.assert_array_equal(view.strength[k0 + W - 1:, lost], 0.0)
    assert view.edges[k0 - 1] == 6 and view.edges[k0] == 3
    # the pinned Laplacian of all-to-all among 1, 2 and the leader: 1 (closed form of
    # the complete graph: the eigenvalues of L + I are 1 and n + 1)
    np.testing.assert_allclose(view.connectivity[:k0], 1.0, atol=1e-12)
    np.testing.assert_allclose(view.connectivity[k0:], 0.0, atol=1e-12)
    assert graph_row("range", 3, 0.0)[1] == "3 edges, lambda2 0 (cut off)"


def test_dropped_packets_make_an_edge_as_strong_as_its_delivery_rate():
    """[links] neighbour_loss 0.5 on a ring: a follower-follower edge's strength is the
    share of the last W updates whose packet (both ways, averaged) was delivered, read here
    straight from the flight's link table; over the flight it is 1 - loss; the leader's
    clean link stays at 1."""
    from quadformation.disturbances import feature_generators, link_table
    from quadformation.scenario import control_updates

    sc = x_case("graph.topology=ring", "graph.leader=first", "links.neighbour_loss=0.5")
    state = hover_state(sc, seconds=4.0)
    view = graph_view(sc, state)
    T = len(state)
    table = link_table(sc.links, control_updates(sc), 4, feature_generators(sc.seed)["links"],
                       dt=1.0 / sc.sim.control_rate)[:T]
    W = int(round(FADE_SECONDS * sc.sim.control_rate))
    k = np.arange(T)
    for e, (a, b) in enumerate(view.pairs):
        if a == 0:
            np.testing.assert_array_equal(view.strength[:, e], 1.0)
            continue
        fresh = ((table[:, a, b] == k).astype(float) + (table[:, b, a] == k)) / 2
        want = [fresh[max(0, j - W + 1):j + 1].mean() for j in range(T)]
        np.testing.assert_allclose(view.strength[:, e], want, atol=1e-6)
        assert abs(view.strength[W:, e].mean() - 0.5) < 0.05
        # 250 draws per window (two ways): 0.5 +- 6 standard deviations (0.032)
        assert ((view.strength[W:, e] > 0.3) & (view.strength[W:, e] < 0.7)).all()


# --- the HUD -------------------------------------------------------------------------------
@pytest.mark.parametrize("width, height", [(1280, 720), (640, 360), (1920, 1080)])
def test_the_lambda2_row_overlaps_no_other_text(width, height):
    """The busiest HUD (wind, a failure with its reason, and the graph's row): no two text
    boxes overlap, all inside the panel, the panel clear of the inset map
    (tests/test_hud_layout.py's checks)."""
    from test_hud_layout import FPS, _annotation, _check_layout, _log, _wide_font_layout

    from quadformation.rendering.frames import video_frame_times
    from quadformation.rendering.timebase import nearest_samples

    times, qpos, ref = _log()
    sc = x_case("graph.topology=range", "graph.range=2.7", "graph.leader=range")
    state = np.zeros((len(times), 4, 12))
    state[..., 6], state[..., 8], state[..., 10] = (qpos[..., 0], qpos[..., 1], qpos[..., 2])
    state[len(times) // 2:, 3, 6] += 20.0  # follower 3 cut off: the longest value
    view = graph_view(sc, state)
    wind = np.zeros((len(times), 4, 3))
    wind[..., 0] = 3.0
    ann = _annotation(ref, wind=wind, graph=view)
    t_frames = video_frame_times(times, FPS, ann)
    hud = hud_frames(times, qpos, nearest_samples(times, t_frames), t_frames, ann)
    labels, values = hud_text(hud, len(t_frames) - 1, ann)
    assert "graph (range)" in labels and "lambda2 0 (cut off)" in values
    assert labels.split("\n").index("graph (range)") == values.split("\n").index(
        "3 edges, lambda2 0 (cut off)")
    _check_layout(_wide_font_layout(labels, values, width, height), width, height)


# --- distances.png --------------------------------------------------------------------------
def test_distances_png_draws_the_runs_convergence_time(tmp_path, monkeypatch):
    """write_run hands the metric's convergence time to the figure: its legend says when."""
    from test_plots import fake_result

    from quadformation import outputs, plots
    from quadformation.metrics import compute_metrics

    drawn = []
    figure = plots.distances_figure

    def spy(res, **kw):
        fig = figure(res, **kw)
        drawn.append([t.get_text() for t in fig.axes[0].get_legend().texts])
        return fig

    monkeypatch.setattr(plots, "distances_figure", spy)
    for other in ("plot_trajectories", "plot_inputs", "plot_disturbances"):  # not under test
        monkeypatch.setattr(plots, other, lambda res, path, fmt=None: path.write_bytes(b""))
    res = fake_result()
    metrics = dataclasses.replace(compute_metrics(res), convergence_time_s=2.5)
    w = outputs.write_run(res, metrics, tmp_path, csv=False)
    assert not w.errors and (tmp_path / "distances.png").stat().st_size > 10_000
    assert "converged at 2.50 s" in drawn[0]


# --- the replay -------------------------------------------------------------------------------
def test_the_replay_holds_the_graphs_edges_and_clears_a_lost_one(tmp_path):
    pytest.importorskip("rerun", reason="rerun-sdk not installed (the 'replay' extra)")
    from test_replay import column, fake_run, read_back, seconds

    from quadformation.replay import write_replay

    res = fake_run(seconds=2.0, hz=250.0)
    sc = x_case("graph.topology=range", "graph.range=2.9", "graph.leader=range")
    state = res.state.copy()
    k0 = 250  # at 1 s follower 3 leaves
    state[k0:, 3, 6] += 20.0
    qpos = res.qpos.copy()
    qpos[k0:, 3, 0] += 20.0
    ents = read_back(write_replay(dataclasses.replace(res, scenario=sc, state=state,
                                                      qpos=qpos), tmp_path / "g.rrd"))
    links = {e for e in ents if e.startswith("/world/links/")}
    assert links == {f"/world/links/{a}-{b}" for a, b in (
        ("leader", "follower1"), ("leader", "follower2"), ("leader", "follower3"),
        ("follower1", "follower2"), ("follower1", "follower3"), ("follower2", "follower3"))}
    batches = ents["/world/links/follower1-follower3"][1]
    t = seconds(batches)
    strips = column(batches, "LineStrips3D:strips")
    assert len(strips) == len(t)
    drawn = np.array([bool(s) for s in strips])
    fade_end = 1.0 + FADE_SECONDS
    assert drawn[t < 1.0].all() and not drawn[t > fade_end].any()
    alpha = [c[0] & 0xFF for c in column(batches, "LineStrips3D:colors") if c]
    assert alpha[0] == 255 and min(alpha) < 128  # fading before it is cleared
    kept = ents["/world/links/follower1-follower2"][1]
    assert all(column(kept, "LineStrips3D:strips"))
    # lambda2 over time: 1 (everyone in range of everyone), then 0 (follower 3 cut off)
    t_lambda = seconds(ents["/graph/lambda2"][1])
    lam = np.array(column(ents["/graph/lambda2"][1], "Scalars:scalars"), float).ravel()
    np.testing.assert_allclose(lam[t_lambda < 1.0], 1.0, atol=1e-12)
    np.testing.assert_allclose(lam[t_lambda >= 1.0], 0.0, atol=1e-12)
    edges = np.array(column(ents["/graph/edges"][1], "Scalars:scalars"), float).ravel()
    assert set(edges[t_lambda < 1.0]) == {6.0} and set(edges[t_lambda >= 1.0]) == {3.0}


def test_the_replay_of_the_default_graph_keeps_the_leaders_links(tmp_path):
    pytest.importorskip("rerun", reason="rerun-sdk not installed (the 'replay' extra)")
    from test_replay import read_back, fake_run

    from quadformation.replay import write_replay

    ents = read_back(write_replay(fake_run(seconds=0.5), tmp_path / "x.rrd"))
    assert {e for e in ents if e.startswith("/world/links/")} == {
        f"/world/links/leader-{n}" for n in NAMES[1:]}


# --- rendered frames ----------------------------------------------------------------------
#: a folder to write the frames into, to look at them (tests write nothing by default)
SAVE_FRAMES = __import__("os").environ.get("QF_SAVE_TEST_FRAMES", "")
PLAIN = dict(width=320, height=240, fps=10.0, camera="top", hud=False, legend=False,
             trails=False, drop_lines=False, path_ahead=0.0, target_circle=False)


def top_view(sc, state: np.ndarray, ann, **options):
    """A log of ``state`` seen by the ``top`` camera (PLAIN options, updated with
    ``options``): (frame(annotation, **options) -> the last frame (H, W, 3) int, a function
    projecting world points (K, 3) m to that frame's px (from the bottom-left), and the
    renderer to close)."""
    from quadformation.rendering import FrameRenderer, VideoOptions, project, render_scene
    from quadformation.rendering.frames import _checked, _plan

    times = np.arange(len(state)) / sc.sim.control_rate
    qpos = np.zeros(state.shape[:2] + (7,))
    qpos[..., 0], qpos[..., 1], qpos[..., 2] = state[..., 6], state[..., 8], state[..., 10]
    qpos[..., 3] = 1.0
    scene = render_scene(sc, (PLAIN["width"], PLAIN["height"]))
    base = VideoOptions(**{**PLAIN, **options})
    t_log, q_log, a_log = _checked(scene, times, qpos, base, ann)
    path = _plan(scene, t_log, q_log, base, a_log).cams[0][0]  # the view of every frame
    renderer = FrameRenderer()

    def frame(annotation, **kw):
        return renderer.frame(scene, times, qpos, annotation=annotation,
                              options=dataclasses.replace(base, **kw)).astype(int)

    def to_px(points: np.ndarray) -> np.ndarray:
        return project(points, lookat=path.lookat[-1], distance=path.distance[-1],
                       azimuth=path.azimuth, elevation=path.elevation,
                       fovy=float(scene.model.vis.global_.fovy), width=PLAIN["width"],
                       height=PLAIN["height"])

    return frame, to_px, renderer


@pytest.fixture(scope="module")
def ring_frames():
    """A hover of the x case on a ring heard by follower 1, seen from the top; a frame
    of it with the graph's edges, and the pixels where each drone pair's segment runs."""
    sc = x_case("graph.topology=ring", "graph.leader=first")
    state = hover_state(sc, seconds=1.0)
    ann = annotation_for(sc, names=NAMES, state=state)
    frame, to_px, renderer = top_view(sc, state, ann)
    yield ann, to_px(state[-1][:, [6, 8, 10]]), frame
    renderer.close()


def _along(image_diff: np.ndarray, px: np.ndarray, a: int, b: int) -> np.ndarray:
    """The largest per-pixel difference within 2 px of points 30..70 % along the segment
    from drone a to drone b (image rows from the top; px from the bottom-left)."""
    h = image_diff.shape[0]
    out = []
    for s in np.linspace(0.3, 0.7, 9):
        x, y = px[a] + s * (px[b] - px[a])
        r, c = int(round(h - 1 - y)), int(round(x))
        out.append(image_diff[r - 2:r + 3, c - 2:c + 3].max())
    return np.array(out)


@pytest.mark.render
def test_a_ring_frame_draws_its_edges_between_the_right_drones(ring_frames):
    ann, px, frame = ring_frames
    bare = frame(ann, links=False)
    drawn = frame(ann)
    if SAVE_FRAMES:
        import imageio.v2 as imageio

        imageio.imwrite(f"{SAVE_FRAMES}/ring.png", drawn.astype(np.uint8))
    diff = np.abs(drawn - bare).max(axis=-1)
    for a, b in ann.graph.pairs:  # 0-1, 1-2, 1-3, 2-3: drawn
        assert (_along(diff, px, a, b) > 40).all(), (a, b)
    for b in (2, 3):  # the leader's links to followers that do not hear it: not drawn
        assert (_along(diff, px, 0, b) < 8).all(), b
    # the default graph's frame draws the leader's three links, not the triangle
    diff = np.abs(frame(dataclasses.replace(ann, graph=None)) - bare).max(axis=-1)
    for b in (1, 2, 3):
        assert (_along(diff, px, 0, b) > 40).all(), b
    assert (_along(diff, px, 2, 3) < 8).all()


@pytest.mark.render
def test_a_dropped_link_is_drawn_faded_and_a_lost_one_not_at_all(ring_frames):
    ann, px, frame = ring_frames
    bare = frame(ann, links=False)
    e = [tuple(p) for p in ann.graph.pairs.tolist()].index((2, 3))

    def with_strength(s: float) -> np.ndarray:
        strength = ann.graph.strength.copy()
        strength[:, e] = s
        graph = dataclasses.replace(ann.graph, strength=strength)
        return np.abs(frame(dataclasses.replace(ann, graph=graph)) - bare).max(axis=-1)

    full, faded, lost = with_strength(1.0), with_strength(0.25), with_strength(0.0)
    assert (_along(faded, px, 2, 3) > 5).all()
    assert (_along(faded, px, 2, 3) < 0.6 * _along(full, px, 2, 3)).all()
    assert (_along(lost, px, 2, 3) < 3).all()
    for a, b in ((0, 1), (1, 2), (1, 3)):  # the other edges as they were
        np.testing.assert_array_equal(_along(faded, px, a, b), _along(full, px, a, b))


# --- the target shape -----------------------------------------------------------------------
LINE = [[1.5, 0.0, 0.0], [-1.5, 0.0, 0.0], [-3.0, 0.0, 0.0]]


def line_state(sc, turn: float) -> np.ndarray:
    """(T, 4, 12): the leader at (1, 0, 2), the followers on LINE turned ``turn`` rad about it."""
    state = hover_state(sc, seconds=0.2)
    c, s = math.cos(turn), math.sin(turn)
    for i, (x, y, z) in enumerate(LINE, start=1):
        state[:, i, 6] = 1.0 + c * x - s * y
        state[:, i, 8] = s * x + c * y
        state[:, i, 10] = 2.0 + z
    return state


def test_a_declared_target_is_drawn_where_the_metrics_fit_it():
    """Offsets mode declares its offsets as the target: the slots are the leader plus the
    offsets turned about it to fit the followers (the formation metrics' fit), here exactly
    where followers on the line turned 30 deg are; potential fields declare none (the
    inset's polygon of radius R, as today)."""
    from quadformation.rendering.annotation import target_slots

    sc = x_case("formation.mode=offsets", f"formation.offsets={LINE}")
    state = line_state(sc, math.radians(30))
    slots = target_slots(sc, state)
    assert slots.shape == (len(state), 3, 3)
    np.testing.assert_allclose(slots, state[:, 1:][..., [6, 8, 10]], atol=1e-9)
    assert target_slots(x_case(), hover_state(x_case())) is None
    assert annotation_for(x_case(), state=hover_state(x_case())).target_slots is None


@pytest.mark.render
def test_the_target_slots_are_drawn_in_the_main_view():
    """Followers off their slots (the line turned 30 deg, the followers left on the
    triangle): a frame draws a sphere at each slot, nothing where there is none."""
    sc = x_case("formation.mode=offsets", f"formation.offsets={LINE}")
    state = hover_state(sc, seconds=0.2)
    # slots inside the view the top camera fits to the drones: a "T" turned 30 deg
    turn = math.radians(30)
    rot = np.array([[math.cos(turn), -math.sin(turn), 0], [math.sin(turn), math.cos(turn), 0],
                    [0, 0, 1]])
    shape = np.array([[0.8, 0, 0], [-0.8, 0, 0], [0, 0.8, 0]]) @ rot.T
    slots = np.broadcast_to(np.array([1.0, 0.0, 2.0]) + shape, (len(state), 3, 3)).copy()
    ann = dataclasses.replace(annotation_for(sc, names=NAMES), target_slots=slots)
    frame, to_px, renderer = top_view(sc, state, ann, target_circle=True)
    try:
        with_slots = frame(ann)
        without = frame(dataclasses.replace(ann, target_slots=None))
    finally:
        renderer.close()
    if SAVE_FRAMES:
        import imageio.v2 as imageio

        imageio.imwrite(f"{SAVE_FRAMES}/slots.png", with_slots.astype(np.uint8))
    diff = np.abs(with_slots - without).max(axis=-1)
    px = to_px(slots[-1])
    for x, y in px:
        r, c = int(round(239 - y)), int(round(x))
        assert diff[r - 1:r + 2, c - 1:c + 2].max() > 40, (x, y)
    changed = np.argwhere(diff > 10)  # and nowhere else: every change near a slot
    near = np.min(np.hypot(changed[:, 1, None] - px[None, :, 0],
                           239 - changed[:, 0, None] - px[None, :, 1]), axis=1)
    assert near.max() < 12


def test_a_formation_too_large_to_draw_shows_lambda2_and_no_links():
    """More than TABLES_KEPT_MAX followers on a ring: no pairs (no edges drawn, and not
    the leader's links either: they are not its graph), edges not counted, lambda2 of
    L_ring + I, whose smallest eigenvalue is 1 (the ring's Laplacian has 0)."""
    from quadformation.formations.graph import TABLES_KEPT_MAX

    n = TABLES_KEPT_MAX + 1
    ring = [[1.0 + 6 * math.cos(2 * math.pi * i / n), 6 * math.sin(2 * math.pi * i / n), 2.0]
            for i in range(n)]
    sc = x_case(f"formation.followers={ring}", "graph.topology=ring")
    state = np.zeros((5, n + 1, 12))
    state[..., 6], state[..., 8], state[..., 10] = np.moveaxis(sc.initial_positions, -1, 0)
    view = graph_view(sc, state)
    assert view.pairs.shape == (0, 2) and view.strength.shape == (5, 0)
    np.testing.assert_array_equal(view.edges, -1)
    np.testing.assert_allclose(view.connectivity, 1.0, atol=1e-9)
    assert graph_row("ring", -1, 1.0) == ("graph (ring)", "lambda2 1.000")
