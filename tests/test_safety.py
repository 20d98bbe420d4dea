"""The safety filter: its QP against a reference solver, "inactive means unchanged", and the
barrier's guarantee on double integrators (head-on pair, six-drone antipodal swap)."""

import numpy as np
import pytest

from quadformation.obstacles import Obstacle, Obstacles
from quadformation.obstacles.sensing import ObstacleSensing, no_sensing
from quadformation.safety import (CENTRALIZED, DECENTRALIZED, SafetyParams, build_rows,
                                  filter_references, nearest_safe, qp_work, safety_work)

qpsolvers = pytest.importorskip("qpsolvers")
pytestmark = pytest.mark.filterwarnings("ignore::qpsolvers.warnings.SparseConversionWarning")


def reference_qp(A, b, u0, weight, hard):
    """The same QP, slack on the soft rows, solved by Clarabel through qpsolvers."""
    m, n = A.shape
    soft = np.flatnonzero(~hard)
    P = np.diag(np.r_[np.ones(n), np.full(len(soft), weight)])
    q = np.r_[-u0, np.zeros(len(soft))]
    slack = np.zeros((m, len(soft)))
    slack[soft, np.arange(len(soft))] = -1.0
    G = np.hstack([A, slack])
    x = qpsolvers.solve_qp(P, q, G, b, solver="clarabel", tol_gap_abs=1e-12,
                           tol_gap_rel=1e-12, tol_feas=1e-12, max_iter=500)
    return x[:n]


@pytest.mark.parametrize("seed", range(40))
def test_nearest_safe_equals_clarabel_on_random_instances(seed):
    """Random soft rows (some unmeetable together) and, in half the instances, hard box
    rows |u_q| <= c around the origin (always feasible)."""
    rng = np.random.default_rng(seed)
    m, n = int(rng.integers(1, 25)), int(rng.integers(1, 13))
    weight = float(10.0 ** rng.uniform(1, 4))
    A = rng.normal(size=(m, n))
    b = rng.normal(size=m)
    hard = np.zeros(m, dtype=bool)
    if seed % 2:
        c = rng.uniform(0.5, 2.0)
        A = np.vstack([A, np.eye(n), -np.eye(n)])
        b = np.r_[b, np.full(2 * n, c)]
        hard = np.r_[hard, np.ones(2 * n, dtype=bool)]
        m = len(b)
    u0 = rng.normal(size=n) * 3
    work = qp_work(m + 3, n + 2)  # larger than needed: only [:m, :n] is read
    work.A[:m, :n], work.b[:m], work.u0[:n] = A, b, u0
    work.inv_weight[:m] = np.where(hard, 0.0, 1.0 / weight)
    active = nearest_safe(work, m, n)
    assert active >= 0
    want = reference_qp(A, b, u0, weight, hard)
    np.testing.assert_allclose(work.u[:n], want, atol=1e-6, rtol=0)
    assert np.all(A[hard] @ work.u[:n] <= b[hard] + 1e-9)  # the bounds held (to rounding)


def test_a_nominal_input_that_meets_every_constraint_is_returned_bit_for_bit():
    rng = np.random.default_rng(0)
    m, n = 12, 6
    work = qp_work(m, n)
    work.A[:] = rng.normal(size=(m, n))
    work.u0[:] = rng.normal(size=n) / 3 + 1e-3 * np.pi
    work.b[:] = work.A @ work.u0 + rng.uniform(0, 1, m)
    work.inv_weight[:] = 1e-6
    assert nearest_safe(work, m, n) == 0
    assert work.u.tobytes() == work.u0.tobytes()


def params(mode, radius=1.0, obstacles=None, leader=False):
    return SafetyParams(mode=mode, radius=radius, obstacle_radius=0.4, alpha=4.0, gamma=2.0,
                        kp=2.0, kv=2.5, range=5.0, leader=leader, weight=1e6,
                        sensing=no_sensing() if obstacles is None else
                        ObstacleSensing(table=obstacles, range=5.0, radius=0.3))


def states(pos, vel=None):
    """Paper states (N, 12) at positions (N, 3) and velocities."""
    x = np.zeros((len(pos), 12))
    x[:, 6::2] = pos
    if vel is not None:
        x[:, 7::2] = vel
    return x


@pytest.mark.parametrize("mode", [CENTRALIZED, DECENTRALIZED])
def test_references_far_apart_are_left_bit_for_bit(mode):
    x = states(np.array([[0.0, 0, 2], [3, 0, 2], [0, 3, 2], [-3, 0, 2]]))
    ref = x.copy()
    ref[1:, 6] += np.array([0.3, -0.2, 0.1]) * np.pi
    before = ref.copy()
    assert filter_references(x, ref, params(mode), safety_work(4, mode)) == 0
    assert ref.tobytes() == before.tobytes()


def fly(x0, targets, sp, *, seconds, dt=0.002):
    """Double integrators a = kp (p_ref - p) - kv v, the references filtered (or not, with
    sp None); returns the positions (T, N, 3)."""
    x = x0.copy()
    work = safety_work(len(x), sp.mode) if sp is not None else None
    out = []
    for _ in range(int(seconds / dt)):
        ref = np.zeros_like(x)
        ref[:, 6::2] = targets
        if sp is not None:
            assert filter_references(x, ref, sp, work) >= 0
        a = 2.0 * (ref[:, 6::2] - x[:, 6::2]) - 2.5 * x[:, 7::2]
        a[0] = 0.0  # the leader (far away) holds still
        x[:, 7::2] += dt * a
        x[:, 6::2] += dt * x[:, 7::2]
        out.append(x[:, 6::2].copy())
    return np.array(out)


