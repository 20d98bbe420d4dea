"""Metrics against hand-made trajectories with closed-form answers."""

import itertools
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.optimize import linear_sum_assignment
from scipy.spatial.transform import Rotation

from quadformation import metrics, shapefit
from quadformation.formation import polygon_offsets
from quadformation.frames import NX, PHI, POS, THETA
from quadformation.metrics import compute_metrics, neighbour_spread, rigid_fit
from quadformation.scenario import scenario_from_dict
from quadformation.sim import SimResult

R = 1.5
LEADER = np.array([1.0, 0.0, 2.0])


def result(positions: np.ndarray, *, n: int, dt: float = 0.1, window: float = 1.0,
           mode: str = "potential", radius: float = R) -> SimResult:
    """A SimResult whose drones sit at ``positions`` (T, 1 + n, 3); everything else zero."""
    T = len(positions)
    sc = scenario_from_dict({"formation": {"n_followers": n, "mode": mode, "radius": radius},
                             "sim": {"duration": (T - 1) * dt, "final_window": window}},
                            source="<test>")
    state = np.zeros((T, 1 + n, NX))
    state[:, :, POS] = positions
    ref = np.zeros_like(state)
    ref[:, 0, POS] = positions[:, 0]
    z4 = np.zeros((T, 1 + n, 4))
    return SimResult(scenario=sc, t=np.arange(T) * dt, state=state,
                     qpos=np.zeros((T, 1 + n, 7)), qvel=np.zeros((T, 1 + n, 6)), ref=ref,
                     u=z4, thrust=z4, rotor_speed=z4, rotor_speed_cmd=z4,
                     saturated=z4.astype(bool), law_log=np.zeros((T, 1 + n, 9)),
                     status="completed", message="", wall_time_s=1.0)


def hold(rel: np.ndarray, T: int = 11) -> np.ndarray:
    """(T, 1 + n, 3): the leader at LEADER and followers at LEADER + rel, held still."""
    frame = np.vstack([LEADER, LEADER + rel])
    return np.repeat(frame[None], T, axis=0)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7])
def test_a_perfect_polygon_in_any_orientation_and_order_fits_exactly(n):
    rng = np.random.default_rng(n)
    V = polygon_offsets(R, n)
    Q = Rotation.random(30, random_state=n).as_matrix()
    order = np.array([rng.permutation(n) for _ in range(30)])
    rel = np.einsum("tij,tnj->tni", Q, V[order])
    fit = rigid_fit(rel, V)
    np.testing.assert_allclose(fit.residual, 0.0, atol=1e-12)
    if n >= 3:
        np.testing.assert_allclose(neighbour_spread(rel, fit, V), 0.0, atol=1e-12)


def test_metrics_of_a_perfect_tilted_square_are_zero():
    rel = Rotation.from_euler("xyz", [20, -35, 70], degrees=True).apply(polygon_offsets(R, 4))
    m = compute_metrics(result(hold(rel[[2, 0, 3, 1]]), n=4))
    for value in (m.shape_residual_max_m, m.shape_residual_rms_m, m.neighbour_spread_m,
                  m.formation_radius_error_m, m.neighbour_distance_error_m,
                  m.radius_error_worst_m, m.radius_error_rms_m, m.neighbour_error_worst_m,
                  m.neighbour_error_rms_m):
        assert value == pytest.approx(0.0, abs=1e-12)


def test_a_uniformly_scaled_polygon_leaves_the_scale_error():
    eps = 0.02
    m = compute_metrics(result(hold((1 + eps) * polygon_offsets(R, 5)), n=5))
    assert m.shape_residual_max_m == pytest.approx(R * eps, rel=1e-9)
    assert m.shape_residual_rms_m == pytest.approx(R * eps, rel=1e-9)
    assert m.formation_radius_error_m == pytest.approx(R * eps, rel=1e-9)
    assert m.neighbour_distance_error_m == pytest.approx(2 * R * math.sin(math.pi / 5) * eps,
                                                         rel=1e-9)
    assert m.neighbour_spread_m == pytest.approx(0.0, abs=1e-12)


def test_one_vertex_pushed_out_radially():
    # by symmetry the best rotation stays the identity: residual sqrt(e^2 / n)
    e = 0.1
    rel = polygon_offsets(R, 4)
    rel[0] *= 1 + e / R
    fit = rigid_fit(rel[None], polygon_offsets(R, 4))
    assert fit.residual[0] == pytest.approx(e / 2, rel=1e-9)


