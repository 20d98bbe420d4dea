"""Integral action (control.integral, the LQI), heading-frame errors (control.frame) and the
pre-flight check's warn mode (control.preflight) of the pdc and lqr laws.

Closed forms: the augmented model, the integral gains' Riccati identity, zero steady error
under a constant force on an independent linear model, the clamp; the kernel against its
un-compiled self; yaw-equivariance of the heading frame; the acceptance flights (slow).
"""

import math
import warnings

import numpy as np
import pytest
import scipy.linalg as sl
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from quadformation.config.vehicle import QuadrotorParams
from quadformation.errors import QuadformationError
from quadformation.fuzzy import RuleBase, TSModel
from quadformation.jit import uncompiled
from quadformation.laws.pdc.design import PreflightWarning, build_lqr, build_pdc
from quadformation.laws.pdc.law import (N_AUG, PDCController, augment,
                                        blended_hover_max_eig, design_lqr, heading_transform,
                                        pdc_update)
from quadformation.laws.pdc.weights import LqrWeights
from quadformation.linearize import jacobians, operating_state, trim_input
from quadformation.scenario import load_scenario

PARAMS = QuadrotorParams()
MODEL = TSModel.build(RuleBase.make("paper"), PARAMS)
W = LqrWeights()
GAINS_I = design_lqr(MODEL, W, integral=True)
DT = 0.004
PDC_I = PDCController(MODEL, GAINS_I, dt=DT, int_limit=W.int_limit)
HOVER = TSModel.build(RuleBase(centres=np.zeros((1, 3)), sigmas=MODEL.rules.sigmas), PARAMS)
LQR_H = PDCController(HOVER, design_lqr(HOVER, W), heading=True)
LQR_W = PDCController(HOVER, design_lqr(HOVER, W))
FINITE = st.floats(-3.0, 3.0)
FAST = settings(max_examples=40, deadline=None, derandomize=True)


def test_augmented_model_integrates_the_positions():
    A, B = augment(MODEL.local.A, MODEL.local.B)
    assert A.shape == (9, N_AUG, N_AUG) and B.shape == (9, N_AUG, 4)
    np.testing.assert_array_equal(A[:, :12, :12], MODEL.local.A)
    np.testing.assert_array_equal(A[:, :, 12:], 0.0)  # nothing depends on the integrals
    for a, j in enumerate((6, 8, 10)):
        row = np.zeros(N_AUG)
        row[j] = 1.0
        np.testing.assert_array_equal(A[:, 12 + a], np.broadcast_to(row, (9, N_AUG)))
    np.testing.assert_array_equal(B[:, 12:], 0.0)


def test_integral_gains_satisfy_the_riccati_identity():
    """A state whose column of A is zero (each integral) has, from the diagonal of the
    Riccati equation, sum_u r_u K[u, n]^2 = q_n exactly; at hover the z integral acts
    through u1 alone, so K[u1, int z] = sqrt(q / r1) = 2 N/(m s)."""
    r = np.diag(W.R)
    for K in GAINS_I.K:
        got = np.einsum("u,ua->a", r, K[:, 12:] ** 2)
        np.testing.assert_allclose(got, np.diag(W.Q_int), rtol=1e-8)
    hover = 1  # the paper's rule order: (-30 phi, hover, +30 phi, ...)
    assert GAINS_I.K[hover, 0, 14] == pytest.approx(math.sqrt(W.pos_int_z / W.thrust), rel=1e-9)
    assert GAINS_I.closed_loop_eigs.real.max() < -0.1


@pytest.mark.parametrize("side_force", [0.0, 0.3])
def test_kernel_zero_steady_error_under_a_constant_force(side_force):
    """An independent model: the hover linearization, discretized exactly (ZOH at the
    control period), with a constant downward force of 15 % of the weight (a plant 15 %
    heavier than the model) and optionally a sideways force (N). The LQI kernel brings
    every position error to zero; with the vertical force alone the integrals sit where
    the closed form puts them: K_int s = d (the commands cancel the force), |s_z| ~ d / 2."""
    e = np.zeros(3)
    A, B = jacobians(operating_state(e), trim_input(e, PARAMS), PARAMS)
    M = sl.expm(np.block([[A, B], [np.zeros((4, 16))]]) * DT)
    Ad, Bd = M[:12, :12], M[:12, 12:]
    law = PDC_I.law()
    x_op = operating_state(e)
    x, ref = x_op.copy(), x_op.copy()
    state = np.zeros(3)
    u, mu = np.zeros(4), np.zeros(9)
    d = np.array([-0.15 * PARAMS.hover_thrust, 0.0, 0.0, 0.0])  # an input-side force
    d_y = np.zeros(12)
    d_y[9] = side_force / PARAMS.mass * DT                             # m/s per step, on y_dot
    for _ in range(int(30 / DT)):
        pdc_update(law.params, state, x, ref, 0.0, u, mu)
        du = u - trim_input(e, PARAMS)
        x = x_op + Ad @ (x - x_op) + Bd @ (du + d) + d_y
    assert np.abs(x[[6, 8, 10]] - ref[[6, 8, 10]]).max() < 1e-6
    if side_force:  # the tilt it needs couples into u1 through the attitude trim
        return
    # closed form of the steady integrals: the blended integral gains cancel the force
    K_int = np.einsum("r,rji->ij", mu, law.params.K_int)  # stored (r, 3, 4), state-major
    assert (K_int @ state)[0] == pytest.approx(d[0], rel=1e-4)
    assert abs(state[2]) == pytest.approx(0.15 * PARAMS.hover_thrust / 2.0, rel=0.05)


