"""The communication graph ([graph]): static tables and their pinned Laplacians against
closed forms, the grid's knn and range tables against an all-pairs scan, and flights on
sparse graphs."""

import math

import numpy as np
import pytest

from quadformation.config.graph import GraphSection
from quadformation.formations import graph


def rows_of(section, n_drones):
    arrays = graph.graph_arrays(section, n_drones)
    return [list(arrays.nbr[i, :arrays.count[i]]) for i in range(n_drones)], arrays


def spectrum(section, n):
    (_, arrays) = rows_of(section, n + 1)
    return np.linalg.eigvalsh(graph.pinned_laplacian(arrays.nbr, arrays.count))


@pytest.mark.parametrize("n", [1, 2, 3, 6, 9])
def test_complete_graph_pinned_laplacian_is_nI_minus_J_plus_I(n):
    """Every follower hears the n - 1 others and the leader: L + B = (n + 1) I - J, whose
    eigenvalues are 1 (the all-ones vector) and n + 1 (n - 1 times)."""
    got = spectrum(GraphSection(), n)
    np.testing.assert_allclose(got, [1.0] + [n + 1.0] * (n - 1), atol=1e-12)
    rows, arrays = rows_of(GraphSection(), n + 1)
    assert rows[0] == [] and all(rows[i] == [j for j in range(n + 1) if j != i]
                                 for i in range(1, n + 1))
    assert graph.connectivity(arrays.nbr, arrays.count) == pytest.approx(1.0)


@pytest.mark.parametrize("n", [2, 4, 7])
def test_path_pinned_at_one_end_has_the_dirichlet_neumann_spectrum(n):
    """A path whose first follower alone hears the leader: L + B is tridiagonal with
    diagonal (2, ..., 2, 1), eigenvalues 2 - 2 cos((2k - 1) pi / (2n + 1)), k = 1..n."""
    got = spectrum(GraphSection(topology="path", leader="first"), n)
    k = np.arange(1, n + 1)
    np.testing.assert_allclose(got, np.sort(2 - 2 * np.cos((2 * k - 1) * np.pi / (2 * n + 1))),
                               atol=1e-12)


@pytest.mark.parametrize("n", [3, 5, 8])
def test_ring_and_path_with_every_follower_pinned_are_their_laplacians_plus_one(n):
    ring = spectrum(GraphSection(topology="ring"), n)
    k = np.arange(n)
    np.testing.assert_allclose(ring, np.sort(1 + 2 - 2 * np.cos(2 * np.pi * k / n)), atol=1e-12)
    path = spectrum(GraphSection(topology="path"), n)
    np.testing.assert_allclose(path, np.sort(1 + 2 - 2 * np.cos(np.pi * k / n)), atol=1e-12)


def test_star_hears_the_leader_only_and_a_cut_off_follower_has_zero_connectivity():
    rows, arrays = rows_of(GraphSection(topology="star"), 5)
    assert rows[1:] == [[0]] * 4
    np.testing.assert_allclose(spectrum(GraphSection(topology="star"), 4), 1.0)
    cut = GraphSection(topology="edges", edges=[[1, 0], [2, 1]], leader="listed")
    rows, arrays = rows_of(cut, 4)  # follower 3 hears nobody
    assert rows == [[], [0, 2], [1], []]
    assert graph.connectivity(arrays.nbr, arrays.count) == pytest.approx(0.0, abs=1e-12)


def test_directed_edges_keep_their_direction_and_connectivity_drops_it():
    sec = GraphSection(topology="edges", edges=[[1, 0], [2, 1], [3, 2]], directed=True,
                       leader="listed")
    rows, arrays = rows_of(sec, 4)
    assert rows == [[], [0], [1], [2]]
    # the two-way path pinned at one end: 2 - 2 cos(pi / 7)
    assert graph.connectivity(arrays.nbr, arrays.count) == pytest.approx(
        2 - 2 * math.cos(math.pi / 7))


def test_bad_graph_sections_are_refused_naming_the_keys():
    from quadformation.config.fields import FieldError

    with pytest.raises(FieldError, match="leader = 'range' picks the leader"):
        GraphSection(topology="ring", leader="range")
    with pytest.raises(FieldError, match="needs an edges list"):
        GraphSection(topology="edges")
    with pytest.raises(FieldError, match="pairs of whole numbers"):
        GraphSection(topology="edges", edges=[[1, 0.5]])
    with pytest.raises(ValueError, match="drone 7 does not exist"):
        graph.graph_arrays(GraphSection(topology="edges", edges=[[1, 7]]), 4)


def _grid_rows(section, positions):
    N = len(positions)
    x = np.zeros((N, 12))
    x[:, [6, 8, 10]] = positions
    arrays = graph.graph_arrays(section, N)
    graph.rebuild(x, graph.graph_params(section), arrays)
    return [list(arrays.nbr[i, :arrays.count[i]]) for i in range(N)]


def _clouds():
    rng = np.random.default_rng(7)
    yield rng.uniform(-5, 5, (40, 3))                     # a 3-D cloud
    flat = rng.uniform(-20, 20, (120, 3))
    flat[:, 2] = 2.0                                      # a planar swarm
    yield flat
    lattice = np.stack(np.meshgrid(np.arange(6.0), np.arange(5.0), [0.0, 1.0]),
                       -1).reshape(-1, 3)                 # points on cell boundaries, ties
    yield lattice
    yield np.vstack([lattice, lattice[:7]])               # coincident drones
    yield np.vstack([rng.normal(0, 0.3, (30, 3)), [[200.0, 0, 0]]])  # one far away
    yield rng.uniform(0, 1, (3, 3))


