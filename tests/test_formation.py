"""Formation layer and leader references against closed forms."""

import numpy as np
import pytest

from quadformation import frames
from quadformation.dynamics import paper_f
from quadformation.formation import (FollowerReferences, FormationConfig, neighbour_distance,
                                     polygon_offsets, potential_energy, potential_forces)
from quadformation.references import (SinePath, WaypointPath, attitude_for_acceleration,
                                      step_waypoints)


def test_neighbour_distance_of_the_paper():
    # Section 6: R = 1.5 m, n = 3 gives d = 2 R sin(pi/3) = 2.598 m
    assert neighbour_distance(1.5, 3) == pytest.approx(2.598, abs=5e-4)
    off = polygon_offsets(1.5, 5)
    dist = np.linalg.norm(off - np.roll(off, 1, axis=0), axis=-1)
    np.testing.assert_allclose(dist, neighbour_distance(1.5, 5))
    np.testing.assert_allclose(np.linalg.norm(off, axis=-1), 1.5)


@pytest.mark.parametrize("seed", range(5))
def test_potential_forces_are_the_negative_gradient(seed):
    rng = np.random.default_rng(seed)
    n = 5
    leader = rng.normal(size=3)
    foll = leader + rng.normal(scale=1.2, size=(n, 3))
    kw = dict(radius=1.5, d=2.0, k_att=0.7, k_rep=1.9)
    f_att, f_rep = potential_forces(leader, foll, **kw)
    total = f_att + f_rep
    # at least one repulsive pair is active, so the check covers Eq. (31)
    assert np.abs(f_rep).max() > 1e-3
    h = 1e-6
    grad = np.zeros_like(foll)
    for i in range(n):
        for a in range(3):
            p, m = foll.copy(), foll.copy()
            p[i, a] += h
            m[i, a] -= h
            grad[i, a] = (potential_energy(leader, p, **kw) - potential_energy(leader, m, **kw)) / (2 * h)
    np.testing.assert_allclose(total, -grad, atol=1e-6)


def test_eq35_closed_form():
    leader = np.zeros(3)
    foll = np.array([[3.0, 0.0, 0.0]])
    f_att, f_rep = potential_forces(leader, foll, radius=1.5, d=2.0, k_att=2.0, k_rep=1.0)
    np.testing.assert_allclose(f_att, [[-2.0 * 1.5, 0, 0]])  # -k (r - R) (P_i - P_0)/r
    np.testing.assert_allclose(f_rep, 0.0)


def test_coincident_drones_give_finite_forces():
    f_att, f_rep = potential_forces(np.zeros(3), np.zeros((2, 3)), radius=1.5, d=2.0,
                                    k_att=1.0, k_rep=1.0)
    assert np.isfinite(f_att).all() and np.isfinite(f_rep).all()


def make_states(rng, n):
    x = rng.normal(size=(1 + n, 12))
    x[:, frames.ANGLES] *= 0.1
    return x


def test_offsets_mode_is_eq27(rng):
    n = 3
    off = polygon_offsets(1.5, n)
    cfg = FormationConfig(mode="offsets", radius=1.5, neighbour_distance=2.598, k_att=1,
                          k_rep=1, k_damp=0, offsets=off)
    x = make_states(rng, n)
    ref = FollowerReferences(cfg, n)(x)
    expected = np.tile(x[0], (n, 1))
    expected[:, frames.POS] += off  # r_j = x_0 + x_jOFF, offsets on positions only
    np.testing.assert_allclose(ref, expected)