def test_integrators_are_clamped():
    law = PDC_I.law()
    x, ref = operating_state(np.zeros(3)), operating_state(np.zeros(3))
    x[[6, 8, 10]] = [100.0, -100.0, 50.0]
    state = np.zeros(3)
    u, mu = np.zeros(4), np.zeros(9)
    for _ in range(1000):
        pdc_update(law.params, state, x, ref, 0.0, u, mu)
    np.testing.assert_array_equal(state, [W.int_limit_xy, -W.int_limit_xy, W.int_limit_z])


def test_integral_off_is_the_original_kernel():
    """Off means exactly off: the default law keeps no state and its options are off (the
    flights are the recorded ones: tests/test_identity.py); one kernel serves both."""
    pdc = build_pdc(load_scenario("x"))
    assert pdc.law().update is pdc_update and pdc.law().state_size == 0
    assert not pdc.law().params.integral and not pdc.law().params.heading
    lqi = build_pdc(load_scenario("x", ["control.integral=true"]))
    assert lqi.law().update is pdc_update and lqi.law().state_size == 3
    assert lqi.law().params.integral


@FAST
@given(arrays(np.float64, 12, elements=FINITE), arrays(np.float64, 12, elements=FINITE),
       arrays(np.float64, 3, elements=FINITE), st.booleans())
def test_ext_kernel_equals_its_uncompiled_self(x, ref, s0, heading):
    params = (PDCController(MODEL, GAINS_I, heading=heading, dt=DT) if heading
              else PDC_I).law().params
    out = []
    for fn in (pdc_update, uncompiled(pdc_update)):
        s, u, mu = s0.copy(), np.zeros(4), np.zeros(9)
        fn(params, s, x, ref, 0.3, u, mu)
        out.append((s, u, mu))
    for a, b in zip(*out):
        np.testing.assert_array_equal(a, b)


@FAST
@given(arrays(np.float64, 12, elements=FINITE), arrays(np.float64, 12, elements=FINITE))
def test_heading_frame_at_yaw_zero_is_the_world_law(x, ref):
    ref[4] = 0.0
    a, b = np.zeros(4), np.zeros(4)
    pdc_update(LQR_W.law().params, np.zeros(0), x, ref, 0.2, a, np.zeros(1))
    pdc_update(LQR_H.law().params, np.zeros(0), x, ref, 0.2, b, np.zeros(1))
    np.testing.assert_array_equal(a, b)


@FAST
@given(arrays(np.float64, 12, elements=FINITE), arrays(np.float64, 12, elements=FINITE),
       st.floats(-math.pi, math.pi))
def test_heading_frame_is_yaw_equivariant(x, ref, yaw):
    """Rotating a problem (positions, velocities, headings) about z by any yaw leaves the
    heading-frame law's command unchanged."""
    ref[4] = 0.0
    x[4] = np.clip(x[4], -2.0, 2.0)
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s], [s, c]])
    xr, rr = x.copy(), ref.copy()
    for v in (xr, rr):
        v[[6, 8]] = R @ v[[6, 8]]
        v[[7, 9]] = R @ v[[7, 9]]
        v[4] += yaw
    a, b = np.zeros(4), np.zeros(4)
    pdc_update(LQR_H.law().params, np.zeros(0), x, ref, 0.0, a, np.zeros(1))
    pdc_update(LQR_H.law().params, np.zeros(0), xr, rr, 0.0, b, np.zeros(1))
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_heading_transform_rotates_the_horizontal_pairs():
    T = heading_transform(math.pi / 2)
    e = np.zeros(12)
    e[6], e[9] = 1.0, 2.0   # 1 m along world x, 2 m/s along world y
    h = T @ e
    assert h[8] == pytest.approx(-1.0) and h[7] == pytest.approx(2.0)
    np.testing.assert_allclose(heading_transform(0.0), np.eye(12))


