"""The PDC common-Lyapunov LMI test (quadformation.stability) on cases with known answers,
then on the default design, whose result docs/control.md states."""

import sys

import numpy as np
import pytest

from quadformation import frames as F
from quadformation.laws.pdc.law import design_lqr
from quadformation.fuzzy import RuleBase, TSModel
from quadformation.config.vehicle import QuadrotorParams
from quadformation.stability import (check_design, check_pdc_stability, decay_rate_bracket,
                                     pdc_lmi_matrices, unique_rules)

pytest.importorskip("cvxpy")


def shorten_narendra_cqlf_exists(A1, A2):
    """Two Hurwitz 2 x 2 matrices have a common quadratic Lyapunov function iff A1 A2 and
    A1 A2^-1 have no negative real eigenvalue (Shorten & Narendra)."""
    for M in (A1 @ A2, A1 @ np.linalg.inv(A2)):
        ev = np.linalg.eigvals(M)
        if np.any((np.abs(ev.imag) < 1e-12) & (ev.real < 0)):
            return False
    return True


def autonomous(*mats):
    """Rules with no input (B = 0, K = 0), so that G_ij = A_i."""
    A = np.array(mats, dtype=float)
    r, n = A.shape[:2]
    return A, np.zeros((r, n, 1)), np.zeros((r, 1, n))


def test_two_rules_with_a_known_common_lyapunov_function():
    """G_ij = S_i - I with S_i skew: P = I gives G + G^T = -2 I for every G_ij, H_ij, so the
    best decay rate is exactly 1 (the eigenvalues are -1 +- i s)."""
    S1 = np.array([[0.0, 3.0], [-3.0, 0.0]])
    S2 = np.array([[0.0, -0.5], [0.5, 0.0]])
    B = np.broadcast_to(np.eye(2), (2, 2, 2)).copy()
    K = np.broadcast_to(np.eye(2), (2, 2, 2)).copy()
    res = check_pdc_stability(np.array([S1, S2]), B, K)
    assert res.feasible is True
    assert res.n_rules == 2 and res.n_lmis == 3
    assert res.decay_rate == pytest.approx(1.0, abs=1e-3)
    assert res.max_lmi_eig < 0 and res.min_eig_P >= 1 - 1e-6
    assert shorten_narendra_cqlf_exists(S1 - np.eye(2), S2 - np.eye(2))


def test_decay_rate_bisection_on_a_non_normal_system():
    """One rule G = [[-1, 10], [0, -2]]: P = I only certifies -3.52 1/s, but a Lyapunov
    function of G + alpha I exists for every alpha < 1 = -max Re eig(G)."""
    A, B, K = autonomous([[-1.0, 10.0], [0.0, -2.0]])
    lo, hi = decay_rate_bracket(A)
    assert lo == pytest.approx((3 - np.sqrt(101)) / 2) and hi == pytest.approx(1.0)
    res = check_pdc_stability(A, B, K, decay_tol=1e-4)
    assert res.feasible is True
    assert res.decay_rate == pytest.approx(1.0, abs=2e-4)


def test_switching_counterexample_is_infeasible():
    """Two stable rules (eigenvalues -0.1 +- 1.41 i) that a switching signal can destabilize
    (the classic example of Liberzon & Morse, IEEE Control Systems Magazine, 1999): no
    common quadratic Lyapunov function, as the Shorten-Narendra test confirms. The best
    common P is I, with decay rate -0.4 (a brute-force search over P = [[1, b], [b, c]]
    finds the same)."""
    A1 = np.array([[-0.1, -1.0], [2.0, -0.1]])
    A2 = np.array([[-0.1, -2.0], [1.0, -0.1]])
    assert np.linalg.eigvals(A1).real.max() < 0 and np.linalg.eigvals(A2).real.max() < 0
    assert not shorten_narendra_cqlf_exists(A1, A2)
    res = check_pdc_stability(*autonomous(A1, A2))
    assert res.feasible is False
    assert res.decay_rate == pytest.approx(-0.4, abs=2e-3)
    assert res.max_lmi_eig > 0
    # each rule alone is certified
    for A in (A1, A2):
        assert check_pdc_stability(*autonomous(A), decay_rate=False).feasible is True


def test_missing_cvxpy_is_reported_not_raised(monkeypatch):
    monkeypatch.setitem(sys.modules, "cvxpy", None)  # makes "import cvxpy" fail
    res = check_pdc_stability(*autonomous([[-1.0, 0.0], [0.0, -1.0]]))
    assert res.feasible is None and res.solver == "none"
    assert "quadformation[lmi]" in res.message