def test_potential_mode_is_fig5(rng):
    n = 4
    cfg = FormationConfig(mode="potential", radius=1.5, neighbour_distance=2.1, k_att=0.8,
                          k_rep=1.3, k_damp=0.2, offsets=np.zeros((n, 3)))
    x = make_states(rng, n)
    ref = FollowerReferences(cfg, n)(x)
    f_att, f_rep = potential_forces(x[0, frames.POS], x[1:, frames.POS], radius=1.5, d=2.1,
                                    k_att=0.8, k_rep=1.3)
    damp = 0.2 * (x[0, frames.VEL] - x[1:, frames.VEL])
    np.testing.assert_allclose(ref[:, frames.POS], x[1:, frames.POS] + f_att + f_rep + damp)
    np.testing.assert_allclose(ref[:, frames.VEL], np.tile(x[0, frames.VEL], (n, 1)))


def test_paper_paths_are_six_steps_of_one_metre():
    wp = step_waypoints([1, 0, 2], [7, 6, 8], 1.0)
    assert len(wp) == 7
    np.testing.assert_allclose(np.diff(wp, axis=0), 1.0)
    wp = step_waypoints([1, 0, 2], [7, 0, 2], 1.0)
    np.testing.assert_allclose(np.diff(wp, axis=0), [[1, 0, 0]] * 6)


def test_waypoint_path_velocity_is_the_derivative_and_ends_at_rest():
    path = WaypointPath(waypoints=step_waypoints([1, 0, 2], [7, 6, 2], 1.0), move_time=2.5,
                        dwell=1.5, hold=2.0)
    h = 1e-5
    for t in np.linspace(0, 30, 301):
        fd = (path.at(t + h).pos - path.at(t - h).pos) / (2 * h)
        np.testing.assert_allclose(path.at(t).vel, fd, atol=1e-5)
        fa = (path.at(t + h).vel - path.at(t - h).vel) / (2 * h)
        np.testing.assert_allclose(path.at(t).acc, fa, atol=1e-4)
    end = path.at(path.end_time + 0.01)
    np.testing.assert_allclose(end.pos, [7, 6, 2])
    np.testing.assert_allclose(end.vel, 0.0)
    assert path.end_time == pytest.approx(2.0 + 6 * 2.5 + 5 * 1.5)


def test_sine_path_closed_form():
    path = SinePath(centre=np.array([4.0, 2, 3]), amplitude=np.array([3.0, 2, 1]),
                    omega=np.array([0.25, 0.35, 0.3]), phase=np.full(3, -np.pi / 2), hold=2.0)
    np.testing.assert_allclose(path.at(0.0).pos, [1, 0, 2])
    np.testing.assert_allclose(path.at(2.0).vel, 0.0, atol=1e-12)
    t = 7.3
    arg = np.array([0.25, 0.35, 0.3]) * (t - 2) - np.pi / 2
    np.testing.assert_allclose(path.at(t).pos, [4, 2, 3] + np.array([3, 2, 1]) * np.sin(arg))


@pytest.mark.parametrize("acc,yaw", [([1.0, 0, 0], 0.0), ([0, -2.0, 0.5], 0.3),
                                     ([1.5, 1.0, -1.0], -2.0)])
def test_attitude_feedforward_produces_the_acceleration(params, acc, yaw):
    phi, theta = attitude_for_acceleration(np.array(acc), yaw, params.gravity)
    x = np.zeros(12)
    x[frames.PHI], x[frames.THETA], x[frames.PSI] = phi, theta, yaw
    thrust = params.mass * np.linalg.norm(np.array(acc) + [0, 0, params.gravity])
    frictionless = params.__class__(Kftx=0, Kfty=0, Kftz=0)
    xdot = paper_f(x, np.array([thrust, 0, 0, 0]), frictionless)
    np.testing.assert_allclose(xdot[frames.VEL], acc, atol=1e-12)