@pytest.mark.parametrize("k", [1, 2, 6])
@pytest.mark.parametrize("directed", [False, True])
@pytest.mark.parametrize("leader", ["all", "range", "first"])
def test_knn_grid_equals_the_all_pairs_scan(k, directed, leader):
    """Ties broken by index in both: the grid finds exactly the k nearest by (d^2, j)."""
    for p in _clouds():
        sec = GraphSection(topology="knn", k=k, directed=directed, leader=leader)
        assert _grid_rows(sec, p) == graph.brute_force_rows(p, sec)


@pytest.mark.parametrize("r", [0.5, 1.0, 2.0, 7.5])
@pytest.mark.parametrize("leader", ["all", "range", "first"])
def test_range_grid_equals_the_all_pairs_scan(r, leader):
    """Every drone within range, the lattice's neighbours at exactly range included."""
    for p in _clouds():
        sec = GraphSection(topology="range", range=r, leader=leader)
        assert _grid_rows(sec, p) == graph.brute_force_rows(p, sec)


def test_the_grid_search_visits_a_few_cells_not_every_pair():
    """At 2000 drones on a plane the knn rebuild is far below an all-pairs scan's cost
    (N^2 = 4e6 distance evaluations): counted, not timed."""
    rng = np.random.default_rng(3)
    p = rng.uniform(-50, 50, (2000, 3))
    p[:, 2] = 1.0
    x = np.zeros((len(p), 12))
    x[:, [6, 8, 10]] = p
    sec = GraphSection(topology="knn", k=6)
    arrays = graph.graph_arrays(sec, len(p))
    evaluated = graph.rebuild(x, graph.graph_params(sec), arrays)
    assert 6 * len(p) <= evaluated < 40 * len(p)
    sec = GraphSection(topology="range", range=2.0)
    arrays = graph.graph_arrays(sec, len(p))
    assert graph.rebuild(x, graph.graph_params(sec), arrays) < 20 * len(p)


# --- the graph in the loop ------------------------------------------------------------------
def _fly(over):
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    # five followers starting on a circle of 0.8 m, closer than d: the repulsion acts
    a = 2 * np.pi * np.arange(5) / 5
    start = [[1 + 0.8 * math.cos(v), 0.8 * math.sin(v), 2.0] for v in a]
    return simulate(load_scenario("x", ["sim.duration=2", "sim.final_window=1",
                                        f"formation.followers={start}", *over]), progress=False)


def test_a_knn_or_range_graph_that_holds_everyone_flies_the_complete_graphs_bits():
    """Rebuilt every update, the same neighbour sets in the same order: the same sums."""
    complete = _fly([])
    for over in (["graph.topology=knn", "graph.k=4"],
                 ["graph.topology=range", "graph.range=100"],
                 ["graph.topology=edges", "graph.edges=[[1, 2], [1, 3], [1, 4], [1, 5], "
                  "[2, 3], [2, 4], [2, 5], [3, 4], [3, 5], [4, 5]]"]):
        got = _fly(over)
        assert got.status == "completed"
        np.testing.assert_array_equal(got.state, complete.state)
    sparse = _fly(["graph.topology=knn", "graph.k=1"])
    assert not np.array_equal(sparse.ref, complete.ref)


def test_a_follower_reads_only_its_neighbours_rows_as_their_links_delivered_them():
    """sense_step (un-compiled, with a plain-Python strategy that records what it is given):
    follower i gets its own row and its neighbours' from the link table, every other row
    untouched; its neighbour list is the graph's."""
    from quadformation import batch, loop
    from quadformation.jit import uncompiled
    from quadformation.layout import NX
    from quadformation.scenario import load_scenario
    from quadformation.sim import allocate_log

    sc = load_scenario("x", ["sim.duration=1", "sim.final_window=0.5", "formation.followers=[]",
                             "formation.n_followers=4", "graph.topology=ring",
                             "graph.leader=first", "links.neighbour_delay=0.02",
                             "links.neighbour_loss=0.3", "links.leader_delay=0.04"])
    w = batch._world(sc)
    N = 5
    log = allocate_log(len(w.t), N, w.law.log_size, measured=False)
    log.state[:] = np.random.default_rng(1).normal(size=log.state.shape)  # earlier rows
    qpos = np.zeros((N, 7))
    qpos[:, 3] = 1.0
    qpos[:, :3] = sc.initial_positions
    qvel = np.zeros((N, 6))
    seen = np.full((N, NX), np.nan)
    calls = []

    def recorder(params, i, t, x, nbr, state, ref):
        calls.append((i, t, x.copy(), list(nbr)))
        ref[:] = 0.0

    k = 20
    status, _ = uncompiled(loop.sense_step)(k, qpos, qvel, recorder, w.formation.params,
                                            w.consts, w.tables, log, seen)
    assert status == loop.OK
    rows = {1: [0, 2, 4], 2: [1, 3], 3: [2, 4], 4: [1, 3]}
    links = w.tables.links
    for i, t, x, nbr in calls:
        assert nbr == rows[i] and t == pytest.approx(k / sc.sim.control_rate)
        for s in [i] + nbr:
            np.testing.assert_array_equal(x[s], log.state[links[k, i, s], s])
    assert len({int(links[k, 1, s]) for s in (0, 2, 4)}) > 1  # delays and losses differ
    assert np.isnan(calls[0][2][3]).all()  # follower 1 never saw follower 3's row
