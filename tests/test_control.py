"""LQR per rule (Eq. 22-24) and the PDC law (Eq. 18, read as in laws/pdc/law.py) against
closed forms and an independent Riccati solver; the fast Riccati path (riccati.py) against
python-control's."""

import control as ct
import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, note, settings, strategies as st

from quadformation import frames as F
from quadformation import riccati
from quadformation.laws.pdc.law import LqrWeights, PDCController, design_lqr
from quadformation.errors import ParameterError
from quadformation.fuzzy import RuleBase, TSModel
from quadformation.config.vehicle import QuadrotorParams

PARAMS = QuadrotorParams()


@pytest.fixture(scope="module", params=["paper", "grid"])
def design(request):
    model = TSModel.build(RuleBase.make(request.param), PARAMS)
    return model, design_lqr(model)


def test_each_gain_solves_its_riccati_equation(design):
    model, gains = design
    Q, R = gains.Q, gains.R
    Rinv = np.linalg.inv(R)
    for A, B, K, P in zip(model.local.A, model.local.B, gains.K, gains.P):
        residual = A.T @ P + P @ A - P @ B @ Rinv @ B.T @ P + Q
        assert np.abs(residual).max() < 1e-9 * max(1.0, np.abs(P).max())
        np.testing.assert_allclose(K, Rinv @ B.T @ P, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(P, P.T, atol=1e-10)
        assert np.linalg.eigvalsh(P).min() > 0
        # an independent solver gives the same stabilizing solution
        np.testing.assert_allclose(P, scipy.linalg.solve_continuous_are(A, B, Q, R),
                                   rtol=1e-7, atol=1e-8)


def test_every_rule_closed_loop_is_hurwitz(design):
    model, gains = design
    for A, B, K, E in zip(model.local.A, model.local.B, gains.K, gains.closed_loop_eigs):
        eig = np.linalg.eigvals(A - B @ K)
        assert eig.real.max() < -1.0  # measured -1.43 1/s for the default weights
        np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(E), atol=1e-8)
    assert gains.max_real_eig < -1.0


def test_altitude_gain_is_near_its_double_integrator_value():
    """At hover z is decoupled: z_ddot = u1 / m - (K_ftz / m) z_dot. With a 1/m input gain,
    K_z = sqrt(q_z / r_1) exactly (friction changes only the velocity gain)."""
    model = TSModel.build(RuleBase.make("paper"), PARAMS)
    w = LqrWeights()
    gains = design_lqr(model, w)
    assert gains.K[1, 0, F.Z] == pytest.approx(np.sqrt(w.pos_z / w.thrust), rel=1e-9)


def test_lqr_weights_reject_bad_values():
    with pytest.raises(ParameterError, match="thrust"):
        LqrWeights(thrust=0.0)
    with pytest.raises(ParameterError, match="angle"):
        LqrWeights(angle=-1.0)


def relative(a, b):
    return np.linalg.norm(np.asarray(a) - b) / np.linalg.norm(b)


# --- the fast Riccati path (riccati.py) ----------------------------------------------

@pytest.mark.parametrize("rules", ["paper", "grid"])
def test_schur_design_equals_python_control_on_every_rule(rules):
    """Laub's method passes its check on every rule and gives python-control's K and P
    (measured: within 3e-14 relative on the paper's rule base)."""
    model = TSModel.build(RuleBase.make(rules), PARAMS)
    w = LqrWeights()
    for A, B in zip(model.local.A, model.local.B):
        P, K, E, check = riccati.care_schur(A, B, w.Q, w.R)
        assert check.passed, check
        K0, P0, E0 = ct.lqr(A, B, w.Q, w.R)
        assert relative(K, K0) <= 1e-9 and relative(P, P0) <= 1e-9
        np.testing.assert_allclose(K, K0, rtol=1e-9, atol=1e-9 * np.abs(K0).max())
        np.testing.assert_allclose(np.sort_complex(E), np.sort_complex(E0), atol=1e-9)
        assert riccati.lqr(A, B, w.Q, w.R).method == "schur"


def random_system(seed, n, m, scale_exp):
    """A random (almost surely stabilizable) system with positive definite diagonal weights."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) / np.sqrt(n) * 10.0**scale_exp
    B = rng.normal(size=(n, m))
    Q = np.diag(10.0 ** rng.uniform(-1, 1, n))
    R = np.diag(10.0 ** rng.uniform(-1, 1, m))
    return A, B, Q, R


def fast_design(A, B, Q, R):
    """care_schur's result where it passes its check, else None (failed check, or raised)."""
    try:
        result = riccati.care_schur(A, B, Q, R)
    except np.linalg.LinAlgError:
        return None
    return result if result[3].passed else None


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12), m=st.integers(1, 4),
       scale_exp=st.floats(-0.5, 0.5))