def min_pair_distance(pos, first=1):
    p = pos[:, first:]
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
    d[:, np.arange(p.shape[1]), np.arange(p.shape[1])] = np.inf
    return d.min()


@pytest.mark.parametrize("mode", [CENTRALIZED, DECENTRALIZED])
def test_two_drones_head_on_collide_without_the_filter_and_keep_the_radius_with_it(mode):
    start = np.array([[0.0, 20, 2], [-3, 0, 2], [3, 0, 2]])
    targets = np.array([[0.0, 20, 2], [3, 0, 2], [-3, 0, 2]])
    x0 = states(start)
    bare = fly(x0, targets, None, seconds=6)
    assert min_pair_distance(bare) < 0.05  # through each other
    kept = fly(x0, targets, params(mode, radius=1.0), seconds=6)
    assert min_pair_distance(kept) >= 1.0


#: How far below the radius a pair may come: the barrier's guarantee is for a continuous
#: input, the filter's input is held over each step (2 ms here: measured 6e-5 m at most).
SAMPLING = 1e-4


def swap(perturbation):
    """Six followers on a ring of 3 m (angles perturbed), each to its antipode."""
    angle = np.arange(6) * np.pi / 3 + perturbation * np.sin(np.arange(6) * 2.3 + 0.4)
    ring = np.stack([3 * np.cos(angle), 3 * np.sin(angle), 2 + 0.05 * np.sin(3 * angle + 1)],
                    axis=1)
    return (np.vstack([[0.0, 30, 2], ring]),
            np.vstack([[0.0, 30, 2], np.c_[-ring[:, :2], ring[:, 2]]]))


@pytest.mark.parametrize("mode", [CENTRALIZED, DECENTRALIZED])
def test_six_drones_swap_antipodal_positions_keeping_the_radius(mode):
    start, targets = swap(0.05)
    bare = fly(states(start), targets, None, seconds=2)
    assert min_pair_distance(bare) < 0.1  # all meet at the centre
    pos = fly(states(start), targets, params(mode, radius=0.8), seconds=40)
    assert min_pair_distance(pos) >= 0.8 - SAMPLING
    np.testing.assert_allclose(pos[-1, 1:], targets[1:], atol=0.01)  # the swap completed


@pytest.mark.parametrize("mode", [CENTRALIZED, DECENTRALIZED])
def test_an_exactly_symmetric_ring_swaps_too(mode):
    """No angle perturbed and every height equal: the acceleration bounds break the tie
    that stalls a filter without them."""
    start, targets = swap(0.0)
    start[1:, 2] = targets[1:, 2] = 2.0
    pos = fly(states(start), targets, params(mode, radius=0.8), seconds=40)
    assert min_pair_distance(pos) >= 0.8 - SAMPLING
    np.testing.assert_allclose(pos[-1, 1:], targets[1:], atol=0.01)


def test_obstacle_rows_keep_a_drone_off_a_post():
    post = Obstacles((Obstacle(kind="cylinder", pos=(0.0, 0.0, 2.0), size=(0.5, 2.0),
                               yaw=0.0, name="post", key="obstacles"),)).table()
    start = np.array([[0.0, 30, 2], [-4, 0.02, 2]])
    targets = np.array([[0.0, 30, 2], [4, 0, 2]])
    sp = params(DECENTRALIZED, obstacles=post)
    pos = fly(states(start), targets, sp, seconds=8)
    radial = np.hypot(pos[:, 1, 0], pos[:, 1, 1]) - 0.5
    assert radial.min() >= sp.obstacle_radius - SAMPLING
    bare = fly(states(start), targets, None, seconds=8)
    assert (np.hypot(bare[:, 1, 0], bare[:, 1, 1]) - 0.5).min() < 0


def test_the_rows_are_the_barrier_of_the_paper():
    """One pair at rest at distance d: bound = gamma sqrt(2 A (d - D)) d (no velocity)."""
    x = states(np.array([[0.0, 30, 2], [0, 0, 2], [2, 0, 2]]))
    ref = x.copy()
    sp = params(CENTRALIZED, radius=1.0)
    work = safety_work(3, CENTRALIZED)
    m, n = build_rows(x, ref, sp, work, 0)
    assert (m, n) == (1 + 2 * 6, 6)  # the pair, and each follower's acceleration bounds
    np.testing.assert_array_equal(work.A[0, :6], [2, 0, 0, -2, 0, 0])
    assert work.b[0] == pytest.approx(2.0 * np.sqrt(2 * 8.0 * 1.0) * 2.0)
    np.testing.assert_array_equal(work.A[1:7, :3], np.kron(np.eye(3), [[1], [-1]]))
    np.testing.assert_array_equal(work.b[1:13], 4.0)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["centralized", "decentralized"])
def test_a_flight_whose_filter_never_acts_is_the_flight_without_it_bit_for_bit(mode):
    """The x case with the filter on: no constraint is active, so every reference, every
    command and every state equals the flight without it (and its collision checks, with
    an envelope around each drone in the scene, touch nothing)."""
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    short = ["sim.duration=3", "sim.final_window=1"]
    off = simulate(load_scenario("x", short), progress=False)
    on = simulate(load_scenario("x", short + [f"safety.mode={mode}", "safety.radius=0.8"]),
                  progress=False)
    assert on.status == off.status == "completed"
    for key, arr in off.arrays().items():
        np.testing.assert_array_equal(on.arrays()[key], arr, err_msg=key)
