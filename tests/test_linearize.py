"""The analytic Jacobians of the corrected Eq. (2) against independent derivatives.

* central finite differences of ``paper_f`` at the paper's nine operating points and at
  random states with nonzero rates and unequal rotor speeds (so the friction term
  -2 K |rate| / I and the gyroscopic dOmega_r/du terms are exercised);
* the printed Eq. (9)-(10) (with docs/model.md's errata l/m -> 1/m and b3 = 1/I_z) differ
  from the true Jacobian exactly in the friction entries a1, a6, a8;
* the local model is exact at its point and its error is second order away from it;
* the hover model against MuJoCo's own finite-difference linearization of the MJCF scene
  (``mujoco.mjd_transitionFD``).
"""

import mujoco
import numpy as np
import pytest

from quadformation import frames as F
from quadformation.dynamics import paper_f
from quadformation.fuzzy import paper_centres
from quadformation.linearize import jacobians, linearize, operating_state, trim_input
from quadformation.mixer import Mixer
from quadformation.config.vehicle import QuadrotorParams
from quadformation.scene import build_scene


def fd_jacobians(x, u, params, hx=1e-6, hu=None):
    """Central differences of paper_f: (12, 12), (12, 4). Truncation O(h^2)."""
    hu = np.array([1e-6, 1e-7, 1e-7, 1e-8]) if hu is None else hu
    A = np.empty((12, 12))
    B = np.empty((12, 4))
    for k in range(12):
        e = np.zeros(12); e[k] = hx
        A[:, k] = (paper_f(x + e, u, params) - paper_f(x - e, u, params)) / (2 * hx)
    for k in range(4):
        e = np.zeros(4); e[k] = hu[k]
        B[:, k] = (paper_f(x, u + e, params) - paper_f(x, u - e, params)) / (2 * hu[k])
    return A, B


def random_point(rng, params):
    """A state with angles up to 0.6 rad, rates 0.2-2 rad/s of random sign, and the inputs
    of rotor speeds drawn in [0.6, 1.4] w_eq (all positive, unequal: Omega_r != 0)."""
    x = rng.uniform(-3, 3, 12)
    x[F.ANGLES] = rng.uniform(-0.6, 0.6, 3)
    x[F.RATES] = rng.choice([-1, 1], 3) * rng.uniform(0.2, 2.0, 3)
    w = params.hover_rotor_speed * rng.uniform(0.6, 1.4, 4)
    return x, Mixer(params).inputs_from_speeds(w)


@pytest.mark.parametrize("k", range(9))
def test_jacobians_equal_finite_differences_at_paper_points(params, k):
    euler = paper_centres()[k]
    x, u = operating_state(euler), trim_input(euler, params)
    A, B = jacobians(x, u, params)
    A_fd, B_fd = fd_jacobians(x, u, params)
    np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-5)