def test_a_rectangle_is_not_a_square():
    # vertices at +-t and pi +-t on the circle: edges 2R sin t and 2R cos t; each vertex
    # is |pi/4 - t| of arc from the square's, a chord of 2R sin(|pi/4 - t| / 2)
    t = np.deg2rad(30.0)
    a = np.array([t, np.pi - t, np.pi + t, -t])
    rel = np.stack([R * np.cos(a), R * np.sin(a), np.zeros(4)], axis=-1)
    m = compute_metrics(result(hold(rel), n=4))
    assert m.shape_residual_max_m == pytest.approx(2 * R * math.sin((math.pi / 4 - t) / 2),
                                                   rel=1e-9)
    assert m.neighbour_spread_m == pytest.approx(2 * R * (math.cos(t) - math.sin(t)), rel=1e-9)
    assert m.formation_radius_error_m == pytest.approx(0.0, abs=1e-12)


def test_a_tetrahedron_is_not_a_square_even_though_every_pair_is_farther_than_d():
    # Four followers on a regular tetrahedron of circumradius R: every pair 2.45 m apart,
    # above d = 2.12 m, so the potential is zero there. The fit must see it; its optimum is
    # checked against an independent search over all 24 matchings (scipy's Kabsch).
    tet = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) * R / math.sqrt(3)
    V = polygon_offsets(R, 4)
    best = min(Rotation.align_vectors(tet, V[list(p)])[1] for p in
               itertools.permutations(range(4)))  # rssd: sqrt(sum of squared distances)
    m = compute_metrics(result(hold(tet), n=4))
    assert m.shape_residual_max_m == pytest.approx(best / 2, rel=1e-9)
    assert m.shape_residual_max_m > 0.3
    assert m.formation_radius_error_m == pytest.approx(0.0, abs=1e-12)


def test_single_follower():
    m = compute_metrics(result(hold(np.array([[0.0, R + 0.05, 0.0]])), n=1))
    assert m.shape_residual_max_m == pytest.approx(0.05, rel=1e-9)
    assert math.isnan(m.neighbour_spread_m) and math.isnan(m.neighbour_error_rms_m)


def test_whole_flight_worst_and_rms_beside_the_final_window():
    # radius R + a for the first 10 samples, R for the last 10: worst a, RMS a / sqrt(2),
    # final window (the last 5 samples) exact
    a = 0.2
    V = polygon_offsets(R, 3)
    pos = np.concatenate([hold((1 + a / R) * V, 10), hold(V, 10)])
    m = compute_metrics(result(pos, n=3, dt=0.1, window=0.4))
    assert m.radius_error_worst_m == pytest.approx(a, rel=1e-9)
    assert m.radius_error_rms_m == pytest.approx(a / math.sqrt(2), rel=1e-9)
    d = 2 * R * math.sin(math.pi / 3)
    assert m.neighbour_error_worst_m == pytest.approx(d * a / R, rel=1e-9)
    assert m.neighbour_error_rms_m == pytest.approx(d * a / R / math.sqrt(2), rel=1e-9)
    assert m.formation_radius_error_m == pytest.approx(0.0, abs=1e-12)
    assert m.shape_residual_max_m == pytest.approx(0.0, abs=1e-12)


def test_offsets_mode_fits_the_offsets_shape():
    # the default offsets are the polygon too; a perfect polygon fits it exactly
    m = compute_metrics(result(hold(polygon_offsets(R, 3, phase=0.3)), n=3, mode="offsets"))
    assert m.shape_residual_max_m == pytest.approx(0.0, abs=1e-12)


def test_huge_and_non_finite_positions_give_no_error():
    # a diverged flight: the fit is scale-free (no overflow) and skips non-finite samples
    V = polygon_offsets(R, 3)
    fit = rigid_fit(1e300 * V[None], 1e300 * V)
    assert fit.residual[0] == pytest.approx(0.0, abs=1e288)
    rel = np.stack([V, V * np.nan, 1.1 * V])
    fit = rigid_fit(rel, V)
    assert fit.residual[0] == pytest.approx(0.0, abs=1e-12) and np.isnan(fit.residual[1])
    assert fit.residual[2] == pytest.approx(0.1 * R, rel=1e-9)