# --- the default design ---------------------------------------------------------------

PARAMS = QuadrotorParams()
MODEL = TSModel.build(RuleBase.make("paper"), PARAMS)
GAINS = design_lqr(MODEL)
#: the paper's list without its two extra copies of hover
DISTINCT = [0, 1, 2, 3, 5, 6, 8]
TILT_RULES = [0, 1, 2, 3, 5]  # phi = -30, hover, phi = 30, theta = -30, theta = 30 deg
YAW_RULES = [1, 6, 8]  # hover, psi = -60, psi = 60 deg


def test_duplicate_rules_are_removed():
    np.testing.assert_array_equal(unique_rules(MODEL.local.A, MODEL.local.B, GAINS.K),
                                  DISTINCT)
    diag, cross = pdc_lmi_matrices(MODEL.local.A[DISTINCT], MODEL.local.B[DISTINCT],
                                   GAINS.K[DISTINCT])
    assert diag.shape == (7, 12, 12) and cross.shape == (21, 12, 12)
    # each H_ij is Hurwitz: the necessary condition holds, only the common P is missing
    assert max(np.linalg.eigvals(m).real.max() for m in cross) < 0


def test_default_design_is_not_certified():
    """docs/control.md: the default paper design fails the common-P test."""
    res = check_design(MODEL, GAINS, decay_rate=False)
    assert res.feasible is False
    assert res.n_rules == 7 and res.n_lmis == 28


@pytest.mark.slow
def test_default_design_misses_by_a_decay_rate_of_0_45():
    """Not by a numerical hair: the best certified decay rate is -0.448 1/s (independent
    of state scaling and of the solver, CLARABEL or SCS)."""
    res = check_design(MODEL, GAINS)
    assert res.feasible is False
    assert -0.5 < res.decay_rate < -0.4


def test_yaw_rules_are_rotated_copies_of_hover():
    """Why: the psi = +-60 deg loops are the hover loop with (x, x_dot, y, y_dot) rotated
    by psi and the tilt states not, G_psi = T G_0 T^-1 exactly (Q is rotation invariant, so
    K_psi = K_0 T^-1). No single quadratic form decreases along all three."""
    G = MODEL.local.A - np.einsum("rij,rjk->rik", MODEL.local.B, GAINS.K)
    for i, psi in ((6, -np.pi / 3), (8, np.pi / 3)):
        c, s = np.cos(psi), np.sin(psi)
        T = np.eye(12)
        for a, b in ((F.X, F.Y), (F.DX, F.DY)):
            T[np.ix_([a, b], [a, b])] = [[c, -s], [s, c]]
        np.testing.assert_allclose(G[i], T @ G[1] @ np.linalg.inv(T), atol=1e-9)
    res = check_pdc_stability(MODEL.local.A[YAW_RULES], MODEL.local.B[YAW_RULES],
                              GAINS.K[YAW_RULES], decay_rate=False)
    assert res.feasible is False


@pytest.mark.slow
def test_yaw_rules_miss_in_any_state_scaling():
    """The yaw rules' best decay rate is well below 0, and the same in Bryson-scaled
    states: not a conditioning artefact."""
    res = check_pdc_stability(MODEL.local.A[YAW_RULES], MODEL.local.B[YAW_RULES],
                              GAINS.K[YAW_RULES], decay_tol=1e-2)
    assert res.feasible is False and res.decay_rate < -0.2  # measured -0.327 1/s
    # the same in Bryson-scaled states z_k = sqrt(Q_kk) x_k
    scaled = check_pdc_stability(MODEL.local.A[YAW_RULES], MODEL.local.B[YAW_RULES],
                                 GAINS.K[YAW_RULES], decay_tol=1e-2,
                                 state_scale=1 / np.sqrt(np.diag(GAINS.Q)))
    assert scaled.feasible is False
    assert scaled.decay_rate == pytest.approx(res.decay_rate, abs=2e-2)


def test_tilt_rules_alone_are_certified():
    """Without the yaw rules (phi, theta = 0, +-30 deg) a common P exists (docs/control.md:
    best decay rate 0.25 1/s)."""
    res = check_pdc_stability(MODEL.local.A[TILT_RULES], MODEL.local.B[TILT_RULES],
                              GAINS.K[TILT_RULES], decay_rate=False)
    assert res.feasible is True and res.max_lmi_eig < 0