@pytest.mark.slow
def test_k_att_limit_predicts_the_flights(params):
    """The linear limit of the Fig. 5 outer loop separates flights that hold from crashes."""
    from quadformation.laws.pdc.law import design_lqr
    from quadformation.formation import position_gain_limit
    from quadformation.fuzzy import RuleBase, TSModel
    from quadformation.metrics import compute_metrics
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    ts = TSModel.build(RuleBase.make("paper"), params)
    gains = design_lqr(ts)
    hover = 1  # the paper's rule base lists hover second
    limit = position_gain_limit(ts.local.A[hover], ts.local.B[hover], gains.K[hover])
    assert 3.5 < limit < 5.5  # docs/formation.md: 4.35 for the default Q, R
    assert limit > 3 * load_scenario("x").formation.k_att  # the default keeps a 3x margin
    ok = compute_metrics(simulate(load_scenario("x", [f"formation.k_att={0.5 * limit}"]),
                                  progress=False))
    bad = compute_metrics(simulate(load_scenario("x", [f"formation.k_att={2.0 * limit}",
                                                       "sim.duration=20"]), progress=False))
    assert ok.status == "completed" and ok.formation_radius_error_m < 0.05
    assert bad.status == "diverged"


@pytest.mark.parametrize("n,d", [(1, 3.0), (2, 3.0), (3, 2.598), (4, 2.121)])
def test_neighbour_distance_for_small_formations(n, d):
    assert neighbour_distance(1.5, n) == pytest.approx(d, abs=5e-4)


# --- formation.plane_gain: the followers hold the leader's plane ---------------------------

@pytest.mark.parametrize("mode", ["potential", "offsets"])
def test_plane_gain_adds_the_out_of_plane_error_to_the_vertical_reference(rng, mode):
    """ref_z(k_pl) - ref_z(0) = k_pl (z_0 + off_z - z_i), every other entry unchanged."""
    n, k = 3, 2.5
    off = polygon_offsets(1.5, n)
    off[:, 2] = [0.3, -0.2, 0.0]
    x = make_states(rng, n)

    def refs(plane_gain):
        cfg = FormationConfig(mode=mode, radius=1.5, neighbour_distance=2.598, k_att=1,
                              k_rep=1, k_damp=0.2, offsets=off, plane_gain=plane_gain)
        return FollowerReferences(cfg, n)(x)

    base, plane = refs(0.0), refs(k)
    target = x[0, frames.Z] + (off[:, 2] if mode == "offsets" else 0.0)
    np.testing.assert_allclose(plane[:, frames.Z] - base[:, frames.Z],
                               k * (target - x[1:, frames.Z]), atol=1e-14)
    keep = np.arange(12) != frames.Z
    np.testing.assert_array_equal(plane[:, keep], base[:, keep])


def test_plane_gain_limit_is_the_sampled_loops(params):
    """No limit in continuous time (the z channel is a double integrator); the sampled
    loop's at 250 Hz is ~351 (docs/formation.md); offsets mode has the same z gain at
    k_pl + 1; a tenfold faster control rate moves it tenfold."""
    from quadformation.formation import plane_gain_limit
    from quadformation.fuzzy import RuleBase, TSModel
    from quadformation.laws.pdc.law import design_lqr

    ts = TSModel.build(RuleBase.make("paper"), params)
    gains = design_lqr(ts)
    A, B, K = ts.local.A[1], ts.local.B[1], gains.K[1]
    lim = plane_gain_limit(A, B, K, dt=0.004)
    assert 300 < lim < 400
    assert plane_gain_limit(A, B, K, dt=0.004, offsets_mode=True) == pytest.approx(lim - 1,
                                                                                   abs=0.05)
    assert plane_gain_limit(A, B, K, dt=0.0004) > 8 * lim


@pytest.mark.slow
def test_plane_gain_holds_gusty_in_the_leaders_plane():
    """Acceptance: gusty's shape residual 45 cm -> < 5 cm with plane_gain = 4."""
    from quadformation.metrics import compute_metrics
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    off = compute_metrics(simulate(load_scenario("gusty"), progress=False))
    on = compute_metrics(simulate(load_scenario("gusty", ["formation.plane_gain=4"]),
                                  progress=False))
    assert off.shape_residual_max_m > 0.40
    assert on.status == "completed" and on.shape_residual_max_m < 0.05