# --- the vectorized pieces against independent references -------------------------------
def best_matchings(cost: np.ndarray) -> tuple[float, list[tuple[int, ...]]]:
    """The least total cost of a matching of rows to columns of cost (n, n) and every
    matching within 1e-9 of it, by trying all n! of them."""
    n = len(cost)
    totals = {p: float(cost[np.arange(n), list(p)].sum())
              for p in itertools.permutations(range(n))}
    best = min(totals.values())
    return best, [p for p, v in totals.items() if v <= best + 1e-9 * (1 + abs(best))]


costs = st.integers(1, 6).flatmap(lambda n: st.integers(1, 4).flatmap(
    lambda T: hnp.arrays(np.float64, (n, n, T), elements=st.floats(0.0, 100.0, width=16))))


@settings(max_examples=300, deadline=None)
@given(cost=costs)
def test_the_vectorized_assignment_is_scipys_optimum(cost):
    # small floats (width 16) make ties common: then any optimal matching will do
    vertex = shapefit._assign(cost.copy())
    n, _, T = cost.shape
    for t in range(T):
        c = cost[:, :, t]
        rows, cols = linear_sum_assignment(c)
        best, optimal = best_matchings(c)
        assert sorted(vertex[:, t]) == list(range(n))  # a matching
        assert c[np.arange(n), vertex[:, t]].sum() == pytest.approx(c[rows, cols].sum(),
                                                                    rel=1e-12, abs=1e-12)
        if len(optimal) == 1:  # a unique optimum: the same matching as scipy's
            np.testing.assert_array_equal(vertex[:, t], cols)


@pytest.mark.parametrize("n", [3, 4, 5, 7, 9])
def test_every_path_of_the_assignment_matches_scipy(n):
    # near-uniform costs: the nearest vertices collide in most samples, which go to the
    # permutation search (n <= 4) or to scipy (n > 4); in the first 20 each follower's own
    # vertex is the nearest, which certifies that matching
    rng = np.random.default_rng(n)
    cost = 1.0 + 0.01 * rng.random((n, n, 200))
    cost[:, :, :20] = rng.random((n, n, 20)) + 10.0 * (1.0 - np.eye(n))[:, :, None]
    nearest = cost.argmin(axis=1)
    assert (np.sort(nearest, axis=0) != np.arange(n)[:, None]).any(axis=0).sum() >= 130
    vertex = shapefit._assign(cost.copy())
    for t in range(cost.shape[2]):
        np.testing.assert_array_equal(vertex[:, t], linear_sum_assignment(cost[:, :, t])[1])


def align(P: np.ndarray, V: np.ndarray) -> np.ndarray:
    """(3, 3) scipy's rotation R minimizing sum_i |P_i - R V_i|^2; P, V: (n, 3)."""
    with warnings.catch_warnings():  # straight shapes: the rotation about the line is free
        warnings.simplefilter("ignore", UserWarning)
        return Rotation.align_vectors(P, V)[0].as_matrix()


def shapes(rng):
    """Flat (level, tilted), straight and 3-D target shapes, as the fit sees them."""
    tilt = Rotation.from_euler("xy", [30, -50], degrees=True)
    return {"level polygon": polygon_offsets(R, 5),
            "level random": np.c_[rng.normal(size=(4, 2)), np.zeros(4)],
            "tilted random": tilt.apply(np.c_[rng.normal(size=(6, 2)), np.zeros(6)]),
            "straight": np.outer(rng.normal(size=4), [0.3, -0.8, 0.5]),
            "single": np.array([[0.0, R, 0.0]]),
            "3-D": rng.normal(size=(5, 3))}


@pytest.mark.parametrize("kind", ["level polygon", "level random", "tilted random",
                                  "straight", "single", "3-D"])