def test_world_lqr_is_refused_at_45_deg_and_the_heading_frame_is_not():
    yaw = ["leader.yaw_deg=45", "control.law=lqr"]
    with pytest.raises(QuadformationError, match="control.preflight = 'warn'"):
        from quadformation.sim import Loop
        Loop.build(load_scenario("x", yaw))
    heading = build_lqr(load_scenario("x", yaw + ["control.frame=heading"]))
    world0 = build_lqr(load_scenario("x", ["control.law=lqr"]))
    assert heading.preflight_max_eig == pytest.approx(world0.preflight_max_eig, abs=1e-9)
    # the same with the integrators: the augmented loop rotated is the augmented loop
    g = design_lqr(HOVER, W, integral=True)
    assert (blended_hover_max_eig(HOVER, g, math.radians(45), heading=True)
            == pytest.approx(blended_hover_max_eig(HOVER, g, 0.0), abs=1e-9))
    assert blended_hover_max_eig(HOVER, g, math.radians(45)) > 0  # world frame: unstable


@pytest.mark.slow
def test_warn_flies_and_records_the_predicted_instability():
    from quadformation.metrics import compute_metrics
    from quadformation.sim import simulate

    sc = load_scenario("x", ["leader.yaw_deg=45", "control.law=lqr", "control.preflight=warn",
                             "sim.duration=2", "sim.final_window=1"])
    with pytest.warns(PreflightWarning, match="yaw_deg = 45"):
        res = simulate(sc, progress=False)
    m = compute_metrics(res).as_dict()
    assert m["preflight_max_eig"] == pytest.approx(0.1615, abs=1e-3)
    assert "preflight_max_eig" not in compute_metrics(
        simulate(load_scenario("x", ["sim.duration=0.1", "sim.final_window=0.1"]),
                 progress=False)).as_dict()


@pytest.mark.parametrize("bad, match", [
    (["control.law=pid", "control.integral=true"], "pos_i_xy"),
    (["control.frame=heading"], "law = 'lqr'"),
    (["control.preflight=maybe"], "refuse"),
])
def test_bad_settings_name_key_and_fix(bad, match):
    with pytest.raises(QuadformationError, match=match):
        load_scenario("x", bad)


@pytest.mark.slow
def test_augmented_lmi_misses_by_a_decay_rate_of_0_65():
    """The certificate of the augmented loop (n = 15; docs/control.md section 8): not found
    for the paper's rules, as without the integrators, and not by a numerical hair."""
    pytest.importorskip("cvxpy")
    from quadformation.stability import check_design

    res = check_design(MODEL, GAINS_I, decay_tol=1e-2)
    assert res.n_rules == 7 and "n = 15" in res.message
    assert res.feasible is False and -0.7 < res.decay_rate < -0.6  # measured -0.654 1/s


# --- the acceptance flights ---------------------------------------------------------------

def _fly(name, overrides):
    from quadformation.metrics import compute_metrics
    from quadformation.sim import simulate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = simulate(load_scenario(name, overrides), progress=False)
    assert res.status == "completed"
    return res, compute_metrics(res)


@pytest.mark.slow
def test_lqi_holds_a_heavier_plant_to_a_centimetre():
    """Acceptance: a plant 15 % heavier than the model; without integral action the
    leader hangs (M - m) g / K_z = 18.0 cm low, with it < 1 cm."""
    off, _ = _fly("x", ["plant.mass=1.15"])
    on, _ = _fly("x", ["plant.mass=1.15", "control.integral=true"])
    sag = lambda r: abs(r.state[-1, 0, 10] - r.ref[-1, 0, 10])  # noqa: E731
    assert sag(off) == pytest.approx(0.15 * PARAMS.hover_thrust / 4.0, rel=0.02)
    assert sag(on) < 0.01


@pytest.mark.slow
def test_lqi_cuts_the_gusty_downwind_error_three_times():
    x_rms = lambda r: np.sqrt(np.mean((r.state[:, 0, 6] - r.ref[:, 0, 6]) ** 2))  # noqa: E731
    off, _ = _fly("gusty", [])
    on, _ = _fly("gusty", ["control.integral=true"])
    assert x_rms(off) > 3 * x_rms(on)


@pytest.mark.slow
@pytest.mark.parametrize("case, radius_cm, rmse_cm", [
    ("x", 1.0, 2.0), ("xy", 1.0, 2.5), ("xyz", 1.5, 2.5), ("sine", 1.0, 0.5)])
def test_the_paper_cases_hold_with_integral_action(case, radius_cm, rmse_cm):
    """The four cases with control.integral = true keep the published-level errors
    (docs/control.md: radius error under ~1 cm, leader RMSE under ~2 cm)."""
    _, m = _fly(case, ["control.integral=true"])
    assert m.formation_radius_error_m < radius_cm / 100
    assert m.leader_tracking_rmse_m < rmse_cm / 100