def test_lqr_equals_python_control_on_random_systems(seed, n, m, scale_exp):
    """Where the fast path passes its check its K and P are python-control's to 1e-9;
    where it does not, :func:`riccati.lqr` returns python-control's own answer."""
    A, B, Q, R = random_system(seed, n, m, scale_exp)
    K0, P0, E0 = ct.lqr(A, B, Q, R)
    fast = fast_design(A, B, Q, R)
    if fast is not None:
        P, K, E, check = fast
        note(repr(check))
        assert relative(K, K0) <= 1e-9 and relative(P, P0) <= 1e-9
        np.testing.assert_allclose(P, P.T, rtol=0, atol=0)
        assert np.linalg.eigvalsh(P).min() > 0
    sol = riccati.lqr(A, B, Q, R)
    assert sol.method == ("schur" if fast is not None else "python-control")
    assert relative(sol.K, K0) <= 1e-9 and relative(sol.P, P0) <= 1e-9


def test_fast_path_is_the_common_case_on_random_systems():
    """The check is not so strict that the fallback does the work: on 200 fixed draws
    with two or more inputs the fast path is taken almost always (measured: 187)."""
    rng = np.random.default_rng(7)
    passed = 0
    for k in range(200):
        n, m = int(rng.integers(2, 13)), int(rng.integers(2, 5))
        A, B, Q, R = random_system(k, n, m, 0.0)
        passed += fast_design(A, B, Q, R) is not None
    assert passed >= 170


def test_fallback_is_taken_where_the_schur_solution_fails_its_check():
    """Cheap control of a double integrator (r = 1e-10): forming B R^-1 B^T costs Laub's
    method ~6 digits (residual 4e-7 of ||Q||, P off by 4.5e-7); scipy's extended pencil
    never inverts R.
    With Q = I the closed form is b = sqrt(r), c = sqrt(r (1 + 2 b)), a = c / sqrt(r) for
    P = [[a, b], [b, c]]: the returned design is nearer to it than Laub's."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    Q, R = np.eye(2), np.array([[1e-10]])
    P_fast, _, _, check = riccati.care_schur(A, B, Q, R)
    assert check.stable_count == 2 and not check.passed
    assert check.residual > riccati.RESIDUAL_TOL
    sol = riccati.lqr(A, B, Q, R)
    assert sol.method == "python-control"
    K0, P0, _ = ct.lqr(A, B, Q, R)
    np.testing.assert_array_equal(sol.K, K0)
    np.testing.assert_array_equal(sol.P, P0)
    r = 1e-10
    b = np.sqrt(r)
    c = np.sqrt(r * (1 + 2 * b))
    exact = np.array([[c / b, b], [b, c]])
    assert relative(sol.P, exact) < 1e-9
    assert relative(sol.P, exact) < relative(P_fast, exact)


def test_fallback_keeps_python_controls_errors():
    """A singular R fails the fast path before any check; the error is python-control's,
    and design_lqr words it as before."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(Exception) as fast:
        riccati.lqr(A, B, np.eye(2), np.zeros((1, 1)))
    with pytest.raises(Exception) as slow:
        ct.lqr(A, B, np.eye(2), np.zeros((1, 1)))
    assert type(fast.value) is type(slow.value) and str(fast.value) == str(slow.value)


def test_unstabilizable_rule_keeps_its_error_message():
    """Zero position weights leave the rules without a stable loop: the same ParameterError."""
    model = TSModel.build(RuleBase.make("paper"), PARAMS)
    with pytest.raises(ParameterError, match="without a stable closed loop"):
        design_lqr(model, LqrWeights(pos_xy=0.0))


def test_designs_are_memoized_and_cannot_be_corrupted():
    model = TSModel.build(RuleBase.make("paper"), PARAMS)
    w = LqrWeights(angle=4.25)  # weights no other test uses: the first design is a miss
    riccati.clear_cache()
    first = design_lqr(model, w)
    K, P, E = first.K.copy(), first.P.copy(), first.closed_loop_eigs.copy()
    first.K[:] = 0.0  # the caller's arrays are its own
    first.P[:] = 0.0
    again = design_lqr(model, w)
    np.testing.assert_array_equal(again.K, K)
    np.testing.assert_array_equal(again.P, P)
    np.testing.assert_array_equal(again.closed_loop_eigs, E)
    A, B = model.local.A[0], model.local.B[0]
    sol = riccati.lqr(A, B, w.Q, w.R)
    assert riccati.lqr(A.copy(), B.copy(), w.Q, w.R) is sol  # same bytes: a hit
    for a in (sol.K, sol.P, sol.closed_loop_eigs):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 1.0
    A2 = A.copy()
    A2[0, 0] = np.nextafter(A2[0, 0], 1.0)  # one ulp: another design
    assert riccati.lqr(A2, B, w.Q, w.R) is not sol


def test_design_cache_is_bounded_least_recently_used():
    cache = riccati._DesignCache(3)
    for k in range(5):
        cache.put((k,), k)
        cache.get((0,))  # kept in use
    assert len(cache) == 3
    assert cache.get((0,)) == 0 and cache.get((4,)) == 4 and cache.get((3,)) == 3
    assert cache.get((1,)) is None and cache.get((2,)) is None