def test_the_batched_rotations_equal_scipys_align_vectors_per_sample(kind):
    rng = np.random.default_rng(7)
    V = shapes(rng)[kind]
    n, T = len(V), 300
    vertex = np.array([rng.permutation(n) for _ in range(T)])      # (T, n)
    P = (np.einsum("tij,tnj->tni", Rotation.random(T, random_state=3).as_matrix(), V[vertex])
         + 0.3 * rng.normal(size=(T, n, 3)))
    P[:5] = P[:5, :1] * np.arange(1, n + 1)[None, :, None]         # collinear with the leader
    shape = shapefit._Shape.of(V)
    Q = shapefit._rotations(np.ascontiguousarray(P.transpose(2, 1, 0)), shape, vertex.T)
    for t in range(T):
        ref, W = align(P[t], V[vertex[t]]), V[vertex[t]].T
        # the least sum of squares always; the rotation where it is unique (not about a
        # straight shape's line, not with followers collinear with the leader)
        assert ((P[t].T - Q[:, :, t] @ W) ** 2).sum() == pytest.approx(
            ((P[t].T - ref @ W) ** 2).sum(), rel=1e-11, abs=1e-11)
        if kind in ("level polygon", "level random", "tilted random", "3-D") and t >= 5:
            np.testing.assert_allclose(Q[:, :, t], ref, atol=1e-11, err_msg=f"sample {t}")
        np.testing.assert_allclose(Q[:, :, t] @ Q[:, :, t].T, np.eye(3), atol=1e-12)
        assert np.linalg.det(Q[:, :, t]) == pytest.approx(1.0, abs=1e-12)


def test_a_rotated_flat_shape_is_fitted_by_its_rotation_exactly():
    # closed form: followers at Q_true v_i, no noise, so the best rotation is Q_true
    rng = np.random.default_rng(11)
    V = np.c_[rng.normal(size=(4, 2)), np.zeros(4)]
    truth = Rotation.random(50, random_state=5).as_matrix()
    P = np.einsum("tij,nj->tni", truth, V)
    Q = shapefit._rotations(np.ascontiguousarray(P.transpose(2, 1, 0)), shapefit._Shape.of(V),
                           np.tile(np.arange(4)[:, None], (1, 50)))
    np.testing.assert_allclose(Q.transpose(2, 0, 1), truth, atol=1e-13)


@pytest.mark.parametrize("kind", ["level random", "tilted random", "straight"])
def test_the_start_matches_a_turned_copy_of_the_shape_vertex_for_vertex(kind):
    # a non-regular shape turned about its normal (any angle) or, straight, reversed, with
    # its followers in any order: the start already is the right matching
    rng = np.random.default_rng(19)
    V = shapes(rng)[kind]
    shape = shapefit._Shape.of(V)
    normal = shape.basis[:, 2] if kind != "straight" else shape.basis[:, 1]
    T, n = 60, len(V)
    turn = Rotation.from_rotvec(np.outer(rng.uniform(-np.pi, np.pi, T), normal)).as_matrix()
    order = np.array([rng.permutation(n) for _ in range(T)])
    rel = np.einsum("tij,tnj->tni", turn, V[order])
    vertex = shape.start(np.ascontiguousarray(rel.transpose(2, 1, 0)))
    np.testing.assert_array_equal(vertex, order.T)


def test_far_from_its_shape_the_fit_is_the_best_of_all_matchings():
    # followers anywhere: the alternation alone stops in local minima (the fit before the
    # exact search did in 55-78 % of such samples); the exact search must find the best fit
    rng = np.random.default_rng(23)
    for n in range(2, shapefit.BEST_OF_ALL_MAX + 1):
        V = np.c_[rng.normal(size=(n, 2)), np.zeros(n)]
        rel = rng.normal(size=(40, n, 3))
        fit = rigid_fit(rel, V)
        for t in range(len(rel)):
            best = min(np.linalg.norm(rel[t] - V[list(p)] @ align(rel[t], V[list(p)]).T)
                       for p in itertools.permutations(range(n))) / math.sqrt(n)
            assert fit.residual[t] == pytest.approx(best, rel=1e-9)


def test_the_max_tilt_equals_the_largest_tilt_of_every_sample():
    rng = np.random.default_rng(2)
    for scale in (1e-7, 0.1, 1.0, 4.0):  # tiny, level, steep (|angle| > pi/2) flights
        state = np.zeros((400, 4, NX))
        state[..., PHI], state[..., THETA] = rng.normal(size=(2, 400, 4)) * scale
        assert metrics.max_tilt_deg(state[..., PHI], state[..., THETA]) == \
            metrics.tilt_deg(state).max()
    state[7, 2, THETA] = np.nan
    assert math.isnan(metrics.max_tilt_deg(state[..., PHI], state[..., THETA]))


