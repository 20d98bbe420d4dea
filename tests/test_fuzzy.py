"""Memberships (Eq. 12-14) and the T-S model (Eq. 11) against closed forms.

Closed forms used: with sigma = s / (2 sqrt(2 ln 2)) (s the spacing of the centres) a
Gaussian is exactly 1/2 at s/2 and 2^-4 at one spacing, 2^-16 at two; the weight of a
rule k spacings away (per axis, squared distances adding) is 2^(-4 sum k^2).
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadformation import frames as F
from quadformation.dynamics import paper_f
from quadformation.errors import ParameterError
from quadformation.fuzzy import (HALF_CROSSING, RuleBase, TSModel, grid_centres,
                                 memberships, paper_centres)
from quadformation.config.vehicle import QuadrotorParams

PARAMS = QuadrotorParams()
PAPER = RuleBase.make("paper")
GRID = RuleBase.make("grid")
#: Narrow widths: a neighbour one spacing away weighs exp(-(20^2)/2) ~ 1e-87 (exactly 0
#: next to 1 in floating point), so each rule alone is active at its centre.
NARROW_GRID = RuleBase.make("grid", sigma_tilt_deg=30 / 20, sigma_yaw_deg=60 / 20)

angles = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
xis = st.tuples(angles, angles, angles).map(np.array)


@settings(max_examples=300, deadline=None)
@given(xi=xis, grid=st.booleans())
def test_memberships_are_normalized_and_bounded(xi, grid):
    mu = memberships(xi, GRID if grid else PAPER)
    assert np.all(np.isfinite(mu))
    assert np.all(mu >= 0.0) and np.all(mu <= 1.0)
    assert mu.sum() == pytest.approx(1.0, abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(xi=xis, k=st.integers(-100, 100))
def test_memberships_wrap_yaw(xi, k):
    shifted = xi + np.array([0.0, 0.0, 2 * np.pi * k])
    np.testing.assert_allclose(memberships(shifted, PAPER), memberships(xi, PAPER),
                               rtol=0, atol=1e-9)


def test_memberships_far_from_every_centre_stay_finite():
    """1e3 rad of roll: every w_i underflows to 0 in linear space; the log-space softmax
    keeps the nearest (here the phi = +30 deg rule, then ties) finite and normalized."""
    mu = memberships(np.array([1e3, 0.0, 0.0]), PAPER)
    assert np.all(np.isfinite(mu)) and mu.sum() == pytest.approx(1.0)
    assert np.argmax(mu) == 2 and mu[2] == pytest.approx(1.0)
    # batched; squared distances of ~1e301 still finite (beyond ~1e154 rad they overflow)
    mu = memberships(np.array([[1e150, -1e150, 0.0], [1e6, 1e6, 1e6]]), GRID)
    assert np.all(np.isfinite(mu)) and mu.sum(axis=-1) == pytest.approx([1.0, 1.0])


def test_default_widths_cross_at_one_half():
    assert HALF_CROSSING == pytest.approx(1 / (2 * math.sqrt(2 * math.log(2))))
    np.testing.assert_allclose(PAPER.sigmas, np.deg2rad([30, 30, 60]) * HALF_CROSSING,
                               rtol=1e-15)
    for s, sigma in zip(np.deg2rad([30, 30, 60]), PAPER.sigmas):
        assert math.exp(-(s / 2) ** 2 / (2 * sigma**2)) == pytest.approx(0.5, rel=1e-14)
        assert math.exp(-s**2 / (2 * sigma**2)) == pytest.approx(2.0**-4, rel=1e-14)
    # midway between hover and the phi = 30 deg rule, in a rule base of just those two
    two = RuleBase(centres=paper_centres()[[1, 2]], sigmas=PAPER.sigmas)
    np.testing.assert_allclose(memberships(np.deg2rad([15.0, 0, 0]), two), [0.5, 0.5],
                               rtol=1e-14)


def test_paper_rule_dominates_at_its_centre():
    """At phi = 30 deg: the rule itself 1, three hover copies 2^-4, phi = -30 deg 2^-16,
    theta = +-30 and psi = +-60 rules 2^-4 * 2^-4 each."""
    mu = memberships(np.deg2rad([30.0, 0, 0]), PAPER)
    total = 1 + 3 * 2.0**-4 + 2.0**-16 + 4 * 2.0**-8
    expected = np.array([2.0**-16, 2.0**-4, 1, 2.0**-8, 2.0**-4, 2.0**-8,
                         2.0**-8, 2.0**-4, 2.0**-8]) / total
    np.testing.assert_allclose(mu, expected, rtol=1e-12)
    assert mu[2] == pytest.approx(0.8312, abs=1e-4)


def test_grid_memberships_factorize_per_axis():
    """On the 3 x 3 x 3 grid the normalized weights are products of per-axis weights:
    at the centre mu = 1 / (1 + 2 * 2^-4)^3, at a corner 1 / (1 + 2^-4 + 2^-16)^3 (the yaw
    centres +-60 deg are two spacings apart through 0 and 240 deg apart the other way)."""
    centres = grid_centres()
    for xi, per_axis in ((np.zeros(3), 1 + 2 * 2.0**-4),
                         (np.deg2rad([30, 30, 60]), 1 + 2.0**-4 + 2.0**-16)):
        mu = memberships(xi, GRID)
        k = int(np.argmin(np.abs(centres - xi).sum(axis=1)))
        assert mu[k] == pytest.approx(per_axis**-3, rel=1e-12)


def test_ts_model_equals_own_local_model_at_each_grid_centre():
    model = TSModel.build(NARROW_GRID, PARAMS)
    lm = model.local
    rng = np.random.default_rng(3)
    for i in range(NARROW_GRID.size):
        mu = model.weights(lm.x_op[i])
        assert mu[i] == 1.0
        x = lm.x_op[i].copy()
        x[F.RATES] = rng.normal(scale=0.3, size=3)  # memberships see angles only
        x[F.VEL] = rng.normal(size=3)
        u = lm.u_op[i] + rng.normal(scale=[0.3, 0.02, 0.02, 0.002])
        np.testing.assert_allclose(model(x, u), lm.A[i] @ x + lm.B[i] @ u + lm.d[i],
                                   rtol=1e-12, atol=1e-12)
    # ... and reproduces the nonlinear f at the operating point
    np.testing.assert_allclose(model(lm.x_op, lm.u_op), paper_f(lm.x_op, lm.u_op, PARAMS),
                               atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), grid=st.booleans())
def test_ts_model_equals_naive_blend(seed, grid):
    """sum_i mu_i (A_i x + B_i u + d_i) written out, for yaw within +-1.5 rad (no wrap)."""
    rules = GRID if grid else PAPER
    model = TSModel.build(rules, PARAMS)
    rng = np.random.default_rng(seed)
    x = rng.normal(size=12)
    x[F.ANGLES] = rng.uniform(-0.7, 0.7, 3) * np.array([1, 1, 2])
    u = np.array([PARAMS.hover_thrust, 0, 0, 0]) + rng.normal(scale=[0.5, 0.05, 0.05, 0.005])
    xi = x[F.ANGLES]
    w = np.array([np.prod(np.exp(-(xi - c) ** 2 / (2 * rules.sigmas**2)))
                  for c in rules.centres])
    mu = w / w.sum()
    lm = model.local
    naive = sum(mu[i] * (lm.A[i] @ x + lm.B[i] @ u + lm.d[i]) for i in range(rules.size))
    np.testing.assert_allclose(model(x, u), naive, rtol=1e-10, atol=1e-10)
    # batched evaluation agrees with one-by-one
    np.testing.assert_allclose(model(np.stack([x, x]), np.stack([u, u]))[1], model(x, u),
                               rtol=1e-13, atol=1e-13)


def test_ts_model_wraps_yaw():
    model = TSModel.build(PAPER, PARAMS)
    rng = np.random.default_rng(5)
    x = rng.normal(size=12)
    x[F.ANGLES] = [0.2, -0.1, 3.0]
    u = np.array([PARAMS.hover_thrust, 0.01, -0.01, 0.001])
    x2 = x.copy()
    x2[F.PSI] -= 2 * np.pi
    np.testing.assert_allclose(model(x2, u), model(x, u), rtol=1e-12, atol=1e-12)


def test_ts_hover_vertical_acceleration_closed_form():
    """At level hover with thrust m g the nonlinear model has z_ddot = 0; each tilted rule
    (tilt a = 30 deg, trim m g / cos a) extrapolates to g (a tan a + cos a - 1), and the
    four of them weigh 2^-4 / (3 + 6 * 2^-4) each: the blend's spurious lift."""
    a = np.deg2rad(30)
    per_rule = PARAMS.gravity * (a * np.tan(a) + np.cos(a) - 1)
    expected = 4 * 2.0**-4 / (3 + 6 * 2.0**-4) * per_rule
    model = TSModel.build(PAPER, PARAMS)
    xdot = model(np.zeros(12), np.array([PARAMS.hover_thrust, 0, 0, 0]))
    assert xdot[F.DZ] == pytest.approx(expected, rel=1e-12)
    assert xdot[F.DZ] == pytest.approx(0.1223, abs=1e-4)
    np.testing.assert_allclose(np.delete(xdot, F.DZ), 0.0, atol=1e-14)


@pytest.mark.parametrize("kwargs,match", [
    ({"kind": "nine"}, "unknown rule base"),
    ({"kind": "custom"}, "centres_deg"),
    ({"kind": "paper", "sigma_tilt_deg": -1.0}, "sigmas"),
    ({"kind": "paper", "sigma_yaw_deg": 0.0}, "sigmas"),
    ({"kind": "custom", "centres_deg": [[0, 0]]}, r"\(r, 3\)"),
    ({"kind": "custom", "centres_deg": [[0, 0, float("nan")]]}, "finite"),
])
def test_rule_base_make_rejects_bad_input(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        RuleBase.make(**kwargs)


def test_rule_base_make_kinds():
    assert PAPER.size == 9 and GRID.size == 27
    # hover appears three times in the paper's list
    assert sum(np.allclose(c, 0) for c in PAPER.centres) == 3
    assert len(np.unique(GRID.centres.round(12), axis=0)) == 27
    custom = RuleBase.make("custom", centres_deg=[[0, 0, 0], [10, 0, 0]])
    np.testing.assert_allclose(custom.centres, np.deg2rad([[0, 0, 0], [10, 0, 0]]))