# --- the PDC law ---------------------------------------------------------------------

def controller(rules, trim):
    model = TSModel.build(rules, PARAMS)
    return PDCController(model, design_lqr(model), trim=trim), model


def test_pdc_at_a_centre_with_zero_error_gives_that_rules_trim():
    """With narrow memberships one rule is active at its centre: u = u_i exactly."""
    rules = RuleBase.make("grid", sigma_tilt_deg=1.5, sigma_yaw_deg=3.0)
    ctl, model = controller(rules, "rules")
    x = model.local.x_op.copy()
    x[:, F.POS] = [1.0, -2.0, 3.0]  # position is not a decision variable
    out = ctl.command(x, x.copy())
    np.testing.assert_allclose(out.u, model.local.u_op, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(out.mu, np.eye(27), atol=1e-15)


def test_pdc_rules_trim_blends_thrusts_in_closed_form():
    """Paper rule base, default widths, zero error: u1 = sum mu_i m g / (cos phi_i cos theta_i).
    Level hover: 3 hover + 2 yaw rules at m g, 4 tilted at m g / cos 30 deg, the tilted
    ones weighing 2^-4 against 1."""
    ctl, model = controller(RuleBase.make("paper"), "rules")
    mg = PARAMS.hover_thrust
    x = np.zeros((1, 12))
    u = ctl.command(x, x.copy()).u[0]
    w, c = 2.0**-4, np.cos(np.deg2rad(30))
    expected = mg * (3 + 2 * w + 4 * w / c) / (3 + 6 * w)
    np.testing.assert_allclose(u, [expected, 0, 0, 0], atol=1e-12)
    assert u[0] > mg  # the blend over-lifts at hover: the altitude bias of trim="rules"
    # at the psi = 60 deg centre: itself 1, hover 3 w, psi = -60 w^4, tilted rules w^2
    x[0, F.PSI] = np.deg2rad(60)
    expected = mg * (1 + 3 * w + w**4 + 4 * w**2 / c) / (1 + 3 * w + w**4 + 4 * w**2)
    assert ctl.command(x, x.copy()).u[0, 0] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("rules", ["paper", "grid"])
def test_pdc_attitude_trim_is_the_altitude_holding_thrust(rules):
    ctl, _ = controller(RuleBase.make(rules), "attitude")
    rng = np.random.default_rng(11)
    x = rng.normal(size=(20, 12))
    x[:, F.ANGLES] = rng.uniform(-0.6, 0.6, (20, 3))
    out = ctl.command(x, x.copy())
    expected = PARAMS.hover_thrust / (np.cos(x[:, F.PHI]) * np.cos(x[:, F.THETA]))
    np.testing.assert_allclose(out.u[:, 0], expected, rtol=1e-13)
    np.testing.assert_allclose(out.u[:, 1:], 0.0, atol=1e-13)
    np.testing.assert_allclose(out.mu.sum(axis=1), 1.0, rtol=1e-13)


def test_pdc_feedback_is_the_blended_gain():
    """u - trim = -sum mu_i K_i (x - x_ref), written out."""
    ctl, model = controller(RuleBase.make("paper"), "attitude")
    rng = np.random.default_rng(2)
    x = rng.normal(scale=0.3, size=(1, 12))
    x_ref = rng.normal(scale=0.3, size=(1, 12))
    out = ctl.command(x, x_ref)
    mu = model.weights(x[0])
    fb = sum(mu[i] * ctl.gains.K[i] @ (x[0] - x_ref[0]) for i in range(9))
    trim = PARAMS.hover_thrust / (np.cos(x[0, F.PHI]) * np.cos(x[0, F.THETA]))
    np.testing.assert_allclose(out.u[0], np.array([trim, 0, 0, 0]) - fb, rtol=1e-12,
                               atol=1e-12)


def test_pdc_wraps_the_yaw_error():
    """psi_ref = pi - 0.01 and psi = -pi + 0.01 are 0.02 rad apart, not 2 pi - 0.02."""
    ctl, _ = controller(RuleBase.make("paper"), "attitude")
    x_ref = np.zeros((1, 12))
    x_ref[0, F.PSI] = np.pi - 0.01
    x = x_ref.copy()
    x[0, F.PSI] = -np.pi + 0.01
    u = ctl.command(x, x_ref).u[0]
    k_yaw = ctl.gains.K[:, 3, F.PSI].max()
    assert abs(u[3]) <= 0.02 * k_yaw * (1 + 1e-9)
    assert u[3] < 0  # +0.02 rad of error: turn back
    # the same angle written without the wrap gives the same command
    x2 = x.copy()
    x2[0, F.PSI] = np.pi + 0.01
    np.testing.assert_allclose(ctl.command(x2, x_ref).u, u[None], rtol=1e-12, atol=1e-15)


def test_pdc_rejects_unknown_trim():
    model = TSModel.build(RuleBase.make("paper"), PARAMS)
    with pytest.raises(ParameterError, match="trim"):
        PDCController(model, design_lqr(model), trim="hover")