def test_distances_equal_numpys_norms_bit_for_bit():
    pos = np.random.default_rng(3).normal(size=(50, 6, 3)) * 5.0
    diff = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
    diff[:, np.arange(6), np.arange(6)] = np.inf
    np.testing.assert_array_equal(metrics.pairwise_distances(pos), diff)
    np.testing.assert_array_equal(metrics.leader_distances(pos),
                                  np.linalg.norm(pos[:, 1:] - pos[:, :1], axis=-1))
    np.testing.assert_array_equal(metrics.nearest_follower_distances(pos),
                                  diff[:, 1:, 1:].min(axis=-1))


@pytest.mark.parametrize("kind", ["level random",
                                  pytest.param("tilted random", marks=pytest.mark.slow),
                                  "straight", "3-D"])
def test_near_its_shape_the_fit_finds_the_best_of_all_matchings(kind):
    # followers holding a non-regular shape to a few cm, turned a little: the fit's start
    # must lead to the global optimum (checked against all n! matchings with scipy)
    rng = np.random.default_rng(13)
    V = shapes(rng)[kind] * 2.0
    T, n = 40, len(V)
    turn = Rotation.from_rotvec(rng.normal(size=(T, 3)) * 0.2).as_matrix()
    order = np.array([rng.permutation(n) for _ in range(T)])
    rel = np.einsum("tij,tnj->tni", turn, V[order]) + 0.03 * rng.normal(size=(T, n, 3))
    fit = rigid_fit(rel, V)
    for t in range(T):
        best = min(np.linalg.norm(rel[t] - V[list(p)] @ align(rel[t], V[list(p)]).T)
                   for p in itertools.permutations(range(n))) / math.sqrt(n)
        assert fit.residual[t] == pytest.approx(best, rel=1e-9)


def test_a_regular_polygon_fits_alike_whatever_the_followers_order():
    rng = np.random.default_rng(17)
    V = polygon_offsets(R, 5)
    rel = (np.einsum("tij,nj->tni", Rotation.random(100, random_state=1).as_matrix(), V)
           + 0.2 * rng.normal(size=(100, 5, 3)))
    a = rigid_fit(rel, V)
    b = rigid_fit(rel[:, rng.permutation(5)], V)
    np.testing.assert_allclose(b.residual, a.residual, rtol=1e-12)


def test_a_hundred_followers_on_their_polygon():
    n = 100
    V = polygon_offsets(R * 10, n)
    turn = Rotation.from_euler("z", np.linspace(0, 90, 21)[:, None], degrees=True).as_matrix()
    rel = np.einsum("tij,nj->tni", turn, V)[:, np.random.default_rng(0).permutation(n)]
    m = compute_metrics(result(np.concatenate([np.repeat(LEADER[None, None], 21, 0),
                                               LEADER + rel], axis=1), n=n, radius=R * 10))
    assert m.shape_residual_max_m == pytest.approx(0.0, abs=1e-9)
    assert m.neighbour_spread_m == pytest.approx(0.0, abs=1e-9)
    assert m.min_separation_m == pytest.approx(2 * R * 10 * math.sin(math.pi / n), rel=1e-12)


def test_metrics_fields_are_plain_python_scalars():
    """Every field is the declared Python type, not a numpy scalar (np.float64 prints as
    np.float64(...), np.bool_ is not JSON), from a flight and from numpy inputs alike."""
    import dataclasses

    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    declared = {"float": float, "bool": bool, "int": int, "str": str, "float | None": float,
                "int | None": int}
    m = compute_metrics(simulate(load_scenario("x", duration=0.3), progress=False))
    for f in dataclasses.fields(m):
        if f.type in ("float | None", "int | None") and getattr(m, f.name) is None:
            continue  # recorded only with control.preflight = "warn", a drop-out, or
            # collision checks
        assert type(getattr(m, f.name)) is declared[f.type], f.name
    numpy_valued = {f.name: ("completed" if f.type == "str" else
                             np.bool_(True) if f.type == "bool" else
                             np.int64(3) if f.type.startswith("int") else np.float64(0.25))
                    for f in dataclasses.fields(m)}
    plain = metrics.Metrics(**numpy_valued)
    for f in dataclasses.fields(plain):
        assert type(getattr(plain, f.name)) is declared[f.type], f.name
    assert plain.rotor_saturation_fraction == 0.25 and plain.contact_possible is True