def test_jacobians_equal_finite_differences_at_random_states(params, rng):
    for _ in range(25):
        x, u = random_point(rng, params)
        A, B = jacobians(x, u, params)
        A_fd, B_fd = fd_jacobians(x, u, params)
        np.testing.assert_allclose(A, A_fd, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(B, B_fd, rtol=1e-5, atol=1e-4)
        # the entries this test exists for are really exercised
        for row, rate, K, I in ((F.DPHI, F.DPHI, params.Kfax, params.Ix),
                                (F.DTHETA, F.DTHETA, params.Kfay, params.Iy),
                                (F.DPSI, F.DPSI, params.Kfaz, params.Iz)):
            assert A[row, rate] == pytest.approx(-2 * K * abs(x[rate]) / I, rel=1e-12)
            assert abs(A[row, rate]) > 1e-3
        assert np.abs(B[F.DPHI, [0, 3]]).max() > 1e-3  # -J_r/I_x theta_dot dOmega_r/du
        assert np.abs(B[F.DTHETA, [0, 3]]).max() > 1e-3


def test_batched_jacobians_equal_one_by_one(params, rng):
    pts = [random_point(rng, params) for _ in range(5)]
    xs, us = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
    A, B = jacobians(xs, us, params)
    for k in range(5):
        A1, B1 = jacobians(xs[k], us[k], params)
        np.testing.assert_allclose(A[k], A1, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(B[k], B1, rtol=1e-14, atol=1e-15)


def printed_eq9_eq10(euler, u1, params):
    """Eq. (9)-(10) as printed, with docs/model.md's corrections (1/m, b3 = 1/I_z),
    at an operating point with zero rates and equal rotor speeds (Omega_r = 0)."""
    p = params
    f, t, s = euler
    sf, cf, st, ct, ss, cs = np.sin(f), np.cos(f), np.sin(t), np.cos(t), np.sin(s), np.cos(s)
    m = p.mass
    A = np.zeros((12, 12))
    for i in range(0, 12, 2):
        A[i, i + 1] = 1.0
    A[1, 1] = -p.Kfax / p.Ix  # a1
    A[3, 3] = -p.Kfay / p.Iy  # a6
    A[5, 5] = -p.Kfaz / p.Iz  # a8
    A[7, 0] = (-sf * st * cs + cf * ss) * u1 / m  # a9
    A[7, 2] = cf * ct * cs * u1 / m  # a10
    A[7, 4] = (-cf * st * ss + sf * cs) * u1 / m  # a11
    A[7, 7] = -p.Kftx / m  # a12
    A[9, 0] = (-sf * st * ss - cf * cs) * u1 / m  # a13
    A[9, 2] = cf * ct * ss * u1 / m  # a14
    A[9, 4] = (cf * st * cs + sf * ss) * u1 / m  # a15
    A[9, 9] = -p.Kfty / m  # a16
    A[11, 0] = -sf * ct * u1 / m  # a17
    A[11, 2] = -cf * st * u1 / m  # a18
    A[11, 11] = -p.Kftz / m  # a19
    B = np.zeros((12, 4))
    B[1, 1] = p.arm_length / p.Ix
    B[3, 2] = p.arm_length / p.Iy
    B[5, 3] = 1.0 / p.Iz
    B[7, 0] = (cf * st * cs + sf * ss) / m
    B[9, 0] = (cf * st * ss - sf * cs) / m
    B[11, 0] = cf * ct / m
    return A, B


@pytest.mark.parametrize("k", range(9))
def test_printed_jacobian_differs_only_in_quadratic_friction(params, k):
    """At zero rates the true d(-K w|w|/I)/dw is 0; the printed a1, a6, a8 are -K/I."""
    euler = paper_centres()[k]
    u = trim_input(euler, params)
    A, B = jacobians(operating_state(euler), u, params)
    A_pr, B_pr = printed_eq9_eq10(euler, u[0], params)
    np.testing.assert_allclose(B, B_pr, rtol=1e-13, atol=1e-14)
    friction = [(F.DPHI, F.DPHI), (F.DTHETA, F.DTHETA), (F.DPSI, F.DPSI)]
    for i, j in friction:
        assert A[i, j] == 0.0 and A_pr[i, j] < 0.0
        A_pr[i, j] = 0.0
    np.testing.assert_allclose(A, A_pr, rtol=1e-13, atol=1e-14)


def test_local_model_is_exact_at_its_point_and_second_order_nearby(params, rng):
    lm = linearize(paper_centres(), params)
    for i in range(9):
        f_lin = lm.A[i] @ lm.x_op[i] + lm.B[i] @ lm.u_op[i] + lm.d[i]
        np.testing.assert_allclose(f_lin, paper_f(lm.x_op[i], lm.u_op[i], params),
                                   rtol=0, atol=1e-12)
        # Taylor remainder: halving the offset quarters the error.
        dx = rng.normal(size=12) * np.tile([0.1, 0.5], 6)  # (angle or position, rate)
        du = np.array([0.5, 0.05, 0.05, 0.005]) * rng.normal(size=4)
        errs = []
        for h in (0.2, 0.1, 0.05):
            x, u = lm.x_op[i] + h * dx, lm.u_op[i] + h * du
            errs.append(np.linalg.norm(paper_f(x, u, params)
                                       - (lm.A[i] @ x + lm.B[i] @ u + lm.d[i])))
        assert errs[1] / errs[0] == pytest.approx(0.25, abs=0.06)
        assert errs[2] / errs[1] == pytest.approx(0.25, abs=0.04)


# --- against MuJoCo's own linearization ----------------------------------------------

#: paper state index k <- MuJoCo tangent index MJ_OF_PAPER[k]. MuJoCo's tangent state of a
#: free body is (pos 3, rotation vector 3 in the body frame, lin. vel. 3 world, ang. vel.
#: 3 body). At level hover at rest the map to the paper's state is this permutation: the
#: ZYX Euler angles equal the rotation vector to first order, W(0, 0) = I, and the Euler
#: rates' dependence on the angles is multiplied by the (zero) body rates.
MJ_OF_PAPER = np.array([3, 9, 4, 10, 5, 11, 0, 6, 1, 7, 2, 8])


@pytest.fixture(scope="module")
def mujoco_hover_linearization():
    """(A_c, B_c, dt): MuJoCo's transition derivatives at hover, in the paper's coordinates,
    continuous time through A_c ~ (A_d - I) / dt, B_c ~ B_d / dt, inputs u (Eq. 3)."""
    params = QuadrotorParams()
    dt = 1e-4
    # mjd_transitionFD does not support RK4: semi-implicit Euler at a small step instead.
    scene = build_scene(params, np.array([[0.0, 0.0, 2.0]]), timestep=dt, integrator="euler")
    m = scene.model
    d = mujoco.MjData(m)
    d.ctrl[:] = params.hover_thrust / 4
    mujoco.mj_forward(m, d)
    nx = 2 * m.nv + m.na
    assert nx == 12 and m.nu == 4
    A_d, B_d = np.zeros((nx, nx)), np.zeros((nx, m.nu))
    mujoco.mjd_transitionFD(m, d, 1e-6, True, A_d, B_d, None, None)
    A_c = ((A_d - np.eye(nx)) / dt)[np.ix_(MJ_OF_PAPER, MJ_OF_PAPER)]
    B_c = (B_d / dt)[MJ_OF_PAPER] @ Mixer(params).input_to_thrust  # d/du = d/df df/du
    return A_c, B_c, dt


def test_hover_model_matches_mujoco_transition_derivatives(params, mujoco_hover_linearization):
    """Semi-implicit Euler: v' = v + dt a(q, v, u), q' = q + dt v'. The velocity rows of
    (A_d - I)/dt are then a's Jacobian exactly (FD noise ~1e-10/dt = 1e-6); the position
    rows carry dt * (velocity rows), a first-order error bounded by dt max|A|, |B|."""
    A_c, B_c, dt = mujoco_hover_linearization
    lm = linearize(np.zeros((1, 3)), params)
    A, B = lm.A[0], lm.B[0]
    vel_rows = F.RATES.tolist() + F.VEL.tolist()
    pos_rows = F.ANGLES.tolist() + F.POS.tolist()
    np.testing.assert_allclose(A_c[vel_rows], A[vel_rows], rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(B_c[vel_rows], B[vel_rows], rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(A_c[pos_rows], A[pos_rows], rtol=0,
                               atol=1.01 * dt * np.abs(A).max() + 1e-5)
    np.testing.assert_allclose(B_c[pos_rows], B[pos_rows], rtol=0,
                               atol=1.01 * dt * np.abs(B).max() + 1e-5)


def test_mujoco_hover_entries_that_matter(params, mujoco_hover_linearization):
    """The couplings the controller lives on, from MuJoCo, against their closed forms."""
    A_c, B_c, _ = mujoco_hover_linearization
    g, m, l = params.gravity, params.mass, params.arm_length
    assert A_c[F.DX, F.THETA] == pytest.approx(g, rel=1e-6)  # pitch forward -> +x
    assert A_c[F.DY, F.PHI] == pytest.approx(-g, rel=1e-6)  # roll right -> -y
    assert A_c[F.DX, F.DX] == pytest.approx(-params.Kftx / m, rel=1e-3)
    assert A_c[F.DZ, F.DZ] == pytest.approx(-params.Kftz / m, rel=1e-3)
    assert B_c[F.DPHI, 1] == pytest.approx(l / params.Ix, rel=1e-6)
    assert B_c[F.DTHETA, 2] == pytest.approx(l / params.Iy, rel=1e-6)
    assert B_c[F.DPSI, 3] == pytest.approx(1 / params.Iz, rel=1e-6)
    assert B_c[F.DZ, 0] == pytest.approx(1 / m, rel=1e-6)
    # no cross-coupling at hover: each input drives only its own channel
    for j, row in enumerate([F.DZ, F.DPHI, F.DTHETA, F.DPSI]):
        others = [r for r in F.RATES.tolist() + F.VEL.tolist() if r != row]
        np.testing.assert_allclose(B_c[others, j], 0.0, atol=1e-5)
